"""The compiled kernels, as the rest of romo (and users) call them.

Every function takes and returns numpy arrays and checks its input once at
the boundary (ValueError naming the argument, the expected and the actual
shape or dtype). Conventions (metres, frames first, column vectors,
row-major (..., 3, 3) rotations) are in docs/conventions.md. Float kernels
accept float32 or float64 and answer in the same precision; the GIL is
released while they run and they use OpenMP threads over frames.

Batched network tensors are padded: (B, n, ...) plus ``counts`` (B,) of valid
rows. Ragged takes are flat: (P, 3) points plus ``offsets`` (T + 1,);
:func:`pad_ragged` turns the second form into the first.
"""
from __future__ import annotations

import numpy as np

from romo._core import (
    build_tracklets,
    distance_descriptors,
    edge_extrema,
    edge_features,
    forward_kinematics,
    get_num_threads,
    has_openmp,
    inverse_kinematics,
    kabsch,
    knn_features,
    knn_positions,
    label_candidates,
    labels_from_candidates,
    rigid_residuals,
    set_num_threads,
    sinkhorn_log,
    skin_markers,
    swing_rotation,
    tracklet_edges,
    tracklet_labels,
    tracklet_score_sums,
    twist_rotation,
    twist_swing,
)

__all__ = [
    "build_tracklets",
    "distance_descriptors",
    "edge_extrema",
    "edge_features",
    "forward_kinematics",
    "get_num_threads",
    "has_openmp",
    "inverse_kinematics",
    "kabsch",
    "knn_features",
    "knn_positions",
    "label_candidates",
    "labels_from_candidates",
    "pad_ragged",
    "rigid_residuals",
    "set_num_threads",
    "sinkhorn_log",
    "skin_markers",
    "swing_rotation",
    "tracklet_edges",
    "tracklet_labels",
    "tracklet_score_sums",
    "twist_rotation",
    "twist_swing",
]


def pad_ragged(values: np.ndarray, offsets: np.ndarray, fill: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Pads a flat ragged array into frames.

    Args:
        values: (P, ...) rows of all frames, frame t being ``values[offsets[t]:offsets[t+1]]``.
        offsets: (T + 1,) non-decreasing ints, ``offsets[0] == 0`` and ``offsets[-1] == P``.
        fill: value of the padding rows.

    Returns:
        (padded, counts): (T, n_max, ...) array of values' dtype and (T,) int64 row counts.
    """
    values = np.asarray(values)
    offsets = np.asarray(offsets)
    if offsets.ndim != 1 or offsets.size < 1 or not np.issubdtype(offsets.dtype, np.integer):
        raise ValueError(f"offsets: expected a (T + 1,) integer array, got shape {offsets.shape} dtype {offsets.dtype}")
    counts = np.diff(offsets).astype(np.int64)
    if offsets[0] != 0 or offsets[-1] != len(values) or (counts < 0).any():
        raise ValueError(
            f"offsets: expected non-decreasing values from 0 to P = {len(values)}, got {offsets[0]} .. {offsets[-1]}"
        )
    T, n_max = len(counts), int(counts.max(initial=0))
    padded = np.full((T, n_max) + values.shape[1:], fill, dtype=values.dtype)
    rows = np.arange(len(values)) - np.repeat(offsets[:-1], counts)
    padded[np.repeat(np.arange(T), counts), rows] = values
    return padded, counts


def repack(points: np.ndarray, keep: np.ndarray, *per_point: np.ndarray, fill=(0, -1)) -> tuple[np.ndarray, ...]:
    """Keeps the points where keep (B, n) is True, packed to the front of a new padded batch.

    Returns (points (B, m, 3), mask (B, m), *per_point arrays (B, m) filled with `fill[i]`)
    with m the largest kept count (at least 1)."""
    order = np.argsort(~keep, axis=1, kind="stable")
    count = keep.sum(1)
    m = max(1, int(count.max()) if len(count) else 1)
    order = order[:, :m]
    mask = np.arange(m)[None] < count[:, None]
    out = [np.where(mask[..., None], np.take_along_axis(points, order[..., None], 1), 0).astype(points.dtype), mask]
    for arr, f in zip(per_point, fill[1:] + (fill[-1],) * len(per_point)):
        out.append(np.where(mask, np.take_along_axis(arr, order, 1), f))
    return tuple(out)


def centre_frames(points: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Padded frames (B, n, 3) metres, mask (B, n) -> (each frame minus the mean of its valid
    points, float32, padding 0; the means (B, 3), 0 for an empty frame)."""
    counts = mask.sum(1)
    centre = np.where(mask[..., None], points, 0).sum(1) / np.maximum(counts, 1)[:, None]
    return np.where(mask[..., None], points - centre[:, None], 0).astype(np.float32), centre
