import numpy as np
import pytest
from reference import (
    forward_kinematics_ref,
    inverse_kinematics_ref,
    kabsch_ref,
    random_rotations,
    random_skeleton,
    swing_rotation_ref,
    twist_angle_ref,
    twist_rotation_ref,
)

from romo.kernels import forward_kinematics, inverse_kinematics, kabsch, swing_rotation, twist_rotation, twist_swing

TOL = {np.float32: 2e-5, np.float64: 1e-12}


def unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def assert_rotations(R, atol):
    np.testing.assert_allclose(R @ R.swapaxes(-1, -2), np.broadcast_to(np.eye(3), R.shape), atol=atol)
    np.testing.assert_allclose(np.linalg.det(R), 1, atol=atol)


def rotate_towards(a, angle, rng):
    """Unit vectors b at `angle` radians from unit vectors a (float64)."""
    perp = unit(np.cross(a, rng.normal(size=a.shape)))
    return np.cos(angle)[..., None] * a + np.sin(angle)[..., None] * perp


# ------------------------------------------------------------------ swing
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_swing_matches_reference(rng, dtype):
    a = rng.normal(size=(200, 3)).astype(dtype)
    b = rng.normal(size=(200, 3)).astype(dtype)
    R = swing_rotation(a, b)
    assert R.dtype == dtype and R.shape == (200, 3, 3)
    np.testing.assert_allclose(R, swing_rotation_ref(a, b), atol=10 * TOL[dtype])
    np.testing.assert_allclose(np.einsum("nij,nj->ni", R, unit(a)), unit(b), atol=10 * TOL[dtype])


@pytest.mark.parametrize("angle", [0.0, 1e-12, 1e-7, 1e-4])
def test_swing_small_angles(rng, angle):
    a = unit(rng.normal(size=(50, 3)))
    b = rotate_towards(a, np.full(50, angle), rng)
    R = swing_rotation(a, b)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", R, a), b, atol=1e-15)
    np.testing.assert_allclose(R, swing_rotation_ref(a, b), atol=1e-15)
    assert_rotations(R, 1e-15)
    R32 = swing_rotation(a.astype(np.float32), b.astype(np.float32))
    np.testing.assert_allclose(R32, R, atol=1e-6)


@pytest.mark.parametrize("gap", [1e-3, 1e-7, 1e-10, 0.0])
def test_swing_near_pi(rng, gap):
    a = unit(rng.normal(size=(50, 3)))
    b = rotate_towards(a, np.full(50, np.pi - gap), rng)
    R = swing_rotation(a, b)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", R, a), b, atol=1e-12)
    assert_rotations(R, 1e-12)
    # The rotation angle is the angle between the vectors (minimal rotation).
    angle = np.arccos(np.clip((np.trace(R, axis1=1, axis2=2) - 1) / 2, -1, 1))
    np.testing.assert_allclose(angle, np.pi - gap, atol=1e-6)
    if gap >= 1e-7:  # the axis is still defined (to about 1e-16 / gap): it is orthogonal to a and b
        np.testing.assert_allclose(R, swing_rotation_ref(a, b), atol=1e-14 / gap)
    R32 = swing_rotation(a.astype(np.float32), b.astype(np.float32))
    np.testing.assert_allclose(np.einsum("nij,nj->ni", R32, a), b, atol=1e-5)
    assert_rotations(R32.astype(np.float64), 1e-5)


def test_swing_exactly_antiparallel_and_zero():
    a = np.array([[1.0, 0, 0], [0, 0, 2.0], [1.0, 1.0, 1.0], [0, 0, 0]])
    R = swing_rotation(a, -a)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", R[:3], a[:3]), -a[:3], atol=1e-15)
    np.testing.assert_allclose(R[3], np.eye(3))  # zero vector: identity
    assert_rotations(R, 1e-15)


# ------------------------------------------------------------------ twist
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_twist_swing_decomposition(rng, dtype):
    R = random_rotations((300,), rng, dtype)
    axis = rng.normal(size=(300, 3)).astype(dtype)
    S, cs = twist_swing(R, axis)
    np.testing.assert_allclose(np.linalg.norm(cs, axis=-1), 1, atol=TOL[dtype])
    theta = np.arctan2(cs[:, 1], cs[:, 0])
    ref = twist_angle_ref(R, axis)
    np.testing.assert_allclose(np.angle(np.exp(1j * (theta - ref))), 0, atol=10 * TOL[dtype])
    # R = swing @ twist, and the swing has no component about the axis.
    np.testing.assert_allclose(S @ twist_rotation(axis, cs), R, atol=10 * TOL[dtype])
    _, cs_swing = twist_swing(S, axis)
    np.testing.assert_allclose(cs_swing, np.broadcast_to([1, 0], cs.shape), atol=10 * TOL[dtype])


def test_twist_rotation_matches_reference_and_shares_an_axis(rng):
    cs = rng.normal(size=(40, 2))
    axis = rng.normal(size=3)
    R = twist_rotation(axis, cs)
    np.testing.assert_allclose(R, twist_rotation_ref(axis, cs), atol=1e-14)
    np.testing.assert_allclose(R @ unit(axis), np.broadcast_to(unit(axis), (40, 3)), atol=1e-14)
    np.testing.assert_allclose(twist_rotation(axis, np.zeros((1, 2)))[0], np.eye(3))


# ----------------------------------------------------------------- kabsch
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_kabsch_recovers_rotations(rng, dtype):
    R = random_rotations((50,), rng)
    src = rng.normal(size=(50, 6, 3))
    w = rng.uniform(0.1, 2, (50, 6))
    dst = np.einsum("bij,bmj->bmi", R, src)
    est = kabsch(src.astype(dtype), dst.astype(dtype), w.astype(dtype))
    assert est.dtype == dtype
    np.testing.assert_allclose(est, R, atol=10 * TOL[dtype])
    noisy = dst + 0.05 * rng.normal(size=dst.shape)
    np.testing.assert_allclose(kabsch(src, noisy, w), kabsch_ref(src, noisy, w), atol=1e-10)


def test_kabsch_fixes_reflections(rng):
    src = rng.normal(size=(20, 5, 3))
    dst = src * np.array([1, 1, -1])  # a mirror image: the best proper rotation is not the mirror
    R = kabsch(src, dst)
    assert_rotations(R, 1e-12)
    np.testing.assert_allclose(R, kabsch_ref(src, dst), atol=1e-10)


def test_kabsch_degenerate_single_vector(rng):
    a = rng.normal(size=(10, 1, 3))
    b = unit(rng.normal(size=(10, 1, 3))) * np.linalg.norm(a, axis=-1, keepdims=True)
    R = kabsch(a, b)
    assert_rotations(R, 1e-12)
    np.testing.assert_allclose(np.einsum("bij,bmj->bmi", R, a), b, atol=1e-9)


# ---------------------------------------------------------------- FK / IK
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_forward_kinematics_matches_reference(rng, dtype):
    parents, offsets = random_skeleton(30, rng, dtype)
    R = random_rotations((25, 30), rng, dtype)
    t = rng.normal(size=(25, 3)).astype(dtype)
    G, X = forward_kinematics(R, t, offsets, parents)
    Gr, Xr = forward_kinematics_ref(R, t, offsets, parents)
    assert G.dtype == dtype and X.shape == (25, 30, 3)
    np.testing.assert_allclose(G, Gr, atol=10 * TOL[dtype])
    np.testing.assert_allclose(X, Xr, atol=10 * TOL[dtype])


def twists_of(R, offsets, parents):
    """The twist each joint carries about the axis the IK twists it about."""
    K = len(parents)
    children = [[c for c in range(1, K) if parents[c] == k] for k in range(K)]
    cs = np.zeros(R.shape[:2] + (2,), R.dtype)
    cs[..., 0] = 1
    for k in range(K):
        if len(children[k]) <= 1 and (k > 0 or children[k]):
            axis = offsets[children[k][0]] if children[k] else offsets[k]
            cs[:, k] = twist_swing(np.ascontiguousarray(R[:, k]), axis)[1]
    return cs, children


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_fk_of_ik_reproduces_joints(rng, dtype):
    parents, offsets = random_skeleton(40, rng, dtype)
    R = random_rotations((30, 40), rng, dtype)
    t = rng.normal(size=(30, 3)).astype(dtype)
    _, J = forward_kinematics(R, t, offsets, parents)
    cs, children = twists_of(R, offsets, parents)
    R_ik, t_ik = inverse_kinematics(J, cs, offsets, parents)
    assert R_ik.dtype == dtype
    _, J2 = forward_kinematics(R_ik, t_ik, offsets, parents)
    np.testing.assert_allclose(J2, J, atol={np.float32: 2e-5, np.float64: 1e-12}[dtype])
    np.testing.assert_allclose(t_ik, t, atol=10 * TOL[dtype])
    # Every rotation is recovered except a leaf's swing, which no joint position shows.
    inner = [k for k in range(40) if children[k]]
    np.testing.assert_allclose(R_ik[:, inner], R[:, inner], atol={np.float32: 1e-4, np.float64: 1e-10}[dtype])


def test_ik_matches_reference_on_noisy_joints(rng):
    parents, offsets = random_skeleton(25, rng)
    R = random_rotations((20, 25), rng)
    _, J = forward_kinematics(R, np.zeros((20, 3)), offsets, parents)
    J = J + 0.01 * rng.normal(size=J.shape)  # no longer a skeleton of the template's lengths
    cs = rng.normal(size=(20, 25, 2))
    w = rng.uniform(0.5, 2, 25)
    for hybrid in (True, False):
        R_ik, t_ik = inverse_kinematics(J, cs, offsets, parents, w, hybrid)
        R_ref, t_ref = inverse_kinematics_ref(J, cs, offsets, parents, w, hybrid)
        np.testing.assert_allclose(R_ik, R_ref, atol=1e-9)
        np.testing.assert_allclose(t_ik, t_ref, atol=1e-12)


def test_hybrid_ik_beats_naive_on_noisy_joints(rng):
    # A chain: the naive IK aims each bone from the observed parent, so errors add up along it.
    K = 20
    parents = np.arange(-1, K - 1)
    offsets = np.tile([0.0, 0.0, 0.1], (K, 1))
    R = np.tile(np.eye(3), (200, K, 1, 1))
    R[:, 1:] = random_rotations((200, K - 1), rng)
    _, J = forward_kinematics(R, np.zeros((200, 3)), offsets, parents)
    noisy = J + 0.01 * rng.normal(size=J.shape)
    err = {}
    for hybrid in (True, False):
        R_ik, t_ik = inverse_kinematics(noisy, np.tile([1.0, 0.0], (200, K, 1)), offsets, parents, hybrid=hybrid)
        err[hybrid] = np.linalg.norm(forward_kinematics(R_ik, t_ik, offsets, parents)[1] - J, axis=-1).mean()
    assert err[True] < 0.7 * err[False]


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: forward_kinematics(np.zeros((2, 3, 3)), np.zeros((2, 3)), np.zeros((3, 3)), np.array([-1, 0, 1])), r"local_rot: expected shape \(F, K, 3, 3\)"),
        (lambda: forward_kinematics(np.zeros((2, 3, 3, 3)), np.zeros((2, 3)), np.zeros((3, 3)), np.array([-1, 0, 2])), r"parents\[2\] = 2"),
        (lambda: forward_kinematics(np.zeros((2, 3, 3, 3)), np.zeros((2, 3)), np.zeros((3, 3)), np.array([0, 0, 1])), r"parents\[0\] = 0"),
        (lambda: forward_kinematics(np.zeros((2, 3, 3, 3)), np.zeros((2, 3)), np.zeros((3, 3)), np.array([-1, 5, 1])), r"parents\[1\] = 5"),
        (lambda: forward_kinematics(np.zeros((2, 3, 3, 3)), np.zeros((2, 3)), np.zeros((3, 3)), np.array([-1, 0])), "parents: expected shape"),
        (lambda: forward_kinematics(np.zeros((2, 3, 3, 3)), np.zeros((2, 3), np.float32), np.zeros((3, 3)), np.array([-1, 0, 1])), "root_trans: dtype"),
        (lambda: forward_kinematics(np.full((2, 3, 3, 3), np.nan), np.zeros((2, 3)), np.zeros((3, 3)), np.array([-1, 0, 1])), "NaN"),
        (lambda: inverse_kinematics(np.zeros((2, 3, 3)), np.zeros((2, 3, 2)), np.zeros((3, 3)), np.array([-1, 0, 1])), r"offsets\[1\] is zero"),
        (lambda: inverse_kinematics(np.zeros((2, 3, 3)), np.zeros((2, 3, 1)), np.ones((3, 3)), np.array([-1, 0, 1])), "twist: expected shape"),
        (lambda: inverse_kinematics(np.zeros((2, 3, 3)), np.zeros((2, 3, 2)), np.ones((3, 3)), np.array([-1, 0, 0]), np.array([1.0, 0, 0])), "all have weight 0"),
        (lambda: swing_rotation(np.zeros((4, 3)), np.zeros((5, 3))), "b: expected the shape of a"),
        (lambda: swing_rotation(np.zeros((4, 2)), np.zeros((4, 2))), r"a: expected shape \(\.\.\., 3\)"),
        (lambda: twist_swing(np.zeros((4, 3, 3)), np.zeros(3)), "axis: expected non-zero"),
        (lambda: twist_rotation(np.ones((5, 3)), np.ones((4, 2))), "axis: expected shape"),
        (lambda: kabsch(np.zeros((4, 2, 3)), np.zeros((4, 3, 3))), "dst: expected the shape of src"),
        (lambda: kabsch(np.zeros((4, 2, 3)), np.zeros((4, 2, 3)), -np.ones((4, 2))), "weights"),
    ],
)
def test_bad_input_raises_value_error(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_zero_frames_and_single_joint(rng):
    parents, offsets = random_skeleton(5, rng)
    G, X = forward_kinematics(np.zeros((0, 5, 3, 3)), np.zeros((0, 3)), offsets, parents)
    assert G.shape == (0, 5, 3, 3) and X.shape == (0, 5, 3)
    R, t = inverse_kinematics(np.zeros((0, 5, 3)), np.zeros((0, 5, 2)), offsets, parents)
    assert R.shape == (0, 5, 3, 3) and t.shape == (0, 3)
    # A lone root: its orientation is unobservable from one position, so it stays the identity.
    J = rng.normal(size=(3, 1, 3))
    R, t = inverse_kinematics(J, np.tile([1.0, 0.0], (3, 1, 1)), np.zeros((1, 3)), np.array([-1]))
    np.testing.assert_allclose(R, np.broadcast_to(np.eye(3), (3, 1, 3, 3)))
    np.testing.assert_allclose(t, J[:, 0])


def test_ik_is_frame_independent(rng):
    # Shuffling frames shuffles the solution: nothing leaks across frames.
    parents, offsets = random_skeleton(12, rng)
    J = rng.normal(size=(8, 12, 3))
    cs = rng.normal(size=(8, 12, 2))
    perm = rng.permutation(8)
    R, t = inverse_kinematics(J, cs, offsets, parents)
    Rp, tp = inverse_kinematics(J[perm], cs[perm], offsets, parents)
    np.testing.assert_allclose(Rp, R[perm], atol=1e-14)
    np.testing.assert_allclose(tp, t[perm], atol=1e-14)
