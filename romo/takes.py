"""The takes that flow between stages: plain dataclasses of numpy arrays (metres, Z up, frames first)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class RawTake:
    """An unlabeled capture: points (P, 3) float32 metres, offsets (T + 1,) int64, rate in Hz."""

    points: np.ndarray
    offsets: np.ndarray
    rate: float

    def __post_init__(self):
        pts, off = np.asarray(self.points), np.asarray(self.offsets)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise ValueError(f"RawTake: points must be (P, 3), got {pts.shape}")
        if off.ndim != 1 or len(off) < 1 or off[0] != 0 or off[-1] != len(pts) or (np.diff(off) < 0).any():
            raise ValueError("RawTake: offsets must be (T + 1,) non-decreasing from 0 to P")
        if not self.rate > 0:
            raise ValueError(f"RawTake: rate must be > 0 Hz, got {self.rate}")
        pts = pts.astype(np.float32, copy=False)
        finite = np.isfinite(pts).all(1)
        if not finite.all():
            bad = int(np.argmin(finite))
            raise ValueError(f"RawTake: points must be finite (a point not seen is left out of its frame), "
                             f"point {bad} is {pts[bad].tolist()}")
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "offsets", off.astype(np.int64, copy=False))

    @property
    def n_frames(self) -> int:
        return len(self.offsets) - 1


@dataclass(frozen=True, eq=False)
class LabeledTake:
    """A labeled take.

    markers: (T, N, 3) float32 metres, NaN where a label is not seen.
    point_labels: (P,) int32 label of every input point, -1 for ghosts.
    point_confidence: (P,) float32 the Sinkhorn confidence of each point's label (its dustbin's for ghosts).
    marker_names: N label names; rate: Hz.
    """

    markers: np.ndarray
    point_labels: np.ndarray
    point_confidence: np.ndarray
    marker_names: tuple[str, ...]
    rate: float
