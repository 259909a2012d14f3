"""Alignment network: the body's global orientation from the raw cloud (RoMo Sec. 3.1, Eq. 1)."""
from __future__ import annotations

import torch
from torch import nn

from romo.nets.layers import PointEncoder, masked_max


class AlignmentNet(nn.Module):
    """(B, n, 3) centred points + mask -> (B, 3, 3) raw matrix M estimating the root rotation.

    M is trained towards the root's global rotation with an orthogonality term
    (alignment_loss); `rotation` projects it onto SO(3) before use.
    """

    def __init__(self, width: int = 64, depth: int = 2, k: int = 16):
        super().__init__()
        self.encoder = PointEncoder(3, width, depth, k)
        self.head = nn.Sequential(nn.Linear(width, width), nn.GELU(), nn.Linear(width, 9))

    def forward(self, points: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        return self.head(masked_max(self.encoder(points, mask), mask)).view(-1, 3, 3)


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
