"""Take-level check of the labels against each label's own path through the frames around.

A marker moves smoothly from one frame to the next, so where a label is seen a few
frames before and after frame t, those positions say where its marker is at t: the
prediction is the median, coordinate by coordinate, of the linear interpolations
between the label's position at t - i and at t + j over every pair 1 <= i, j <= R with
both seen (flank_predictions; a median, so that one wrong neighbour of a short glitch
does not move it). A label whose point at t lies farther than `swap_above` from its
prediction (or which is missing at t) gives it to the nearest point of the frame when
that lies within `accept` of the prediction and nearer than `gain` times the holder:
an unlabeled point takes the label (the holder, if any, is left unlabeled); a point
holding another checked label exchanges labels with the holder when that cuts the two
residuals' sum to under `gain` times what it was, and with `take_unpredicted` a point
holding a label that has no prediction in its frame gives it up (mend_glitches).

What it is for: the greedy tracklets break, for a frame or a few, where fingertips
1-2 cm apart jitter (the grab profile's +-5 mm per axis), and the pieces take their
labels from their own few votes. On 8 training-split grasp takes (twenty-first
release) 41 % of the finger markers' wrongly labeled points lay in runs of 1-4 frames,
nearly all with right labels on both sides, most of them two fingertips that exchanged
labels. label_batches checks every label, the body's too.

Units: metres and seconds. Nothing here reads the networks or the orientation.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from romo import kernels
from romo.labeling.rigid import labeled_markers, nan_median


@dataclass(frozen=True)
class ContinuityCheck:
    """reach_s: seconds either side of a frame whose positions predict it; R = max(2,
        round(reach_s * rate)) frames (3 at 120 Hz).
    min_pairs: flank pairs (i, j) with the label seen at both t - i and t + j that a
        prediction needs (at most R * R).
    swap_above: metres; a label's point farther than this from its prediction (or a
        label missing where it has one) may move to another point.
    accept: metres; the point that takes a label lies at most this far from its prediction.
    gain: in (0, 1]; the new point is nearer than gain times the old one (an exchange:
        the two residuals' sum falls under gain times what it was).
    passes: rounds, each with predictions from the labels the round before left.
    before_rigid: label_batches runs the check before the rigid check as well as after it
        (the rigid check then learns its pairs from labels with fewer glitches); False:
        after it only.
    take_unpredicted: a point whose label has no prediction in its frame (too few flank
        pairs: a label seen there for a frame or two) may be taken too; its own label
        then goes missing there and the old point, if any, is left unlabeled. False:
        only unlabeled points and exchanges. label_batches turns it off for the run
        before the rigid check (docs/labeling.md, stage 8).

    The distances were chosen at 120 Hz (docs/labeling.md); at lower rates the flanks lie
    further apart in time and their interpolation is looser, but on training-split takes
    decimated to 60 and 30 Hz (R = 2) the check still gained 0.02-0.05 body and
    0.15-0.29 hand F1 points."""

    reach_s: float = 0.025
    min_pairs: int = 3
    swap_above: float = 0.008
    accept: float = 0.015
    gain: float = 0.9
    passes: int = 3
    before_rigid: bool = True
    take_unpredicted: bool = True

    def __post_init__(self):
        checks = {
            "reach_s": (self.reach_s, "> 0 seconds", 0 < self.reach_s < np.inf),
            "min_pairs": (self.min_pairs, "an int >= 1", isinstance(self.min_pairs, (int, np.integer))
                          and not isinstance(self.min_pairs, bool) and self.min_pairs >= 1),
            "swap_above": (self.swap_above, ">= 0 metres", 0 <= self.swap_above < np.inf),
            "accept": (self.accept, ">= 0 metres", 0 <= self.accept < np.inf),
            "gain": (self.gain, "in (0, 1]", 0 < self.gain <= 1),
            "passes": (self.passes, "an int >= 1", isinstance(self.passes, (int, np.integer))
                       and not isinstance(self.passes, bool) and self.passes >= 1),
            "before_rigid": (self.before_rigid, "True or False", isinstance(self.before_rigid, (bool, np.bool_))),
            "take_unpredicted": (self.take_unpredicted, "True or False",
                                 isinstance(self.take_unpredicted, (bool, np.bool_))),
        }
        for name, (value, expected, ok) in checks.items():
            if not ok:
                raise ValueError(f"ContinuityCheck.{name}: expected {expected}, got {value!r}")

    def reach(self, rate: float) -> int:
        """Flank frames R either side at `rate` Hz."""
        return max(2, int(round(self.reach_s * rate)))


def flank_predictions(markers: np.ndarray, reach: int, chunk: int = 512) -> tuple[np.ndarray, np.ndarray]:
    """Where each label is predicted from its own positions in the frames around.

    markers (T, L, 3) positions (metres), NaN where a label is not seen; reach R >= 1 frames.
    Returns pred (T, L, 3) float64: per coordinate, the median over the pairs
    1 <= i, j <= R with the label seen at t - i and t + j of
    x(t - i) + i / (i + j) (x(t + j) - x(t - i)), NaN where no pair is; and pairs (T, L)
    int, how many pairs there were. A frame's own position never enters its prediction.
    Frames go `chunk` at a time (memory: R * R * chunk * L * 3 floats).
    """
    markers = np.asarray(markers)
    T, L = markers.shape[:2]
    # NaN-padded by R frames either side: x(t - i) is padded[R + t - i], always in range.
    padded = np.full((T + 2 * reach, L, 3), np.nan)
    padded[reach:reach + T] = markers
    pred = np.empty((T, L, 3))
    pairs = np.empty((T, L), np.int64)
    for s in range(0, T, chunk):
        e = min(T, s + chunk)
        cands = np.empty((reach * reach, e - s, L, 3))
        k = 0
        for i in range(1, reach + 1):
            before = padded[reach + s - i:reach + e - i]
            for j in range(1, reach + 1):
                after = padded[reach + s + j:reach + e + j]
                cands[k] = before + i / (i + j) * (after - before)
                k += 1
        pairs[s:e] = np.isfinite(cands[..., 0]).sum(0)
        pred[s:e] = nan_median(cands, 0)
    return pred, pairs


def _distances(points: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """|points - targets| along the last axis, metres (the one formula the tests' naive check shares)."""
    return np.sqrt(((points - targets) ** 2).sum(-1))


def _nearest_points(padded: np.ndarray, frames: np.ndarray, targets: np.ndarray, rows: int = 8192):
    """For each target (F, 3) float64, the slot of the nearest point of its frame in padded
    (T, n_max, 3) float32 (NaN rows: no point) and its distance (inf for an empty frame);
    `rows` targets at a time."""
    nearest = np.zeros(len(frames), np.int64)
    dist = np.full(len(frames), np.inf)
    for s in range(0, len(frames), rows):
        d = _distances(padded[frames[s:s + rows]].astype(np.float64), targets[s:s + rows, None])
        d = np.where(np.isfinite(d), d, np.inf)
        nearest[s:s + rows] = d.argmin(1)
        dist[s:s + rows] = d[np.arange(len(d)), nearest[s:s + rows]]
    return nearest, dist


def mend_glitches(points: np.ndarray, offsets: np.ndarray, labels: np.ndarray, among: np.ndarray,
                  config: ContinuityCheck, rate: float, window_frames: int = 2048) -> np.ndarray:
    """labels (P,) ints in [-1, N) of points (P, 3) metres, frames by offsets (T + 1,) -> new labels
    (P,) where the labels `among` (1-D label ids; label_batches: all of them) were moved to
    the points their own paths predict (module docstring; config, rate in Hz).

    Per pass, the candidate moves of every frame and label are found from the same
    predictions, then taken in order of the new point's residual (the point nearest a
    prediction first; ties by frame, then label), each only while neither of its points
    has changed in that pass. A point holding a label not `among` is never taken; one
    holding a label without a prediction in its frame only with config.take_unpredicted.
    Frames go window_frames at a time (with a margin either side; the labels do not
    depend on it), so memory stays bounded on long takes.
    """
    points = np.asarray(points)
    offsets = np.asarray(offsets)
    labels = np.asarray(labels)
    if not np.issubdtype(labels.dtype, np.integer):
        raise ValueError(f"labels: expected integer label ids, got dtype {labels.dtype}")
    if labels.size and labels.min() < -1:
        raise ValueError(f"labels: expected ids >= -1 (-1: unlabeled), got {labels.min()}")
    among = np.asarray(among, np.int64).reshape(-1)
    if points.ndim != 2 or points.shape[1:] != (3,):
        raise ValueError(f"points: expected shape (P, 3), got {points.shape}")
    if labels.shape != (len(points),):
        raise ValueError(f"labels: expected shape ({len(points)},), got {labels.shape}")
    if offsets.ndim != 1 or len(offsets) < 1 or offsets[0] != 0 or offsets[-1] != len(points) or np.any(np.diff(offsets) < 0):
        raise ValueError(f"offsets: expected a non-decreasing (T + 1,) array from 0 to {len(points)}")
    if not isinstance(config, ContinuityCheck):
        raise ValueError(f"config: expected a ContinuityCheck, got {config!r}")
    if not (np.isfinite(rate) and rate > 0):
        raise ValueError(f"rate: expected a frame rate > 0 Hz, got {rate!r}")
    if not (isinstance(window_frames, (int, np.integer)) and window_frames >= 1):
        raise ValueError(f"window_frames: expected an int >= 1, got {window_frames!r}")
    n_labels = max(int(labels.max(initial=-1)), int(among.max(initial=-1))) + 1
    if among.size and (among.min() < 0 or len(np.unique(among)) != among.size):
        raise ValueError(f"among: expected distinct label ids >= 0, got {among}")
    dtype = labels.dtype if np.issubdtype(labels.dtype, np.signedinteger) else np.int64
    T = len(offsets) - 1
    out = labels.astype(np.int64, copy=True)
    if among.size == 0 or T < 3:
        return out.astype(dtype)
    reach = config.reach(rate)
    # A pass decides frame t from the labels within R frames of it, so after `passes`
    # passes frame t depends on frames within passes * R alone: windows with that margin
    # give the same labels as the whole take at once, in bounded memory.
    margin = config.passes * reach
    step = max(window_frames - 2 * margin, 1)
    for s in range(0, T, step):
        e = min(T, s + step)
        a, b = max(0, s - margin), min(T, e + margin)
        lo, hi = offsets[a], offsets[b]
        got = _mend_frames(points[lo:hi], offsets[a:b + 1] - lo, labels[lo:hi].astype(np.int64), among, n_labels,
                           config, reach)
        out[offsets[s]:offsets[e]] = got[offsets[s] - lo:offsets[e] - lo]
    return out.astype(dtype)


def _mend_frames(points: np.ndarray, offsets: np.ndarray, labels: np.ndarray, among: np.ndarray, n_labels: int,
                 config: ContinuityCheck, reach: int) -> np.ndarray:
    """mend_glitches on frames whose labels it may all change (labels (P,) int64, changed in place)."""
    T = len(offsets) - 1
    frame = np.repeat(np.arange(T), np.diff(offsets))
    # Frames padded with NaN, for the nearest point of a frame to a prediction.
    padded = kernels.pad_ragged(points.astype(np.float32), offsets, np.nan)[0]
    slot_of = np.full(n_labels, -1, np.int64)  # label id -> its index in among, -1 if not checked
    slot_of[among] = np.arange(len(among))
    pred, pairs = flank_predictions(labeled_markers(points, offsets, labels, n_labels)[:, among], reach)
    for round_ in range(config.passes):
        holder = np.full((T, n_labels), -1, np.int64)
        real = labels >= 0
        holder[frame[real], labels[real]] = np.nonzero(real)[0]
        if round_ > 0:  # only the labels the last pass moved have new paths
            moved = np.nonzero(np.isin(among, np.unique(np.concatenate([before_pass[changed], labels[changed]]))))[0]
            if len(moved) == 0:
                break
            pred[:, moved], pairs[:, moved] = flank_predictions(
                labeled_markers(points, offsets, labels, n_labels)[:, among[moved]], reach)
        known = pairs >= config.min_pairs  # (T, L)
        held = holder[:, among]  # (T, L)
        r_old = np.full(known.shape, np.inf)
        has = known & (held >= 0)
        r_old[has] = _distances(points[held[has]].astype(np.float64), pred[has])
        flagged = known & (r_old > config.swap_above)
        if round_ > 0:
            # A candidate's outcome depends only on its frame's points, labels and predictions:
            # the frames within R of a change are the only ones that can move now.
            near = np.zeros(T + 1, np.int64)
            u = np.unique(frame[changed])
            np.add.at(near, np.maximum(u - reach, 0), 1)
            np.add.at(near, np.minimum(u + reach + 1, T), -1)
            flagged &= (np.cumsum(near[:T]) > 0)[:, None]
        t_f, l_f = np.nonzero(flagged)
        if len(t_f) == 0:
            break
        nearest, r_new = _nearest_points(padded, t_f, pred[t_f, l_f])
        new = offsets[t_f] + nearest
        old = held[t_f, l_f]
        ok = (r_new <= config.accept) & (r_new <= config.gain * r_old[t_f, l_f]) & (new != old)
        t_c, l_c, b_c, j_c, rb_c, rj_c = t_f[ok], l_f[ok], old[ok], new[ok], r_old[t_f, l_f][ok], r_new[ok]
        q_c = labels[j_c]
        qs_c = slot_of[np.maximum(q_c, 0)]
        # A point holding a label gives it up in an exchange, with a label checked here,
        # predicted in that frame, whose prediction the old point fits instead; or, with
        # take_unpredicted, when its label is checked but has no prediction there.
        swap = (q_c >= 0) & (qs_c >= 0) & (b_c >= 0)
        swap[swap] &= known[t_c[swap], qs_c[swap]]
        keep = q_c < 0
        if config.take_unpredicted:
            unpredicted = (q_c >= 0) & (qs_c >= 0)
            unpredicted[unpredicted] &= ~known[t_c[unpredicted], qs_c[unpredicted]]
            keep |= unpredicted
            q_c = np.where(unpredicted, -1, q_c)  # the old point is left unlabeled
        if swap.any():
            p_q = pred[t_c[swap], qs_c[swap]]
            rjq = _distances(points[j_c[swap]].astype(np.float64), p_q)
            rbq = _distances(points[b_c[swap]].astype(np.float64), p_q)
            keep[swap] = rj_c[swap] + rbq < config.gain * (rb_c[swap] + rjq)
        if not keep.any():
            break
        # Nearest first; ties by frame, then label.
        order = np.lexsort((l_c[keep], t_c[keep], rj_c[keep]))
        changed = np.zeros(len(points), bool)
        before_pass = labels.copy()
        for lab_slot, b, j, q in zip(l_c[keep][order], b_c[keep][order], j_c[keep][order], q_c[keep][order]):
            if changed[j] or (b >= 0 and changed[b]):
                continue
            labels[j] = among[lab_slot]
            changed[j] = True
            if b >= 0:
                labels[b] = q  # the other label, or none
                changed[b] = True
    return labels
