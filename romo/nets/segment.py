"""Segmentation network: body / left hand / right hand / ghost per point."""
from __future__ import annotations

import torch
from torch import nn

from romo.nets.layers import PointEncoder

CLASSES = ("body", "left_hand", "right_hand", "ghost")


class SegmentationNet(nn.Module):
    """(B, n, 3) aligned points + mask -> (B, n, 4) class logits (CLASSES)."""

    def __init__(self, width: int = 64, depth: int = 2, k: int = 16, dropout: float = 0.0):
        super().__init__()
        self.encoder = PointEncoder(3, width, depth, k, dropout=dropout)
        self.head = nn.Linear(width, len(CLASSES))

    def forward(self, points: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        return self.head(self.encoder(points, mask))


def segmentation_loss(logits: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Cross-entropy over valid points. logits (B, n, C), target (B, n) class ids."""
    return nn.functional.cross_entropy(logits[mask], target[mask])
