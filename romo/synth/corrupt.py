"""Corruption profiles: occlusion, ghosts, jitter, marker slip, label swaps, global placement.

Every part can be switched off; `PROFILES` holds the named ones. Rates follow
the real statistics in ../shared/data/occlusion (see occlusion.py).
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np


@dataclass(frozen=True)
class CorruptionProfile:
    """What happens to clean markers on their way to a raw point cloud.

    body_occlusion, hand_occlusion: target mean missing rate of body and finger markers
        (None: the real statistics' own rates; 0: none).
    jitter: metres, uniform positional noise in [-jitter, jitter] per axis.
    duplicate_rate: expected near-duplicate ghosts per frame (1-3 cm from a marker), before
        occlusion: a duplicate shows only in the frames its marker is seen, so a profile
        with missing rate r gives about (1 - r) times this many.
    reflection_rate: expected reflection ghosts per frame (5-30 cm from the body).
    static_ghosts: fixed points in the capture volume for the whole take.
    ghost_duration: mean lifetime of a duplicate or reflection ghost, frames (geometric).
    slip_events: expected marker slip events per 1000 frames (a marker drifts up to 2 cm and back).
    swap_events: expected label swaps per 1000 frames (two markers of one part exchange labels
        for a while; applied to the labeled markers, not the raw cloud).
    rotate: a random rotation about the vertical for the take ("take"), for every frame
        ("frame", for single-frame training samples) or none ("none").
    volume: half-size (metres) of the square floor area the take is moved within.
    """

    body_occlusion: float | None = 0.005
    hand_occlusion: float | None = 0.06
    jitter: float = 0.002
    duplicate_rate: float = 0.5
    reflection_rate: float = 0.5
    static_ghosts: int = 2
    ghost_duration: float = 10.0
    slip_events: float = 0.5
    swap_events: float = 0.0
    rotate: str = "take"
    volume: float = 2.0

    def __post_init__(self):
        for name in ("jitter", "duplicate_rate", "reflection_rate", "ghost_duration", "slip_events", "swap_events", "volume"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"CorruptionProfile.{name}: expected a finite value >= 0, got {v}")
        for name in ("body_occlusion", "hand_occlusion"):
            v = getattr(self, name)
            if v is not None and not 0 <= v < 1:
                raise ValueError(f"CorruptionProfile.{name}: expected a rate in [0, 1) or None, got {v}")
        if self.rotate not in ("take", "frame", "none"):
            raise ValueError(f"CorruptionProfile.rotate: expected 'take', 'frame' or 'none', got {self.rotate!r}")
        if self.static_ghosts < 0 or self.ghost_duration < 1:
            raise ValueError("CorruptionProfile: static_ghosts must be >= 0 and ghost_duration >= 1")

    def with_jitter(self, level: str) -> CorruptionProfile:
        """The profile with one of the named jitter levels ('0.2cm', '0.5cm', '1cm')."""
        levels = {"0.2cm": 0.002, "0.5cm": 0.005, "1cm": 0.01}
        if level not in levels:
            raise ValueError(f"jitter level: expected one of {sorted(levels)}, got {level!r}")
        return replace(self, jitter=levels[level])


PROFILES = {
    # RoMo's studio data: body 0.5 %, hands 6 % missing.
    "production": CorruptionProfile(),
    # GRAB-like: 15 % of all markers missing, more ghosts and noise.
    "grab": CorruptionProfile(body_occlusion=0.15, hand_occlusion=0.15, jitter=0.005, duplicate_rate=1.0, reflection_rate=1.0),
    "clean": CorruptionProfile(body_occlusion=0.0, hand_occlusion=0.0, jitter=0.0, duplicate_rate=0.0, reflection_rate=0.0,
                               static_ghosts=0, slip_events=0.0, rotate="none", volume=0.0),
}


def profile(name_or_profile) -> CorruptionProfile:
    """A CorruptionProfile, or the named one of PROFILES (ValueError for an unknown name)."""
    if isinstance(name_or_profile, CorruptionProfile):
        return name_or_profile
    if name_or_profile not in PROFILES:
        raise ValueError(f"profile: expected one of {sorted(PROFILES)} or a CorruptionProfile, got {name_or_profile!r}")
    return PROFILES[name_or_profile]


def yaw_matrices(angles: np.ndarray) -> np.ndarray:
    """(T,) angles (radians) -> (T, 3, 3) rotations about Z."""
    c, s = np.cos(angles), np.sin(angles)
    R = np.zeros(angles.shape + (3, 3))
    R[..., 0, 0], R[..., 0, 1], R[..., 1, 0], R[..., 1, 1], R[..., 2, 2] = c, -s, s, c, 1
    return R


def ghost_events(rate: float, duration: float, n_frames: int, rng: np.random.Generator):
    """Ghost lifetimes: (start, length) arrays with a Poisson number of events so that
    `rate` ghosts are alive per frame on average."""
    n = rng.poisson(rate * n_frames / duration) if rate > 0 and n_frames else 0
    start = rng.integers(-int(duration), n_frames, n)
    length = rng.geometric(1.0 / duration, n)
    return start, length


def slip_offsets(n_frames: int, n_markers: int, events_per_1000: float, rng: np.random.Generator) -> np.ndarray:
    """(T, N, 3) smooth marker slips: a marker drifts up to 2 cm and back over 0.5-4 s (at 120 Hz)."""
    out = np.zeros((n_frames, n_markers, 3))
    n = rng.poisson(events_per_1000 * n_frames / 1000.0)
    for _ in range(n):
        m = rng.integers(n_markers)
        length = int(rng.integers(60, 480))
        start = int(rng.integers(-length // 2, n_frames))
        t = np.arange(max(0, start), min(n_frames, start + length))
        if len(t) == 0:
            continue
        bump = np.sin(np.pi * (t - start) / length) ** 2  # 0 -> 1 -> 0, smooth
        direction = rng.normal(size=3)
        direction *= rng.uniform(0.005, 0.02) / np.linalg.norm(direction)
        out[t, m] += bump[:, None] * direction
    return out
