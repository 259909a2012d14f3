"""Occlusion gaps drawn from real capture statistics (../shared/data/occlusion)."""
from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class OcclusionStats:
    """Per-marker occlusion statistics of a real capture set.

    Attributes:
        rate: (M,) fraction of frames each marker is missing.
        gap_hist: (M, L) histogram of occlusion gap lengths in frames (index = length).
    """

    rate: np.ndarray
    gap_hist: np.ndarray

    @classmethod
    def from_npz(cls, path: str | os.PathLike) -> OcclusionStats:
        """Reads `missing_arr` (M, 2) [frames missing, frames total] and `gap_arr` (M, L)."""
        try:
            with np.load(path, allow_pickle=False) as f:
                if not {"missing_arr", "gap_arr"} <= set(f.files):
                    raise ValueError(f"{path}: expected missing_arr and gap_arr (occlusion statistics)")
                missing, gaps = f["missing_arr"].astype(np.float64), f["gap_arr"].astype(np.float64)
        except (OSError, EOFError) as e:
            raise ValueError(f"{path}: cannot read occlusion statistics ({e})") from None
        if missing.ndim != 2 or missing.shape[1] != 2 or len(gaps) != len(missing) or (missing[:, 1] <= 0).any():
            raise ValueError(f"{path}: malformed occlusion statistics {missing.shape}, {gaps.shape}")
        return cls(missing[:, 0] / missing[:, 1], gaps)

    @property
    def n_markers(self) -> int:
        return len(self.rate)

    def gap_pmf(self, i: int) -> np.ndarray:
        """(L,) gap-length distribution of marker i (the pooled one if it has no gaps recorded)."""
        h = self.gap_hist[i]
        if h.sum() == 0:
            h = self.gap_hist.sum(0)
        h = h.copy()
        h[0] = 0  # a gap lasts at least one frame
        return h / h.sum()

    def mean_gap(self, i: int) -> float:
        """Mean occlusion gap of marker i, frames."""
        pmf = self.gap_pmf(i)
        return float((pmf * np.arange(len(pmf))).sum())


def scaled_rates(rates: np.ndarray, target_rate, max_rate: float = 0.9) -> np.ndarray:
    """Per-marker rates with the real relative rates and mean `target_rate` (scalar), or
    `target_rate` itself when it is (M,); capped at `max_rate`, the excess of capped markers
    spread over the others so that the mean still hits the target when it can."""
    rates = np.asarray(rates, np.float64)
    if target_rate is None:
        return np.clip(rates, 0.0, max_rate)
    if np.ndim(target_rate) > 0:
        return np.clip(np.broadcast_to(np.asarray(target_rate, np.float64), rates.shape), 0.0, max_rate)
    target = float(target_rate) * len(rates)
    out = rates * (target_rate / max(rates.mean(), 1e-12))
    for _ in range(len(rates)):  # water-filling: at most one marker newly capped per round
        capped = out >= max_rate
        out = np.where(capped, max_rate, out)
        free = rates[~capped].sum()
        if not capped.any() or free <= 0:
            break
        want = (target - max_rate * capped.sum()) / free
        new = np.where(capped, max_rate, rates * want)
        if np.allclose(new, out):
            break
        out = new
    return np.clip(out, 0.0, max_rate)


def occlusion_mask(stats: OcclusionStats, n_frames: int, target_rate: float | np.ndarray | None,
                   rng: np.random.Generator, max_rate: float = 0.9) -> np.ndarray:
    """(T, M) bool, True where a marker is occluded.

    Each marker alternates visible and occluded runs. Occluded runs draw their
    length from the marker's real gap histogram; visible runs are geometric
    with the mean that gives the marker's rate r_i = mean_gap / (mean_gap +
    mean_visible). Rates are the real per-marker rates scaled so that their
    mean is `target_rate` (a scalar, or (M,) per marker; None keeps the real
    rates), capped at `max_rate`. The first frame starts occluded with
    probability r_i, as in a stationary sequence.
    """
    M = stats.n_markers
    rates = scaled_rates(stats.rate, target_rate, max_rate)
    out = np.zeros((n_frames, M), bool)
    for i in range(M):
        r = rates[i]
        if r <= 0 or n_frames == 0:
            continue
        pmf = stats.gap_pmf(i)
        mean_gap = float((pmf * np.arange(len(pmf))).sum())
        mean_vis = mean_gap * (1 - r) / r
        # Enough runs to cover the take with room to spare, drawn at once.
        n_runs = int(2 * n_frames / (mean_gap + mean_vis) + 10)
        gaps = rng.choice(len(pmf), size=n_runs, p=pmf)
        vis = rng.geometric(1.0 / (1.0 + mean_vis), size=n_runs) - 1 if mean_vis > 0 else np.zeros(n_runs, int)
        lengths = np.empty(2 * n_runs, np.int64)
        start_occluded = rng.random() < r
        # Runs alternate occluded / visible, starting with the state drawn above;
        # the first run starts at a random point inside it (stationary start).
        first, second = (gaps, vis) if start_occluded else (vis, gaps)
        lengths[0::2], lengths[1::2] = first, second
        lengths[0] = int(rng.integers(0, lengths[0] + 1))
        ends = np.cumsum(lengths)
        starts = ends - lengths
        occluded_runs = np.arange(2 * n_runs) % 2 == (0 if start_occluded else 1)
        for s, e in zip(starts[occluded_runs], ends[occluded_runs]):
            if s >= n_frames:
                break
            out[s:min(e, n_frames), i] = True
    return out


def gap_lengths(mask: np.ndarray) -> np.ndarray:
    """Lengths of all runs of True in each column of a (T, M) mask, concatenated (frames)."""
    out = []
    for col in np.asarray(mask, bool).T:
        d = np.diff(np.r_[0, col.astype(np.int8), 0])
        out.append(np.nonzero(d == -1)[0] - np.nonzero(d == 1)[0])
    return np.concatenate(out) if out else np.zeros(0, np.int64)
