import numpy as np
import pytest
import torch
from reference import sinkhorn_log_naive

from romo.kernels import sinkhorn_log
from romo.nets.sinkhorn import sinkhorn_log_torch


def ragged_scores(rng, B=12, n=9, N=7, scale=2.0, dtype=np.float32):
    scores = (rng.normal(size=(B, n, N)) * scale).astype(dtype)
    rows = rng.integers(0, n + 1, B)
    cols = rng.integers(0, N + 1, B)
    rows[:3], cols[:3] = [0, n, 0], [N, 0, 0]  # empty points / no labels / both empty
    return scores, rows, cols


def torch_ref(scores, dustbin, iters, rows=None, cols=None):
    t = lambda a: None if a is None else torch.from_numpy(np.asarray(a))  # noqa: E731
    with torch.no_grad():
        return sinkhorn_log_torch(torch.from_numpy(scores), dustbin, iters, t(rows), t(cols)).numpy()


def assert_same_log(a, b, atol):
    assert a.shape == b.shape
    np.testing.assert_array_equal(np.isneginf(a), np.isneginf(b))
    fin = np.isfinite(a)
    assert np.isfinite(b[fin]).all()
    np.testing.assert_allclose(a[fin], b[fin], rtol=0, atol=atol)


@pytest.mark.parametrize("scale", [0.5, 3.0])
def test_float32_matches_torch_reference(rng, scale):
    scores, rows, cols = ragged_scores(rng, scale=scale)
    out = sinkhorn_log(scores, 1.3, 50, rows, cols)
    assert out.dtype == np.float32 and out.shape == (12, 10, 8)
    assert_same_log(out, torch_ref(scores, 1.3, 50, rows, cols), atol=1e-5)


def test_float64_matches_naive(rng):
    scores, rows, cols = ragged_scores(rng, dtype=np.float64)
    out = sinkhorn_log(scores, -0.7, 30, rows, cols)
    assert out.dtype == np.float64
    assert_same_log(out, sinkhorn_log_naive(scores, -0.7, 30, rows, cols), atol=1e-10)
    assert_same_log(torch_ref(scores, -0.7, 30, rows, cols), out, atol=1e-10)


def test_wide_score_range_takes_the_log_domain_path(rng):
    # Scores spanning ~800 exceed the scaled path's range: the log-domain path must agree too.
    scores, rows, cols = ragged_scores(rng, scale=200.0, dtype=np.float64)
    assert np.ptp(scores) > 400
    assert_same_log(sinkhorn_log(scores, 0.0, 20, rows, cols), sinkhorn_log_naive(scores, 0.0, 20, rows, cols), 1e-8)


def test_marginals(rng):
    scores, rows, cols = ragged_scores(rng, B=20, dtype=np.float64)
    P = np.exp(sinkhorn_log(scores, 0.5, 500, rows, cols))
    n, N = scores.shape[1:]
    for b in range(20):
        m, c = rows[b], cols[b]
        if m + c == 0:
            assert (P[b] == 0).all()
            continue
        col_sums, row_sums = P[b].sum(0), P[b].sum(1)
        np.testing.assert_allclose(col_sums[:c], 1, atol=1e-9)  # the last half-step fits the columns
        np.testing.assert_allclose(col_sums[N], m, atol=1e-9)
        np.testing.assert_allclose(row_sums[:m], 1, atol=1e-6)
        np.testing.assert_allclose(row_sums[n], c, atol=1e-6)
        assert (P[b, m:n] == 0).all() and (P[b, :, c:N] == 0).all()  # padding carries no mass


def test_permutation_equivariance(rng):
    scores = rng.normal(size=(4, 8, 6)).astype(np.float32)
    out = sinkhorn_log(scores, 1.0, 40)
    pr, pc = rng.permutation(8), rng.permutation(6)
    out_p = sinkhorn_log(scores[:, pr][:, :, pc], 1.0, 40)
    np.testing.assert_allclose(out_p[:, :-1, :-1], out[:, pr][:, :, pc], atol=2e-6)
    np.testing.assert_allclose(out_p[:, -1, :-1], out[:, -1, pc], atol=2e-6)
    np.testing.assert_allclose(out_p[:, :-1, -1], out[:, pr, -1], atol=2e-6)


def test_degenerate_items():
    # One point, duplicated points, and padding full of NaN (never read).
    scores = np.full((3, 4, 3), np.nan, np.float32)
    scores[0, :1, :] = [[5.0, 0.0, 0.0]]
    scores[1, :3, :] = [[1.0, 2.0, 3.0]] * 3
    scores[2] = 0.0
    out = sinkhorn_log(scores, 0.0, 100, [1, 3, 4], [3, 3, 3])
    assert np.isneginf(out[0, 1:4]).all() and np.isfinite(out[0, 0]).all()
    assert np.exp(out[0, 0, 0]) > 0.8  # a clear match takes most of the point's mass
    assert_same_log(out, sinkhorn_log_naive(np.nan_to_num(scores), 0.0, 100, [1, 3, 4], [3, 3, 3]), 1e-5)
    np.testing.assert_allclose(out[1, 0], out[1, 1], atol=1e-6)
    np.testing.assert_allclose(out[1, 1], out[1, 2], atol=1e-6)
    assert np.isneginf(out[1, 3]).all()
    assert np.isfinite(out[2]).all()


def test_zero_iterations_is_the_normalised_coupling():
    scores = np.zeros((1, 2, 2))
    out = sinkhorn_log(scores, 0.0, 0)
    np.testing.assert_allclose(out, sinkhorn_log_naive(scores, 0.0, 0))


def test_torch_reference_gradients_are_finite(rng):
    scores = torch.tensor(rng.normal(size=(3, 5, 4)), requires_grad=True)
    alpha = torch.tensor(0.3, dtype=torch.float64, requires_grad=True)
    rows, cols = torch.tensor([5, 2, 0]), torch.tensor([4, 0, 3])
    out = sinkhorn_log_torch(scores, alpha, 20, rows, cols)
    out[torch.isfinite(out)].sum().backward()
    assert torch.isfinite(scores.grad).all() and torch.isfinite(alpha.grad)
    assert scores.grad[0].abs().sum() > 0 and alpha.grad != 0
    f = lambda s, a: sinkhorn_log_torch(s, a, 5, rows, cols).nan_to_num(neginf=0.0)  # noqa: E731
    assert torch.autograd.gradcheck(f, (scores.detach().requires_grad_(), alpha.detach().requires_grad_()))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(scores=np.zeros((2, 3), np.float32)), r"scores: expected shape \(B, n, N\)"),
        (dict(scores=np.zeros((1, 2, 3), np.int32)), "float32 or float64"),
        (dict(scores=np.full((1, 2, 3), np.nan, np.float32)), "not finite"),
        (dict(scores=np.zeros((1, 2, 3), np.float32), row_counts=[3]), r"row_counts\[0\] = 3"),
        (dict(scores=np.zeros((1, 2, 3), np.float32), col_counts=[1, 2]), r"col_counts: expected shape \(B,\)"),
        (dict(scores=np.zeros((1, 2, 3), np.float32), col_counts=[0.5]), "integer"),
        (dict(scores=np.zeros((1, 2, 3), np.float32), iters=-1), "iters"),
        (dict(scores=np.zeros((1, 2, 3), np.float32), dustbin=np.inf), "dustbin"),
    ],
)
def test_bad_input_raises_value_error(kwargs, match):
    kwargs.setdefault("dustbin", 1.0)
    with pytest.raises(ValueError, match=match):
        sinkhorn_log(**kwargs)


def test_empty_batch_and_single_entries():
    assert sinkhorn_log(np.zeros((0, 4, 3), np.float32), 1.0, 10).shape == (0, 5, 4)
    out = sinkhorn_log(np.zeros((1, 1, 1)), 0.0, 200)  # one point, one label, equal scores
    np.testing.assert_allclose(np.exp(out[0]).sum(0), [1, 1], atol=1e-9)
    np.testing.assert_allclose(np.exp(out[0]).sum(1), [1, 1], atol=1e-6)
