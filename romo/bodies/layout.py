"""Marker layout: marker names, the part each belongs to, rest positions and skinning weights."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from romo.bodies.skeleton import _as_names, index_of

PARTS = ("body", "left_hand", "right_hand")  # part ids 0, 1, 2


@dataclass(frozen=True, eq=False)
class MarkerLayout:
    """A marker suit on a skeleton.

    Attributes:
        names: N marker names.
        parts: (N,) int8 part id per marker, indexing PARTS (body, left hand, right hand).
        rest_positions: (N, 3) float32 global rest (T-pose) positions, metres.
        weights: (N, K) float32 skinning weights, non-negative, rows summing to 1.
    """

    names: tuple[str, ...]
    parts: np.ndarray
    rest_positions: np.ndarray
    weights: np.ndarray

    def __post_init__(self):
        names = _as_names(self.names, "MarkerLayout")
        N = len(names)
        parts = np.asarray(self.parts)
        rest = np.asarray(self.rest_positions, np.float32)
        weights = np.asarray(self.weights, np.float32)
        if parts.shape != (N,) or not np.isin(parts, range(len(PARTS))).all():
            raise ValueError(f"MarkerLayout: parts must be ({N},) ids in 0..{len(PARTS) - 1} ({', '.join(PARTS)})")
        if rest.shape != (N, 3) or not np.isfinite(rest).all():
            raise ValueError(f"MarkerLayout: rest_positions must be finite ({N}, 3), got {rest.shape}")
        if weights.ndim != 2 or weights.shape[0] != N or (weights < 0).any() or not np.isfinite(weights).all():
            raise ValueError(f"MarkerLayout: weights must be non-negative ({N}, K), got {weights.shape}")
        sums = weights.sum(1)
        if N and np.abs(sums - 1).max() > 1e-4:
            bad = [names[i] for i in np.nonzero(np.abs(sums - 1) > 1e-4)[0]]
            raise ValueError(f"MarkerLayout: weights of each marker must sum to 1; they do not for {bad}")
        for name, value in (("names", names), ("parts", parts.astype(np.int8)), ("rest_positions", rest), ("weights", weights)):
            object.__setattr__(self, name, value)
            if isinstance(value, np.ndarray):
                value.setflags(write=False)

    @property
    def n_markers(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        """Index of a marker by name (ValueError listing the markers when absent)."""
        return index_of(self.names, name, "marker")

    def part_indices(self, part: str) -> np.ndarray:
        """Indices of the markers of one part ('body', 'left_hand' or 'right_hand')."""
        if part not in PARTS:
            raise ValueError(f"part: expected one of {PARTS}, got {part!r}")
        return np.nonzero(self.parts == PARTS.index(part))[0]
