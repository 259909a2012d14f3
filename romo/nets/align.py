"""Alignment network: the body's global orientation from the raw cloud (RoMo Sec. 3.1, Eq. 1)."""
from __future__ import annotations

import torch
from torch import nn

from romo import kernels
from romo.nets.layers import PointEncoder, packed


def invariant_descriptors(points: torch.Tensor, mask: torch.Tensor, n_neighbours: int) -> torch.Tensor:
    """(B, n, 1 + n_neighbours + len(QUANTILES)) rotation-invariant inputs per point: its
    distance to the cloud's centre (the points are centred), its n_neighbours nearest
    distances to other valid points, ascending, and the QUANTILES of its distances to all
    other valid points (metres; 0 where fewer points exist).

    At inference on packed CPU frames the C++ kernel (kernels.distance_descriptors)
    computes the same values: 24 ms against 45 ms for 256 frames of 85 points at 2
    threads on the 2-core development machine."""
    if not torch.is_grad_enabled() and packed(points, mask):
        out = kernels.distance_descriptors(points.detach().contiguous().numpy(), n_neighbours, QUANTILES,
                                           mask.sum(1).numpy())
        return torch.from_numpy(out)
    d = torch.cdist(points, points, compute_mode="donot_use_mm_for_euclid_dist")
    n = points.shape[1]
    invalid = ~mask[:, None, :] | torch.eye(n, dtype=torch.bool, device=points.device)[None]
    ascending = d.masked_fill(invalid, float("inf")).sort(-1).values  # invalid ones last
    near = ascending[..., :n_neighbours]
    near = torch.where(torch.isfinite(near), near, torch.zeros_like(near))
    if near.shape[-1] < n_neighbours:
        near = torch.cat([near, near.new_zeros(near.shape[:2] + (n_neighbours - near.shape[-1],))], -1)
    # The spread of distances to the whole cloud (a shape context): quantiles.
    spread = sorted_quantiles(ascending, (~invalid).sum(-1), QUANTILES)
    return torch.cat([points.norm(dim=-1, keepdim=True), near, spread], -1) * mask[..., None]


QUANTILES = (0.1, 0.25, 0.5, 0.75, 0.9, 1.0)


def sorted_quantiles(ascending: torch.Tensor, counts: torch.Tensor, quantiles) -> torch.Tensor:
    """Quantiles (..., len(quantiles)) of rows whose first `counts` (...,) entries are
    valid and sorted ascending (the rest any value), by linear interpolation between
    order statistics (torch.quantile's "linear"); 0 for a row without valid entries.
    One sort serves every quantile: 25 % faster than torch.nanquantile on the aligner's
    distance matrices."""
    m = counts.unsqueeze(-1)
    top = (m - 1).clamp(min=0)
    pos = torch.tensor(quantiles, dtype=ascending.dtype, device=ascending.device) * top
    lo = pos.floor().long()
    hi = torch.minimum(lo + 1, top)
    a, b = ascending.gather(-1, lo), ascending.gather(-1, hi)
    out = a + (pos - lo) * (b - a)
    return torch.where(m > 0, out, torch.zeros_like(out))


class AlignmentNet(nn.Module):
    """(B, n, 3) centred points + mask -> (B, 3, 3) raw matrix M estimating the root rotation.

    Rotation-equivariant by construction. The network sees only rotation-invariant
    descriptors (invariant_descriptors) and predicts, per point, its coordinates along
    two axes of the target frame (`axes`; invariant quantities) and a weight. Those two
    columns r of M are the weighted least-squares solutions of r . x_i = predicted
    coordinate over the points x_i, normalised; the third is their cross product in
    right-handed order (invariants cannot tell a cloud from its mirror image, so the
    third coordinate is not predicted). M(R x) = R M(x) for any rotation R.
    The two axes must be ones along which the cloud spreads: a coordinate near 0 for
    every point leaves its column undetermined. Body: back (y) and up (z), so left =
    y x z; hand: along the hand (x) and across it (y), so the palm normal = x x y.
    Training: RoMo Eq. 1 on M (alignment_loss) plus the per-point coordinates
    (canonical_loss), a dense signal that trains much faster than M alone; `rotation`
    projects M onto SO(3) before use.
    """

    def __init__(self, width: int = 64, depth: int = 2, k: int = 16, n_neighbours: int = 8, axes: tuple = (1, 2),
                 dropout: float = 0.0):
        super().__init__()
        if tuple(axes) not in ((1, 2), (0, 1), (0, 2)):
            raise ValueError(f"AlignmentNet: axes must be (1, 2), (0, 1) or (0, 2), got {axes}")
        self.axes = tuple(axes)
        self.n_neighbours = n_neighbours
        self.encoder = PointEncoder(1 + n_neighbours + len(QUANTILES), width, depth, k, dropout=dropout)
        self.head = nn.Sequential(nn.Linear(width, width), nn.GELU(), nn.Linear(width, 3))

    def predict(self, points: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(M (B, 3, 3), canonical (B, n, 2): each point's predicted coordinates along `axes`, metres)."""
        h = self.encoder(invariant_descriptors(points, mask, self.n_neighbours), mask, positions=points)
        out = self.head(h)
        canonical = out[..., :2]
        w = nn.functional.softplus(out[..., 2]) * mask  # (B, n)
        eye = torch.eye(3, dtype=points.dtype, device=points.device)
        A = torch.einsum("bn,bni,bnj->bij", w, points, points) + 1e-4 * eye
        rhs = torch.einsum("bn,bni,bnc->bic", w, points, canonical)  # (B, 3, 2)
        a, b = nn.functional.normalize(torch.linalg.solve(A, rhs), dim=1, eps=1e-6).unbind(2)
        if self.axes == (1, 2):
            columns = [torch.linalg.cross(a, b), a, b]
        elif self.axes == (0, 1):
            columns = [a, b, torch.linalg.cross(a, b)]
        else:  # (0, 2): y = z x x
            columns = [a, torch.linalg.cross(b, a), b]
        return torch.stack(columns, -1), canonical

    def forward(self, points: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        return self.predict(points, mask)[0]


def canonical_loss(canonical: torch.Tensor, points: torch.Tensor, mask: torch.Tensor, R_true: torch.Tensor,
                   radius: float = 1.5, axes: tuple = (1, 2)) -> torch.Tensor:
    """Mean squared error (m^2) of the predicted coordinates (B, n, 2) along `axes` against the
    points' true target-frame coordinates R^T x, over valid points within `radius` metres of
    the centre (ghosts far from the body have no coordinates a body could predict; the
    least-squares weights learn to ignore them through Eq. 1)."""
    target = torch.einsum("bji,bnj->bni", R_true, points)[..., list(axes)]
    near = mask & (points.norm(dim=-1) < radius)
    return (canonical - target).pow(2).sum(-1)[near].mean() if near.any() else canonical.sum() * 0


def alignment_loss(M: torch.Tensor, R_true: torch.Tensor, ortho_weight: float = 0.1) -> torch.Tensor:
    """RoMo Eq. 1: ||M - R||_F^2 + w ||M M^T - I||_F^2, averaged over the batch. M, R: (B, 3, 3)."""
    eye = torch.eye(3, dtype=M.dtype, device=M.device)
    fit = (M - R_true).pow(2).sum((1, 2))
    ortho = (M @ M.transpose(1, 2) - eye).pow(2).sum((1, 2))
    return (fit + ortho_weight * ortho).mean()


def rotation(M: torch.Tensor) -> torch.Tensor:
    """The proper rotation nearest to each M (B, 3, 3) in Frobenius norm (SVD, det fixed to +1)."""
    U, _, Vh = torch.linalg.svd(M)
    d = torch.sign(torch.linalg.det(U @ Vh))
    D = torch.diag_embed(torch.stack([torch.ones_like(d), torch.ones_like(d), d], -1))
    return U @ D @ Vh
