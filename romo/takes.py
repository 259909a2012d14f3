"""The takes that flow between stages: plain dataclasses of numpy arrays (metres, Z up, frames first)."""
from __future__ import annotations

import operator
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

    def frame(self, t: int) -> np.ndarray:
        """(n_t, 3) float32 metres: the points of frame t (a view, not a copy)."""
        t = operator.index(t)
        if not -self.n_frames <= t < self.n_frames:
            raise ValueError(f"frame {t}: expected an index into the take's {self.n_frames} frames")
        t = t % self.n_frames
        return self.points[self.offsets[t]:self.offsets[t + 1]]

    @classmethod
    def from_padded(cls, points, rate: float) -> RawTake:
        """A raw take from a padded array: points (T, M, 3) metres, frames first, a row with
        any NaN coordinate not seen in its frame (C3dCapture.unlabeled's layout). Slots
        carry no identity: they are flattened frame by frame, in slot order. Convert
        millimetres to metres first (ezc3d's points[:3].T holds the file's units)."""
        pts = np.asarray(points)
        if pts.ndim != 3 or pts.shape[2] != 3:
            raise ValueError(f"points: expected a padded array (T, M, 3) in metres, got shape {pts.shape}")
        if not np.issubdtype(pts.dtype, np.floating):
            raise ValueError(f"points: expected floats (NaN for a point not seen), got dtype {pts.dtype}")
        seen = ~np.isnan(pts).any(-1)
        if np.isinf(pts[seen]).any():
            t, m = np.argwhere(np.isinf(pts).any(-1) & seen)[0]
            raise ValueError(f"points: frame {t}, slot {m} is {pts[t, m].tolist()}; expected finite "
                             "coordinates, or NaN for a point not seen")
        offsets = np.r_[0, np.cumsum(seen.sum(1))].astype(np.int64)
        return cls(pts[seen].astype(np.float32), offsets, rate)

    @classmethod
    def from_frames(cls, frames, rate: float) -> RawTake:
        """A raw take from one (n_t, 3) array of points (metres) per frame; n_t may be 0."""
        arrays = []
        for t, f in enumerate(frames):
            a = np.asarray(f, np.float32)
            if a.size == 0:
                a = a.reshape(0, 3)
            if a.ndim != 2 or a.shape[1] != 3:
                raise ValueError(f"frames[{t}]: expected an (n, 3) array of points in metres, got shape {a.shape}")
            arrays.append(a)
        counts = [len(a) for a in arrays]
        points = np.concatenate(arrays) if arrays else np.zeros((0, 3), np.float32)
        return cls(points, np.r_[0, np.cumsum(counts)].astype(np.int64), rate)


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

    @property
    def mean_confidence(self) -> float:
        """Mean point_confidence of the labeled points (NaN when no point is labeled): a
        take of the model's own suit labels at about 0.9, another marker set far lower
        (docs/labeling.md, "When the labels are in doubt")."""
        labeled = self.point_labels >= 0
        return float(self.point_confidence[labeled].mean()) if labeled.any() else float("nan")
