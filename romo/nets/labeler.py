"""Per-part labeling network: point features, scores against the part's labels, Sinkhorn."""
from __future__ import annotations

import torch
from torch import nn

from romo.nets.layers import PointEncoder
from romo.nets.sinkhorn import sinkhorn_log_torch


class LabelerNet(nn.Module):
    """(B, n, 3) aligned points of one part + mask -> point features f (B, n, width) and the
    log assignment (B, n + 1, L + 1) against the part's L labels plus dustbins.

    Scores are scaled dot products of point features with learned label embeddings; the
    dustbin score is learned (SuperGlue's alpha).
    """

    def __init__(self, n_labels: int, width: int = 64, depth: int = 2, k: int = 16, iters: int = 20,
                 dropout: float = 0.0):
        super().__init__()
        self.encoder = PointEncoder(3, width, depth, k, dropout=dropout)
        self.proj = nn.Linear(width, width)
        self.labels = nn.Parameter(torch.randn(n_labels, width) / width**0.5)
        self.dustbin = nn.Parameter(torch.tensor(1.0))
        self.iters = iters
        self.width = width

    def scores(self, points: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Point features (B, n, width) and matching scores (B, n, L), before Sinkhorn."""
        f = self.encoder(points, mask)
        return f, self.proj(f) @ self.labels.T / self.labels.shape[1] ** 0.5

    def forward(self, points: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        f, scores = self.scores(points, mask)
        return f, sinkhorn_log_torch(scores, self.dustbin, self.iters, mask.sum(1))


def assignment_loss(log_p: torch.Tensor, target: torch.Tensor, mask: torch.Tensor, null_weight: float = 0.1) -> torch.Tensor:
    """Weighted negative log-likelihood of the true assignment (RoMo Sec. 3.1).

    target (B, n): label id of each point or -1 for a ghost (its dustbin column). Labels
    absent from a frame belong to the dustbin row. Entries involving the dustbin weigh
    `null_weight`, so that the common null label does not drown the matches.
    """
    B, n1, L1 = log_p.shape
    n, L = n1 - 1, L1 - 1
    is_ghost = target < 0
    col = torch.where(is_ghost, torch.full_like(target, L), target)
    point_ll = log_p[:, :n].gather(2, col[..., None])[..., 0]  # (B, n)
    w = torch.where(is_ghost, torch.full_like(point_ll, null_weight), torch.ones_like(point_ll))
    point_term = -(w * point_ll)[mask].sum()
    present = torch.zeros(B, L + 1, dtype=torch.bool, device=log_p.device)  # column L collects ghosts/padding
    present.scatter_(1, torch.where(mask & ~is_ghost, target, torch.full_like(target, L)), torch.ones_like(target, dtype=torch.bool))
    absent = ~present[:, :L]
    absent_term = -(null_weight * log_p[:, n, :L])[absent].sum()
    count = mask.sum() + absent.sum()
    return (point_term + absent_term) / count.clamp(min=1)
