import numpy as np
import pytest
from reference import random_rotations, random_skeleton, skin_markers_ref

from romo.kernels import forward_kinematics, skin_markers


def sparse_weights(N, K, rng, dtype):
    W = np.zeros((N, K))
    for n in range(N):
        joints = rng.choice(K, size=rng.integers(1, 4), replace=False)
        W[n, joints] = rng.dirichlet(np.ones(len(joints)))
    return W.astype(dtype)


@pytest.mark.parametrize("dtype, atol", [(np.float32, 1e-5), (np.float64, 1e-12)])
def test_matches_reference(rng, dtype, atol):
    parents, offsets = random_skeleton(20, rng, dtype)
    R = random_rotations((15, 20), rng, dtype)
    G, X = forward_kinematics(R, rng.normal(size=(15, 3)).astype(dtype), offsets, parents)
    _, rest = forward_kinematics(np.broadcast_to(np.eye(3, dtype=dtype), (1, 20, 3, 3)).copy(), np.zeros((1, 3), dtype), offsets, parents)
    markers = (rest[0][rng.integers(0, 20, 30)] + 0.05 * rng.normal(size=(30, 3))).astype(dtype)
    W = sparse_weights(30, 20, rng, dtype)
    out = skin_markers(G, X, rest[0], markers, W)
    assert out.shape == (15, 30, 3) and out.dtype == dtype
    np.testing.assert_allclose(out, skin_markers_ref(G, X, rest[0], markers, W), atol=atol)


def test_rest_pose_gives_rest_markers(rng):
    parents, offsets = random_skeleton(10, rng)
    G, X = forward_kinematics(np.broadcast_to(np.eye(3), (2, 10, 3, 3)).copy(), np.zeros((2, 3)), offsets, parents)
    markers = rng.normal(size=(12, 3))
    out = skin_markers(G, X, X[0], markers, sparse_weights(12, 10, rng, np.float64))
    np.testing.assert_allclose(out, np.broadcast_to(markers, (2, 12, 3)), atol=1e-14)


def test_rigid_markers_follow_their_joint(rng):
    parents, offsets = random_skeleton(6, rng)
    R = random_rotations((4, 6), rng)
    G, X = forward_kinematics(R, np.zeros((4, 3)), offsets, parents)
    _, rest = forward_kinematics(np.broadcast_to(np.eye(3), (1, 6, 3, 3)).copy(), np.zeros((1, 3)), offsets, parents)
    m = rest[0, 3] + np.array([0.0, 0.02, 0.0])
    W = np.zeros((1, 6))
    W[0, 3] = 1
    out = skin_markers(G, X, rest[0], m[None], W)
    np.testing.assert_allclose(out[:, 0], X[:, 3] + G[:, 3] @ np.array([0.0, 0.02, 0.0]), atol=1e-14)


def test_zero_frames_and_markers():
    out = skin_markers(np.zeros((0, 2, 3, 3)), np.zeros((0, 2, 3)), np.zeros((2, 3)), np.zeros((0, 3)), np.zeros((0, 2)))
    assert out.shape == (0, 0, 3)


@pytest.mark.parametrize(
    "weights, match",
    [
        (np.array([[0.5, 0.4]]), "sums to 0.9"),
        (np.array([[1.5, -0.5]]), "weights >= 0"),
        (np.array([[1.0, 0.0, 0.0]]), r"weights: expected shape \(N, K\)"),
    ],
)
def test_bad_weights_raise_value_error(weights, match):
    G = np.broadcast_to(np.eye(3), (1, 2, 3, 3)).copy()
    with pytest.raises(ValueError, match=match):
        skin_markers(G, np.zeros((1, 2, 3)), np.zeros((2, 3)), np.zeros((1, 3)), weights)
