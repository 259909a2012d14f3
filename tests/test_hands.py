import numpy as np
import pytest

from romo.bodies import default_template
from romo.labeling.hands import MIRROR, HandRig, fill_missing_frames, fit_hand_frames, steady_rotations, to_hand_frame, widened
from romo.synth.rotations import axis_angle_to_matrix


@pytest.fixture(scope="module")
def rig():
    return HandRig.from_layout(default_template().layout)


def test_rig_reads_the_default_layout(rig):
    names = default_template().layout.names
    assert [names[i] for i in rig.wrist_index["right"]] == ["RIWR", "ROWR", "RIHAND", "ROHAND"]
    assert [names[i] for i in rig.wrist_index["left"]] == ["LIWR", "LOWR", "LIHAND", "LOHAND"]
    assert [names[i][1:] for i in rig.finger_index["left"]] == [names[i][1:] for i in rig.finger_index["right"]]


def test_the_default_template_is_mirror_symmetric_at_the_hands(rig):
    # Mirroring the left hand gives the right one: one hand net serves both.
    rest = default_template().layout.rest_positions
    for part in ("wrist_index", "finger_index"):
        left, right = rest[getattr(rig, part)["left"]], rest[getattr(rig, part)["right"]]
        np.testing.assert_allclose(left @ MIRROR.T, right, atol=1e-6)


def test_fit_recovers_a_rigid_motion_with_missing_markers(rig, rng):
    B = 50
    R = axis_angle_to_matrix(rng.normal(size=(B, 3))).astype(np.float32)
    t = rng.normal(size=(B, 3)).astype(np.float32)
    obs = np.einsum("bij,mj->bmi", R, rig.wrist) + t[:, None]
    obs[::3, 1] = np.nan  # one marker missing: still fitted
    obs[1, :2] = np.nan  # two missing: no fit
    R2, t2, ok = fit_hand_frames(obs, rig)
    assert not ok[1] and ok.sum() == B - 1
    np.testing.assert_allclose(R2[ok], R[ok], atol=1e-4)
    np.testing.assert_allclose(t2[ok], t[ok], atol=1e-4)
    np.testing.assert_array_equal(R2[1], np.eye(3))
    fingers = default_template().layout.rest_positions[rig.finger_index["right"]]
    cloud = np.einsum("bij,mj->bmi", R, fingers) + t[:, None]
    local = to_hand_frame(cloud, np.ones(cloud.shape[:2], bool), R2, t2, rig)
    np.testing.assert_allclose(local[ok], np.broadcast_to(fingers - rig.centre, local[ok].shape), atol=1e-4)
    with pytest.raises(ValueError, match=r"\(B, 4, 3\)"):
        fit_hand_frames(obs[:, :3], rig)


def test_frames_without_a_fit_borrow_the_nearest_rotation_and_centre_on_themselves(rig):
    R = np.stack([np.eye(3) * (i + 1) for i in range(5)]).astype(np.float32)  # tagged, not rotations
    t = np.zeros((5, 3), np.float32)
    ok = np.array([False, True, False, False, True])
    R2, t2, fitted = fill_missing_frames(R, t, ok)
    assert [R2[i, 0, 0] for i in range(5)] == [2, 2, 2, 5, 5]  # frame 2: tie, the earlier
    assert np.isnan(t2[~ok]).all() and (t2[ok] == 0).all() and (fitted == ok).all()
    _, t3, _ = fill_missing_frames(R, t, np.zeros(5, bool))
    assert np.isnan(t3).all()
    pts = np.array([[[1.0, 2, 3], [3, 2, 1], [9, 9, 9]]], np.float32)
    mask = np.array([[True, True, False]])
    local = to_hand_frame(pts, mask, np.eye(3, dtype=np.float32)[None], np.full((1, 3), np.nan, np.float32), rig)
    np.testing.assert_allclose(local[0, :2], [[-1, 0, 1], [1, 0, -1]])
    assert (local[0, 2] == 0).all()


def _angle_deg(A, B):
    return np.degrees(np.arccos(np.clip((np.trace(A.T @ B) - 1) / 2, -1, 1)))


def steady_rotations_naive(R, valid, window, max_deg):
    """Frame by frame: the medoid (least summed geodesic angle, the frame's own on a tie) of the
    valid rotations within `window` frames, replacing a valid rotation farther than max_deg from it."""
    out = R.copy()
    for b in np.nonzero(valid)[0]:
        near = [j for j in range(max(0, b - window), min(len(R), b + window + 1)) if valid[j]]
        cost = [sum(_angle_deg(R[i], R[j]) for j in near if j != i) for i in near]
        own = near.index(b)
        medoid = R[b] if cost[own] <= min(cost) + 1e-4 else R[near[int(np.argmin(cost))]]
        if _angle_deg(R[b], medoid) > max_deg:
            out[b] = medoid
    return out


def _turning_hand(rng, B, step_deg=2.0):
    """B rotations of a hand turning steadily about a random axis by step_deg per frame."""
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    start = axis_angle_to_matrix(rng.normal(size=3))
    return np.stack([axis_angle_to_matrix(axis * np.radians(step_deg * b)) @ start for b in range(B)])


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_steady_rotations_match_the_naive_medoid(rng, dtype):
    for window, max_deg in ((1, 10.0), (4, 40.0), (9, 0.0), (25, 30.0)):
        R = np.stack([axis_angle_to_matrix(rng.normal(size=3)) for _ in range(40)]).astype(dtype)
        R[10:20] = _turning_hand(rng, 10).astype(dtype)
        valid = rng.random(40) > 0.2
        got = steady_rotations(R, valid, window, max_deg)
        want = steady_rotations_naive(R.astype(np.float64), valid, window, max_deg)
        assert got.dtype == dtype
        np.testing.assert_allclose(got, want, atol=1e-5 if dtype == np.float32 else 1e-12)
        np.testing.assert_array_equal(got[~valid], R[~valid])


def test_steady_rotations_mend_a_rolled_frame_and_keep_a_turning_hand(rng):
    R = _turning_hand(rng, 60)
    # A turning hand (2 deg per frame: 16 deg over a 15-frame window at 120 Hz) stays as it is.
    np.testing.assert_array_equal(steady_rotations(R, np.ones(60, bool), 15, 40.0), R)
    # Frames seen rolled by 180 deg about the hand's x axis, alone or in a short run, take
    # a neighbour's rotation: within the window's span of the truth.
    wrong = R.copy()
    roll = axis_angle_to_matrix(np.array([np.pi, 0.0, 0.0]))
    for b in (5, 30, 31, 32):
        wrong[b] = wrong[b] @ roll
    out = steady_rotations(wrong, np.ones(60, bool), 15, 40.0)
    for b in range(60):
        assert _angle_deg(out[b], R[b]) <= 2.0 * 15 + 1e-6
    untouched = np.setdiff1d(np.arange(60), [5, 30, 31, 32])
    np.testing.assert_array_equal(out[untouched], wrong[untouched])
    # window 0, or no more than one valid frame: nothing changes.
    np.testing.assert_array_equal(steady_rotations(wrong, np.ones(60, bool), 0, 40.0), wrong)
    one = np.zeros(60, bool)
    one[5] = True
    np.testing.assert_array_equal(steady_rotations(wrong, one, 15, 40.0), wrong)


def test_steady_rotations_do_not_reach_past_the_window_in_time(rng):
    # Two valid frames 20 frames apart with a 5-frame window: neither sees the other.
    R = np.stack([np.eye(3), axis_angle_to_matrix(np.array([np.pi, 0.0, 0.0]))])
    R = np.concatenate([R[:1], np.repeat(R[1:], 20, 0)])
    valid = np.zeros(21, bool)
    valid[[0, 20]] = True
    np.testing.assert_array_equal(steady_rotations(R, valid, 5, 40.0), R)


def test_widened_pads_each_cloud_after_its_points():
    rng = np.random.default_rng(0)
    points = rng.normal(size=(3, 2, 3)).astype(np.float32)
    out = widened(points, 5)
    assert out.shape == (3, 5, 3) and out.dtype == np.float32
    np.testing.assert_array_equal(out[:, :2], points)
    assert not out[:, 2:].any()
    ids = widened(np.arange(6).reshape(3, 2), 4, -1)
    np.testing.assert_array_equal(ids, [[0, 1, -1, -1], [2, 3, -1, -1], [4, 5, -1, -1]])
    np.testing.assert_array_equal(widened(np.ones((2, 3), bool), 3, False), np.ones((2, 3), bool))
    with pytest.raises(ValueError, match="width n >= 3"):
        widened(np.zeros((1, 3)), 2)
