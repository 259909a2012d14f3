import numpy as np
import pytest
import torch

from romo import kernels
from romo.nets.align import AlignmentNet, alignment_loss, rotation
from romo.nets.labeler import LabelerNet, assignment_loss
from romo.nets.layers import EdgeConv, PointEncoder, SelfAttentionBlock, knn_indices
from romo.nets.segment import SegmentationNet, segmentation_loss


@pytest.fixture
def batch():
    g = torch.Generator().manual_seed(0)
    x = torch.randn(3, 12, 3, generator=g)
    mask = torch.arange(12)[None] < torch.tensor([12, 7, 1])[:, None]
    return x, mask


def test_knn_indices_follow_the_kernel_rule(batch):
    x, mask = batch
    idx = knn_indices(x, mask, 4).numpy()
    ref, _ = kernels.knn_features(x.numpy().astype(np.float64), 4, mask.sum(1).numpy())
    for b, m in enumerate(mask.sum(1).tolist()):
        np.testing.assert_array_equal(idx[b, :m], ref[b, :m])


@pytest.mark.parametrize("layer", [lambda: EdgeConv(3, 8, k=4), lambda: SelfAttentionBlock(3, heads=1), lambda: PointEncoder(3, 16, 1, 4, 2)])
def test_layers_are_permutation_equivariant_and_ignore_padding(batch, layer):
    torch.manual_seed(0)
    net = layer().eval()
    x, mask = batch
    out = net(x, mask)
    perm = torch.randperm(7)
    x2 = x.clone()
    x2[1, :7] = x[1, perm]
    x2[1, 7:] = 100.0  # garbage in the padding
    out2 = net(x2, mask)
    torch.testing.assert_close(out2[1, :7], out[1, perm], atol=1e-5, rtol=1e-5)
    assert (out2[~mask] == 0).all() and torch.isfinite(out).all()


def test_alignment_loss_and_projection():
    g = torch.Generator().manual_seed(1)
    M = torch.randn(5, 3, 3, generator=g)
    R = rotation(M)
    torch.testing.assert_close(R @ R.transpose(1, 2), torch.eye(3).expand(5, 3, 3), atol=1e-5, rtol=0)
    assert torch.allclose(torch.linalg.det(R), torch.ones(5), atol=1e-5)
    assert alignment_loss(R, R).item() == pytest.approx(0.0, abs=1e-9)
    assert alignment_loss(M, R).item() > 0
    net = AlignmentNet(width=16, depth=1, k=4)
    assert net(torch.randn(2, 10, 3), torch.ones(2, 10, dtype=torch.bool)).shape == (2, 3, 3)


def test_alignment_net_is_rotation_equivariant_and_ignores_order_and_padding(batch):
    from romo.synth.rotations import axis_angle_to_matrix

    torch.manual_seed(0)
    net = AlignmentNet(width=16, depth=2, k=4, n_neighbours=3).eval()
    x, mask = batch
    x = (x - (x * mask[..., None]).sum(1, keepdim=True) / mask.sum(1)[:, None, None]) * mask[..., None]
    R = torch.from_numpy(axis_angle_to_matrix(np.array([[0.3, -1.2, 2.0], [2.5, 0.1, 0.0], [0.0, 0.0, -3.0]]))).float()
    with torch.no_grad():
        M = net(x, mask)
        M_turned = net(torch.einsum("bij,bnj->bni", R, x), mask)
        torch.testing.assert_close(M_turned, R @ M, atol=1e-4, rtol=1e-4)
        perm = torch.randperm(7)
        x2 = x.clone()
        x2[1, :7] = x[1, perm]
        x2[1, 7:] = 50.0
        torch.testing.assert_close(net(x2, mask)[1], M[1], atol=1e-5, rtol=1e-5)


def test_labeler_learns_a_tiny_assignment():
    # Fixed points with fixed labels and a ghost: a few hundred steps must get them right.
    torch.manual_seed(0)
    base = torch.randn(6, 3)
    net = LabelerNet(n_labels=5, width=32, depth=1, k=4, iters=10)
    opt = torch.optim.Adam(net.parameters(), lr=3e-3)
    target = torch.tensor([[0, 1, 2, 3, 4, -1]])
    mask = torch.ones(1, 6, dtype=torch.bool)
    for _ in range(300):
        perm = torch.randperm(6)
        _, log_p = net(base[perm][None] + 0.01 * torch.randn(1, 6, 3), mask)
        loss = assignment_loss(log_p, target[:, perm], mask)
        opt.zero_grad()
        loss.backward()
        opt.step()
    _, log_p = net(base[None], mask)
    pred = log_p[0, :6].argmax(-1)
    assert torch.equal(torch.where(pred == 5, -1, pred), target[0])


def test_assignment_loss_counts_absent_labels():
    log_p = torch.log(torch.full((1, 3, 4), 0.5))
    mask = torch.tensor([[True, True]])
    both = assignment_loss(log_p, torch.tensor([[0, 1]]), mask)
    ghost = assignment_loss(log_p, torch.tensor([[0, -1]]), mask)
    assert both.item() != ghost.item() and torch.isfinite(both)


def test_segmentation_shapes_and_loss(batch):
    x, mask = batch
    net = SegmentationNet(width=16, depth=1, k=4)
    logits = net(x, mask)
    assert logits.shape == (3, 12, 4)
    loss = segmentation_loss(logits, torch.zeros(3, 12, dtype=torch.long), mask)
    loss.backward()
    assert all(p.grad is not None for p in net.parameters() if p.requires_grad)


def test_edgeconv_inference_kernel_matches_the_training_path(batch):
    torch.manual_seed(0)
    layer = EdgeConv(3, 8, k=4)
    x, mask = batch
    train_path = layer(x, mask)
    with torch.no_grad():
        kernel_path = layer(x, mask)
    torch.testing.assert_close(kernel_path, train_path.detach(), atol=1e-6, rtol=1e-5)
    # and the max/min identity against the plain definition, max over k of GELU
    B, n, _ = x.shape
    idx = knn_indices(x, mask, 4)
    c, nb = layer.centre(x), layer.neighbour(x)
    plain = torch.nn.functional.gelu(c[:, :, None] + nb[torch.arange(B)[:, None, None], idx]).amax(2)
    torch.testing.assert_close(layer.out(plain) * mask[..., None], train_path, atol=1e-6, rtol=1e-5)


def test_edge_extrema_matches_naive(rng):
    from reference import knn_naive

    c = rng.normal(size=(4, 15, 6))
    nb = rng.normal(size=(4, 15, 6))
    counts = np.array([15, 7, 1, 0])
    idx, _ = kernels.knn_features(c, 5, counts)
    hi, lo = kernels.edge_extrema(c, nb, idx, counts)
    ref_idx, _ = knn_naive(c, 5, counts)
    for b, m in enumerate(counts):
        a = c[b, :m, None] + nb[b][idx[b, :m]]
        np.testing.assert_allclose(hi[b, :m], a.max(1), atol=1e-12)
        np.testing.assert_allclose(lo[b, :m], a.min(1), atol=1e-12)
        assert (hi[b, m:] == 0).all() and (lo[b, m:] == 0).all()
    with pytest.raises(ValueError, match="neighbour index"):
        kernels.edge_extrema(c, nb, np.full_like(idx, 20), counts)
    with pytest.raises(ValueError, match="neighbour: expected shape"):
        kernels.edge_extrema(c, nb[:, :3], idx, counts)


def test_attention_matches_torch_multihead_attention(batch):
    torch.manual_seed(0)
    block = SelfAttentionBlock(8, heads=2).eval()
    x = torch.randn(3, 12, 8)
    _, mask = batch
    with torch.no_grad():
        ours = block(x, mask)
        h = block.norm1(x)
        a, _ = block.attn(h, h, h, key_padding_mask=~mask & mask.any(1, keepdim=True), need_weights=False)
        y = x + a
        y = (y + block.ff(block.norm2(y))) * mask[..., None]
    torch.testing.assert_close(ours, y, atol=1e-5, rtol=1e-5)


def test_canonical_loss_is_zero_at_the_truth_and_ignores_far_ghosts():
    from romo.nets.align import canonical_loss
    from romo.synth.rotations import axis_angle_to_matrix

    g = torch.Generator().manual_seed(4)
    pts = torch.randn(2, 6, 3, generator=g) * 0.3
    pts[0, 5] = torch.tensor([3.0, 0.0, 0.0])  # a static ghost far from the body
    mask = torch.ones(2, 6, dtype=torch.bool)
    R = torch.from_numpy(axis_angle_to_matrix(np.array([[0.2, 0.5, -1.0], [1.5, 0.0, 0.3]]))).float()
    truth = torch.einsum("bji,bnj->bni", R, pts)[..., 1:]
    assert canonical_loss(truth, pts, mask, R).item() == pytest.approx(0.0, abs=1e-10)
    off = truth.clone()
    off[0, 5] += 10.0  # the far ghost's prediction does not count
    assert canonical_loss(off, pts, mask, R).item() == pytest.approx(0.0, abs=1e-10)
    off[1, 0, 0] += 0.1  # a near point's does: 0.01 m^2 over the 11 near points
    assert canonical_loss(off, pts, mask, R).item() == pytest.approx(0.01 / 11, rel=1e-4)


def test_sorted_quantiles_match_torch_nanquantile(rng):
    from romo.nets.align import QUANTILES, sorted_quantiles

    x = torch.from_numpy(rng.normal(size=(4, 9, 7)))
    counts = torch.from_numpy(rng.integers(0, 8, (4, 9)))
    counts[0, 0], counts[0, 1] = 0, 1
    valid = torch.arange(7) < counts[..., None]
    ours = sorted_quantiles(x.masked_fill(~valid, float("inf")).sort(-1).values, counts, QUANTILES)
    ref = torch.nanquantile(x.masked_fill(~valid, float("nan")), torch.tensor(QUANTILES, dtype=x.dtype), dim=-1)
    ref = torch.nan_to_num(ref.permute(1, 2, 0), nan=0.0)
    torch.testing.assert_close(ours, ref, rtol=1e-12, atol=1e-12)
    assert (ours[0, 0] == 0).all() and torch.allclose(ours[0, 1], x[0, 1, 0].expand(len(QUANTILES)))
