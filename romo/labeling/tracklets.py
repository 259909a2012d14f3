"""The tracklet stage of labeling, with thresholds that follow the frame rate."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from romo import kernels


@dataclass(frozen=True)
class TrackletConfig:
    """Tracklet thresholds in time and space, independent of the frame rate.

    window_s: seconds spanned by the edge window; W = max(1, round(window_s * rate)) frames.
        A tracklet is a clique over its window, so th_pos must cover how far a marker
        moves in window_s (else tracklets break every W frames).
    th_pos: metres, the largest distance of two points of one tracklet within the window.
    th_fet: largest 1 - cos between two points' features (ignored without features).
    lam: metres per unit of 1 - cos in the edge weight.
    q: order of the L-q norm that pools confidences per tracklet (0: voting).

    Defaults measured on the labeled real captures of ../shared/data/c3d/raw at 240 Hz
    with positions only (see the issue notes): window 1/60 s, 4 cm.
    """

    window_s: float = 1.0 / 60.0
    th_pos: float = 0.04
    th_fet: float = 0.5
    lam: float = 0.05
    q: float = 1.0

    def __post_init__(self):
        if not (self.window_s > 0 and self.th_pos > 0 and self.th_fet >= 0 and self.lam >= 0 and self.q >= 0):
            raise ValueError(f"TrackletConfig: expected window_s, th_pos > 0 and th_fet, lam, q >= 0, got {self}")

    def window(self, rate: float) -> int:
        """The edge window in frames at `rate` Hz."""
        if not rate > 0:
            raise ValueError(f"rate: expected > 0 Hz, got {rate}")
        return max(1, int(round(self.window_s * rate)))


def tracklets_of(points: np.ndarray, offsets: np.ndarray, rate: float, config: TrackletConfig = TrackletConfig(),
                 features: np.ndarray | None = None) -> np.ndarray:
    """Tracklet id per point (P,) for a raw cloud (points (P, 3) metres, offsets (T + 1,)) at `rate` Hz."""
    return kernels.build_tracklets(points, offsets, features, window=config.window(rate), th_pos=config.th_pos,
                                   th_fet=config.th_fet, lam=config.lam)
