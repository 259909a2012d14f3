import numpy as np
import pytest
from reference import distance_descriptors_naive, edge_features_naive, knn_naive, random_rotations

from romo.kernels import distance_descriptors, edge_features, knn_features, knn_positions, pad_ragged


def check_against_naive(idx, dist2, x, k, counts, rtol):
    ref_idx, ref_d = knn_naive(x, k, counts)
    np.testing.assert_array_equal(idx == -1, ref_idx == -1)
    valid = ref_idx >= 0
    np.testing.assert_allclose(dist2[valid], ref_d[valid], rtol=rtol, atol=1e-6)
    # Indices agree wherever the reference's distances are not (nearly) tied.
    padded = np.concatenate([np.full(ref_d.shape[:-1] + (1,), -1e30), np.where(valid, ref_d, 0), np.full(ref_d.shape[:-1] + (1,), 1e30)], -1)
    gap = np.diff(padded, axis=-1)
    clear = (np.minimum(gap[..., :-1], gap[..., 1:]) > 1e-4 * (1 + np.where(valid, ref_d, 0))) & valid
    np.testing.assert_array_equal(idx[clear], ref_idx[clear])
    # Whatever the ties, each index has the distance reported for it.
    B, n, _ = x.shape
    b, i, s = np.nonzero(valid)
    true_d = ((x[b, i] - x[b, idx[b, i, s]]).astype(np.float64) ** 2).sum(-1)
    np.testing.assert_allclose(dist2[b, i, s], true_d, rtol=rtol, atol=1e-6)


@pytest.mark.parametrize("dtype, rtol", [(np.float32, 1e-5), (np.float64, 1e-12)])
def test_positions_match_naive(rng, dtype, rtol):
    x = rng.normal(size=(10, 30, 3)).astype(dtype)
    counts = rng.integers(0, 31, 10)
    counts[:3] = [0, 1, 30]
    idx, d = knn_positions(x, 8, counts)
    assert idx.dtype == np.int64 and d.dtype == dtype and idx.shape == (10, 30, 8)
    check_against_naive(idx, d, x, 8, counts, rtol)


@pytest.mark.parametrize("dtype, rtol", [(np.float32, 1e-5), (np.float64, 1e-12)])
def test_features_match_naive(rng, dtype, rtol):
    x = rng.normal(size=(6, 25, 64)).astype(dtype)
    counts = np.array([25, 0, 1, 5, 17, 25])
    idx, d = knn_features(x, 16, counts)
    check_against_naive(idx, d, x, 16, counts, rtol)


def test_large_frames_match_naive(rng):
    # Both searches: brute force up to 160 points a frame, a k-d tree above.
    x = rng.normal(size=(4, 400, 3))
    counts = np.array([400, 257, 161, 160])
    idx, d = knn_positions(x, 12, counts)
    check_against_naive(idx, d, x, 12, counts, 1e-12)
    # Feature rows past 256 candidates are sorted by std::sort rather than by rank
    # counting: all-equal rows keep every point as a candidate.
    wide = np.concatenate([x, np.zeros((4, 400, 5))], -1)
    wide[1] = 0.5
    idx, d = knn_features(wide, 12, counts)
    check_against_naive(idx, d, wide, 12, counts, 1e-12)
    ref_idx, _ = knn_naive(wide[1:2], 12, counts[1:2])
    np.testing.assert_array_equal(idx[1:2], ref_idx)


@pytest.mark.parametrize("dtype, rtol", [(np.float32, 1e-5), (np.float64, 1e-12)])
def test_distance_descriptors_of_large_frames_match_naive(rng, dtype, rtol):
    # Over 257 points a frame the distances are sorted by std::sort, below by rank counting.
    x = rng.normal(size=(2, 300, 3)).astype(dtype)
    counts = np.array([300, 258])
    q = (0.1, 0.5, 0.9, 1.0)
    np.testing.assert_allclose(distance_descriptors(x, 8, q, counts), distance_descriptors_naive(x, 8, q, counts),
                               rtol=rtol, atol=1e-6)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_exact_ties_go_to_the_lower_index(rng, dtype):
    # Integer grid points: many neighbours at exactly the same distance, in a shuffled order.
    grid = np.stack(np.meshgrid(np.arange(4), np.arange(4), np.arange(3), indexing="ij"), -1).reshape(-1, 3)
    x = np.stack([grid[rng.permutation(len(grid))] for _ in range(3)]).astype(dtype)
    wide = np.concatenate([x, np.zeros(x.shape[:2] + (5,), dtype)], -1)  # the same distances in 8-d
    counts = np.array([48, 31, 9])
    ref_idx, ref_d = knn_naive(x, 10, counts)
    for fn, data in ((knn_positions, x), (knn_features, wide)):
        idx, d = fn(data, 10, counts)
        np.testing.assert_array_equal(idx, ref_idx)
        np.testing.assert_array_equal(d, ref_d.astype(dtype))


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_every_k_against_naive_with_ties(rng, dtype):
    # The selection bounds the k-th distance by the largest of k chunk minima: exercise
    # every k from 1 past m (chunks of one, uneven last chunks, k > m), rows with many
    # exact ties at the bound (coordinates on a coarse grid) and all-equal rows.
    x = rng.integers(0, 3, size=(4, 23, 3)).astype(dtype)
    x[3] = 1.0  # every distance 0
    counts = np.array([23, 17, 5, 23])
    wide = np.concatenate([x, np.zeros(x.shape[:2] + (4,), dtype)], -1)
    for k in range(1, 26):
        ref_idx, ref_d = knn_naive(x, k, counts)
        for fn, data in ((knn_positions, x), (knn_features, wide)):
            idx, d = fn(data, k, counts)
            np.testing.assert_array_equal(idx, ref_idx, err_msg=f"{fn.__name__} k={k}")
            np.testing.assert_array_equal(d, ref_d.astype(dtype), err_msg=f"{fn.__name__} k={k}")


def test_rank_zero_is_the_point_itself(rng):
    x = rng.normal(size=(3, 12, 3)).astype(np.float32)
    for fn in (knn_positions, knn_features):
        idx, d = fn(x, 4)
        np.testing.assert_array_equal(idx[..., 0], np.broadcast_to(np.arange(12), (3, 12)))
        assert (d[..., 0] == 0).all() and (np.diff(d, axis=-1) >= 0).all()


def test_k_larger_than_the_frame_repeats_the_farthest(rng):
    x = rng.normal(size=(2, 5, 3)).astype(np.float32)
    for fn in (knn_positions, knn_features):
        idx, d = fn(x, 9, [3, 5])
        np.testing.assert_array_equal(idx[0, :3, 3:], np.repeat(idx[0, :3, 2:3], 6, axis=1))
        np.testing.assert_array_equal(idx[1, :, 5:], np.repeat(idx[1, :, 4:5], 4, axis=1))
        assert (idx[0, 3:] == -1).all() and np.isinf(d[0, 3:]).all()
        assert sorted(idx[1, 0, :5]) == list(range(5))


def test_duplicated_points(rng):
    base = rng.normal(size=(1, 6, 3))
    x = np.concatenate([base, base], axis=1).astype(np.float32)  # each point twice
    for fn in (knn_positions, knn_features):
        idx, d = fn(x, 2)
        assert (d == 0).all()
        np.testing.assert_array_equal(np.sort(idx[0], axis=1), np.sort(np.c_[np.arange(12), (np.arange(12) + 6) % 12], 1))


def test_permutation_equivariance(rng):
    x = rng.normal(size=(1, 20, 16)).astype(np.float32)
    perm = rng.permutation(20)
    inv = np.argsort(perm)
    for fn in (knn_positions, knn_features):
        xx = x[..., :3] if fn is knn_positions else x
        idx, d = fn(xx, 5)
        idx_p, d_p = fn(xx[:, perm], 5)
        np.testing.assert_allclose(d_p[0], d[0, perm], rtol=1e-6)
        np.testing.assert_array_equal(perm[idx_p[0]], idx[0, perm])


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_edge_features_match_naive(rng, dtype):
    x = rng.normal(size=(4, 10, 7)).astype(dtype)
    counts = np.array([10, 0, 3, 1])
    idx, _ = knn_features(x, 4, counts)
    out = edge_features(x, idx, counts)
    assert out.shape == (4, 10, 4, 14) and out.dtype == dtype
    np.testing.assert_array_equal(out, edge_features_naive(x, idx, counts))


def test_pad_ragged_round_trip(rng):
    pts = rng.normal(size=(9, 3)).astype(np.float32)
    offsets = np.array([0, 4, 4, 9])
    padded, counts = pad_ragged(pts, offsets)
    assert padded.shape == (3, 5, 3) and list(counts) == [4, 0, 5]
    np.testing.assert_array_equal(np.concatenate([padded[t, :c] for t, c in enumerate(counts)]), pts)
    with pytest.raises(ValueError, match="offsets"):
        pad_ragged(pts, np.array([0, 4, 8]))


@pytest.mark.parametrize("dtype, rtol", [(np.float32, 1e-5), (np.float64, 1e-12)])
def test_distance_descriptors_match_naive(rng, dtype, rtol):
    x = rng.normal(size=(12, 20, 3)).astype(dtype)
    counts = rng.integers(0, 21, 12)
    counts[:4] = [0, 1, 2, 20]  # empty, a lone point (no distances), fewer than n_neighbours
    x[0, :] = np.nan  # padding is never read
    x[1, 1:] = np.nan
    q = (0.1, 0.25, 0.5, 0.75, 0.9, 1.0)
    out = distance_descriptors(x, 8, q, counts)
    assert out.dtype == dtype and out.shape == (12, 20, 15)
    np.testing.assert_allclose(out, distance_descriptors_naive(np.nan_to_num(x), 8, q, counts), rtol=rtol, atol=1e-6)
    # Exact ties among the distances (a coarse grid) change no order statistic.
    grid = rng.integers(0, 3, size=(3, 20, 3)).astype(dtype)
    np.testing.assert_allclose(distance_descriptors(grid, 8, q), distance_descriptors_naive(grid, 8, q), rtol=rtol, atol=1e-6)


def test_distance_descriptors_are_invariant_and_agree_with_the_torch_path(rng):
    import torch

    from romo.nets.align import QUANTILES, invariant_descriptors

    counts = np.array([17, 3, 1, 0, 25])
    x = rng.normal(size=(5, 25, 3)).astype(np.float32) * (np.arange(25)[None, :, None] < counts[:, None, None])
    out = distance_descriptors(x, 8, QUANTILES, counts)
    # A rotation of each frame and a permutation of its valid points change nothing but the order.
    R = random_rotations((5,), rng).astype(np.float32)
    perm = np.stack([np.r_[rng.permutation(c), np.arange(c, 25)] for c in counts])
    moved = np.take_along_axis(np.einsum("bij,bnj->bni", R, x), perm[..., None], 1)
    np.testing.assert_allclose(distance_descriptors(moved, 8, QUANTILES, counts),
                               np.take_along_axis(out, perm[..., None], 1), atol=2e-6)
    mask = torch.arange(25)[None] < torch.from_numpy(counts)[:, None]
    with torch.enable_grad():  # the torch path (training), which the kernel replaces at inference
        ref = invariant_descriptors(torch.from_numpy(x), mask, 8).numpy()
    with torch.no_grad():
        fast = invariant_descriptors(torch.from_numpy(x), mask, 8).numpy()
    np.testing.assert_allclose(out, ref, atol=1e-6)
    np.testing.assert_array_equal(fast, out)


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: knn_positions(np.zeros((2, 4, 2), np.float32), 2), r"points: expected shape \(B, n, 3\)"),
        (lambda: knn_positions(np.zeros((2, 4, 3), np.int64), 2), "float32 or float64"),
        (lambda: knn_features(np.zeros((2, 4, 3), np.float32), 0), "k: expected >= 1"),
        (lambda: knn_features(np.full((1, 4, 3), np.nan, np.float32), 2), "NaN or inf"),
        (lambda: knn_features(np.zeros((1, 4, 3), np.float32), 2, [5]), r"counts\[0\] = 5"),
        (lambda: edge_features(np.zeros((1, 4, 3), np.float32), np.full((1, 4, 2), 4)), "neighbour index"),
        (lambda: edge_features(np.zeros((1, 4, 3), np.float32), np.zeros((1, 3, 2), np.int64)), "idx: expected shape"),
        (lambda: edge_features(np.zeros((1, 4, 3), np.float32), np.zeros((1, 4, 2))), "integer"),
        (lambda: distance_descriptors(np.zeros((1, 4, 2), np.float32), 2, [0.5]), r"points: expected shape \(B, n, 3\)"),
        (lambda: distance_descriptors(np.zeros((1, 4, 3), np.float32), -1, [0.5]), "n_neighbours: expected >= 0"),
        (lambda: distance_descriptors(np.zeros((1, 4, 3), np.float32), 2, [1.5]), r"quantiles: expected values in \[0, 1\]"),
        (lambda: distance_descriptors(np.full((1, 4, 3), np.inf, np.float32), 2, [0.5]), "NaN or inf"),
        (lambda: distance_descriptors(np.zeros((1, 4, 3), np.float32), 2, [0.5], [5]), r"counts\[0\] = 5"),
    ],
)
def test_bad_input_raises_value_error(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_nan_in_padding_is_ignored(rng):
    x = rng.normal(size=(1, 6, 3)).astype(np.float32)
    x[0, 4:] = np.nan
    idx, d = knn_positions(x, 3, [4])
    assert np.isfinite(d[0, :4]).all() and (idx[0, 4:] == -1).all()


def test_wide_features_and_empty_batch(rng):
    x = rng.normal(size=(3, 40, 256)).astype(np.float32)
    idx, d = knn_features(x, 10, [40, 17, 2])
    check_against_naive(idx, d, x, 10, np.array([40, 17, 2]), 1e-5)
    for fn in (knn_positions, knn_features):
        idx, d = fn(np.zeros((0, 5, 3), np.float32), 4)
        assert idx.shape == (0, 5, 4) and d.shape == (0, 5, 4)
    assert edge_features(np.zeros((0, 5, 3), np.float32), np.zeros((0, 5, 4), np.int64)).shape == (0, 5, 4, 6)
