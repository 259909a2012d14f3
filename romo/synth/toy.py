"""Toy point clouds for trying the kernels (examples, notebooks): markers drifting in a
body-sized box with ghosts and drops, and Sinkhorn confidences from scores that favour
the truth. No body model and no real statistics: for realistic takes use make_take.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from romo import kernels


@dataclass(frozen=True)
class ToyConfig:
    """Size of a toy take: frames, markers, ghosts per frame, share of markers dropped, seed."""

    frames: int = 600
    markers: int = 73
    ghosts: int = 4
    drop_rate: float = 0.02
    seed: int = 0


def spread_points(n: int, rng: np.random.Generator, min_gap: float = 0.12) -> np.ndarray:
    """n points in a body-sized box (0.6 x 0.4 x 1.8 m) at least `min_gap` metres apart, like a suit's markers."""
    pts: list[np.ndarray] = []
    while len(pts) < n:
        p = rng.uniform([-0.3, -0.2, 0.0], [0.3, 0.2, 1.8])
        if all(np.linalg.norm(p - q) >= min_gap for q in pts):
            pts.append(p)
    return np.array(pts)


def synthetic_cloud(cfg: ToyConfig, rng: np.random.Generator):
    """Markers drifting about a body-sized volume (metres), shuffled per frame.

    Returns points (P, 3) float32, offsets (T + 1,), truth (P,) marker id or -1 (ghost).
    """
    rest = spread_points(cfg.markers, rng)
    t = np.arange(cfg.frames)[:, None, None] / 30.0
    phase = rng.uniform(0, 2 * np.pi, (1, cfg.markers, 3))
    pos = rest[None] + 0.05 * np.sin(2 * np.pi * 0.5 * t + phase) + np.array([0.3, 0, 0]) * t  # walks at 0.3 m/s
    points, truth, offsets = [], [], [0]
    for f in range(cfg.frames):
        seen = np.nonzero(rng.random(cfg.markers) >= cfg.drop_rate)[0]
        ghosts = pos[f, rng.integers(0, cfg.markers, cfg.ghosts)] + rng.normal(0, 0.05, (cfg.ghosts, 3))
        cloud = np.concatenate([pos[f, seen], ghosts])
        labels = np.concatenate([seen, np.full(cfg.ghosts, -1)])
        order = rng.permutation(len(cloud))
        points.append(cloud[order])
        truth.append(labels[order])
        offsets.append(offsets[-1] + len(cloud))
    return np.concatenate(points).astype(np.float32), np.array(offsets), np.concatenate(truth)


def noisy_confidences(truth: np.ndarray, n_labels: int, rng: np.random.Generator, offsets: np.ndarray):
    """Per-frame Sinkhorn confidences (P, L + 1) from scores that favour the true label."""
    padded_truth, counts = kernels.pad_ragged(truth, offsets, fill=-1)
    B, n = padded_truth.shape
    scores = rng.normal(0, 1.0, (B, n, n_labels)).astype(np.float32)
    b, i = np.nonzero((padded_truth >= 0) & (np.arange(n)[None] < counts[:, None]))
    scores[b, i, padded_truth[b, i]] += 6.0
    log_p = kernels.sinkhorn_log(scores, -1.0, 50, counts)
    rows = np.concatenate([log_p[t, : counts[t]] for t in range(B)])
    cols = np.r_[np.arange(n_labels), log_p.shape[2] - 1]
    return np.exp(rows[:, cols])
