"""Padded training batches from synthetic takes (frames drawn at random).

A batch holds, per frame, the raw cloud centred on its mean, the true root
rotation (the alignment target), the part of each point (0 body, 1 left hand,
2 right hand, 3 ghost) and its marker label (-1 ghost).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from romo.kernels import pad_ragged
from romo.synth.takes import SynthTake


@dataclass(frozen=True, eq=False)
class FrameBatch:
    """points (B, n, 3) float32 centred metres; mask (B, n) bool; parts (B, n) int64 (3 = ghost);
    labels (B, n) int64 (-1 ghost); root_rot (B, 3, 3) float32; centre (B, 3) the removed mean."""

    points: np.ndarray
    mask: np.ndarray
    parts: np.ndarray
    labels: np.ndarray
    root_rot: np.ndarray
    centre: np.ndarray


def sample_frames(take: SynthTake, layout_parts: np.ndarray, n_frames: int, rng: np.random.Generator) -> FrameBatch:
    """n_frames random frames of a take as a padded batch (layout_parts: (N,) part id of each marker)."""
    if take.n_frames == 0:
        raise ValueError("sample_frames: the take has no frames")
    frames = rng.integers(0, take.n_frames, n_frames)
    starts, ends = take.offsets[frames], take.offsets[frames + 1]
    idx = np.concatenate([np.arange(s, e) for s, e in zip(starts, ends)])
    offsets = np.r_[0, np.cumsum(ends - starts)]
    pts, counts = pad_ragged(take.points[idx], offsets)
    labels, _ = pad_ragged(take.labels[idx].astype(np.int64), offsets, fill=-1)
    parts = np.where(labels >= 0, np.asarray(layout_parts)[np.maximum(labels, 0)], 3).astype(np.int64)
    mask = np.arange(pts.shape[1])[None] < counts[:, None]
    centre = np.where(mask[..., None], pts, 0).sum(1) / np.maximum(counts, 1)[:, None]
    pts = np.where(mask[..., None], pts - centre[:, None], 0).astype(np.float32)
    # The root's global rotation is its local one (it has no parent).
    return FrameBatch(pts, mask, parts, labels, take.local_rot[frames, 0].astype(np.float32), centre.astype(np.float32))
