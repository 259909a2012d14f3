"""Take-level check of the labels against the marker pairs that keep their distance.

Markers on one segment (the four waist markers, a head band, the wrist and hand-back
markers of a hand) stay at nearly the same distance from each other for the whole take,
whatever the actor does. Once every point has its label, those distances are known from
the labels themselves (medians over the take, so that a few wrong labels do not move
them), and each labeled point can be tested against them in its own frame:

1. pairs (rigid_pairs): for each label, the `partners` labels whose distance to it
   varies least over the take (median absolute deviation under max_spread, median
   distance under max_distance, seen together in min_frames sampled frames, off
   their median by more than `reject` in at most max_outside of them, counted for
   pairs of the body's labels only in the frames where both points hold the label
   they vote for themselves: see check_labels; with `sure_pairs`, a body label left
   with fewer than `sure_partners` partners so learns them again from every frame where
   both points hold a sure vote of their label, and keeps those when they are more); a
   labeled point's residual is the median of | |p - p_j| - d_j | over its label's
   partners j seen in its frame; with `side_check` and the labels' mirrors given, a
   left/right pair of labels whose points both lie on each other's side of the body
   (their partners say so, swapped_sides) first exchange labels throughout the take,
   and the pairs are learned again;
2. exchange (_exchanges): a point that fits its label worse than swap_above gives it
   to a free point of its frame, or swaps it with another such point, when that cuts
   the summed residual enough (a ghost 1-3 cm off a marker holding its label, two
   neighbours given each other's label); then, with `relabel_held`, an unlabeled point
   or one holding a label check_labels is told may yield (every label, in
   label_batches) takes a target label (the body's) from the point holding it, on the
   strict fit of step 4 (_takeovers);
3. reject: a point whose residual exceeds `reject` loses its label (a ghost near the
   body taking an occluded marker's label);
4. fill (_fills): a label missing from a frame goes to a free point of that frame
   whose residual over at least `fill_partners` seen partners is under `accept` and
   clearly the best (the next free point's at least `margin` times larger), each point
   to at most one label (the one it fits best); free are the unlabeled points and, with
   `fill_from_unchecked`, those whose label no partner seen in their frame can check
   (a thumb's label on a hand-back marker while that marker's own label is missing),
   with `fill_from_misfits` the doubtful ones of step 2, when the missing label
   halves their residual (`swap_gain`), and with `relabel_within` those holding one of
   the labels check_labels is told may yield (every label, in label_batches), when
   they fit the missing label within that and over `relabel_partners` partners seen;
5. again, `passes` rounds in all, each with pairs learned from the labels the round
   before left.

Distances only: nothing here depends on the frame rate, the global orientation or the
networks. Units: metres.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from romo import kernels

MIN_REJECT_PARTNERS = 2  # partners seen in the frame before a label can be rejected
TAKEOVER_NEIGHBOURS = 8  # a held label's takers: the points of its frame nearest its point


@dataclass(frozen=True)
class RigidCheck:
    """partners: labels kept per label (those whose distance to it varies least).
    max_spread: metres, the most a pair's distance may deviate over the take (median
        absolute deviation) to count as rigid.
    max_distance: metres, pairs farther apart (median) are not used.
    max_outside: the largest share of a pair's frames (sampled) whose distance is off its
        median by more than `reject`: a pair rigid for most of a take but not all of it
        (a thigh and a shank marker while the actor kneels) would reject the right labels
        wherever it is not.
    reject, accept: metres, median residuals over the partners: above reject a point
        loses its label (inf: never); under accept a free point takes a missing label
        (0: never).
    margin: a free point takes a missing label only when the next best free point's
        residual is at least margin times its own.
    min_frames: sampled frames a pair must be seen together in.
    sample_frames: at most this many frames, evenly spaced, give the pairs' statistics.
    swap_above, swap_gain: metres, and a ratio: a point that fits its label worse than
        swap_above gives it to a free point of its frame, or swaps it with another such
        point, when that cuts the summed residual to under swap_gain of what it was
        (swap_above inf: never).
    max_outside_unvoted: with votes (check_labels), for the pairs tested on the voted
        frames, the largest share of all their frames that may be off: a pair that bends
        for much of the take (the kneeling actor's thigh and shank, off in 46 % of the
        frames) stays out even where the labeler happens to be unsure while it bends.
    use_votes: give the check each point's own vote, so that body pairs are tested
        against max_outside on the voted frames (label_batches, check_labels); False:
        every pair on all its frames (the ninth to eleventh releases' check).
    fill_from_unchecked: the fill may also take a point whose label has no partner seen
        in its frame (that label then goes missing there): nothing checks such a label,
        while the missing one's partners say where its marker is. False: unlabeled
        points only (the ninth to twelfth releases' check).
    fill_partners: partners of a missing label that must be seen in its frame before
        the fill may give it a point (3 until the nineteenth release).
    fill_from_misfits: the fill may also take a doubtful point (its residual over
        swap_above with at least 2 partners seen, as the exchanges have them) for a
        missing label that cuts its residual to under swap_gain of it; in label_batches
        only for the body's labels (check_labels' misfit_labels), since finger pairs bend.
        A thumb's label on a hand-back marker whose own label is missing, where the
        thumb's label has a partner to check it, can move this way when it misfits.
        False: as before the nineteenth release.
    relabel_within, relabel_partners: metres and a count: the fill may also take a point
        that holds one of check_labels' relabel_from labels (label_batches: every label,
        or the fingers' without relabel_body),
        fits it and is not doubtful, for a missing label of misfit_labels (the body's)
        whose residual there is under relabel_within, over at least relabel_partners of
        that label's partners seen; its own label then goes missing in that frame (0: never,
        as before the twentieth release). A hand-back marker labeled as a thumb marker
        that is hidden fits the thumb's pairs when those pairs were learned from its
        wrong labels; a strict fit against the hand-back label's own partners is
        stronger evidence.
    relabel_held: with relabel_within, such a point, or an unlabeled one, may also take
        a label of misfit_labels that another point of its frame holds (_takeovers), on
        the same strict fit and when it fits the label under swap_gain times the
        holder's residual (over at least 2 partners seen); the holder is left unlabeled
        and the taker's own label, if any, goes missing in that frame. A thumb marker
        1-1.5 cm from the hand-back marker, given each other's labels for a stretch:
        the thumb's point fits the hand-back label a little worse than the hand-back
        marker does (2-6 mm against 0.4-2 mm on one training-split take), too little to
        be doubtful. False: as before the twenty-third release.
    relabel_body: label_batches lets the points holding the body's labels yield to
        those strict fits as well as the fingers' (check_labels' relabel_from: every
        label); a wrist marker holding its hidden neighbour's label for most of a take
        fits that label's pairs, learned from it, as well as its own. False: the
        fingers' alone, as in the twentieth to twenty-second releases.
    side_check: exchange a left/right pair of labels throughout the take where both are
        on the wrong side (swapped_sides; check_labels needs the labels' mirror and side,
        which label_batches gives for the body's labels). False: as before the
        twenty-first release.
    passes: rounds of pairs, swaps, reject and fill; each round learns its pairs from the labels
        the round before left (the filled ones widen what the next round sees).
    sure_pairs: a confidence in (0, 1] (0: off): a label of check_labels' voted_labels (the
        body's, in label_batches) that the sampled frames leave with fewer than
        sure_partners rigid partners learns its pairs again, under the same tests, from
        every frame (not a sample) where its point and the partner's hold a sure vote of
        their labels (check_labels' sure_votes: label_batches gives the votes of at least
        this confidence), and keeps those when they are more. A marker hidden in most of a
        take (a waist marker seen in 51 of 600 frames on a training-split take) is seen in
        too few sampled frames to be checked, and a ghost holding its label in as many
        more frames (2-3 cm off its place) bent every pair; the ghost seldom votes surely.
        0: as before the twenty-fourth release.
    sure_partners: see sure_pairs. 1, the default: only the labels without any partner;
        4 (relabel_partners: a label with fewer partners is one no strict fit can check)
        was ahead on the pooled training-split takes but behind on some of their sets
        (docs/labeling.md).

    Defaults chosen on 16 training-split takes, max_outside on the labeled real captures
    (docs/labeling.md)."""

    partners: int = 8
    max_spread: float = 0.01
    max_distance: float = 0.35
    max_outside: float = 0.1
    reject: float = 0.02
    accept: float = 0.008
    margin: float = 2.0
    min_frames: int = 30
    sample_frames: int = 150
    swap_above: float = 0.006
    swap_gain: float = 0.5
    max_outside_unvoted: float = 0.25
    use_votes: bool = True
    fill_from_unchecked: bool = True
    fill_partners: int = 2
    fill_from_misfits: bool = True
    relabel_within: float = 0.004
    relabel_partners: int = 4
    side_check: bool = True
    relabel_held: bool = True
    relabel_body: bool = True
    passes: int = 3
    sure_pairs: float = 0.75
    sure_partners: int = 1

    def __post_init__(self):
        checks = {
            "partners": (self.partners, "an int >= 1", isinstance(self.partners, (int, np.integer)) and self.partners >= 1),
            "max_spread": (self.max_spread, "> 0 metres", 0 < self.max_spread < np.inf),
            "max_distance": (self.max_distance, "> 0 metres", 0 < self.max_distance < np.inf),
            "reject": (self.reject, "> 0 metres", 0 < self.reject <= np.inf),
            "accept": (self.accept, ">= 0 metres", 0 <= self.accept < np.inf),
            "margin": (self.margin, ">= 1", 1 <= self.margin < np.inf),
            "min_frames": (self.min_frames, "an int >= 1", isinstance(self.min_frames, (int, np.integer))
                           and self.min_frames >= 1),
            "sample_frames": (self.sample_frames, "an int >= 1", isinstance(self.sample_frames, (int, np.integer))
                              and self.sample_frames >= 1),
            "max_outside": (self.max_outside, "in [0, 1]", 0 <= self.max_outside <= 1),
            "max_outside_unvoted": (self.max_outside_unvoted, "in [0, 1]", 0 <= self.max_outside_unvoted <= 1),
            "swap_above": (self.swap_above, ">= 0 metres", 0 <= self.swap_above <= np.inf),
            "swap_gain": (self.swap_gain, "in (0, 1]", 0 < self.swap_gain <= 1),
            "passes": (self.passes, "an int >= 1", isinstance(self.passes, (int, np.integer)) and self.passes >= 1),
            "use_votes": (self.use_votes, "True or False", isinstance(self.use_votes, (bool, np.bool_))),
            "fill_from_unchecked": (self.fill_from_unchecked, "True or False",
                                    isinstance(self.fill_from_unchecked, (bool, np.bool_))),
            "fill_partners": (self.fill_partners, "an int >= 1",
                              isinstance(self.fill_partners, (int, np.integer)) and self.fill_partners >= 1),
            "fill_from_misfits": (self.fill_from_misfits, "True or False",
                                  isinstance(self.fill_from_misfits, (bool, np.bool_))),
            "side_check": (self.side_check, "True or False", isinstance(self.side_check, (bool, np.bool_))),
            "relabel_held": (self.relabel_held, "True or False", isinstance(self.relabel_held, (bool, np.bool_))),
            "relabel_body": (self.relabel_body, "True or False", isinstance(self.relabel_body, (bool, np.bool_))),
            "relabel_within": (self.relabel_within, ">= 0 metres", 0 <= self.relabel_within < np.inf),
            "relabel_partners": (self.relabel_partners, "an int >= 1",
                                 isinstance(self.relabel_partners, (int, np.integer)) and self.relabel_partners >= 1),
            "sure_pairs": (self.sure_pairs, "in [0, 1]", 0 <= self.sure_pairs <= 1),
            "sure_partners": (self.sure_partners, "an int >= 1",
                              isinstance(self.sure_partners, (int, np.integer)) and self.sure_partners >= 1),
        }
        for name, (value, expected, ok) in checks.items():
            if not ok:
                raise ValueError(f"RigidCheck.{name}: expected {expected}, got {value!r}")


@dataclass(frozen=True)
class RigidPairs:
    """partners (N, K) int64 label ids; rest (N, K) float32 their median distance to the
    label, metres; valid (N, K) bool, False for slots without a rigid partner."""

    partners: np.ndarray
    rest: np.ndarray
    valid: np.ndarray


def labeled_markers(points: np.ndarray, offsets: np.ndarray, labels: np.ndarray, n_labels: int) -> np.ndarray:
    """(T, n_labels, 3) float32 positions of the labeled points, NaN where a label is not
    seen. points (P, 3), offsets (T + 1,), labels (P,) in [-1, n_labels), at most one
    point per label and frame."""
    T = len(offsets) - 1
    frame = np.repeat(np.arange(T), np.diff(offsets))
    markers = np.full((T, n_labels, 3), np.nan, np.float32)
    real = labels >= 0
    markers[frame[real], labels[real]] = points[real]
    return markers


def nan_median(a: np.ndarray, axis: int) -> np.ndarray:
    """The median along `axis` of the finite entries of a (NaN where none is): one sort,
    NaN last, then the middle of each row's finite run (np.nanmedian loops over the rows
    in Python: 0.19 s against 0.044 s on the (600, 73, 73) distances of a take)."""
    s = np.sort(np.moveaxis(a, axis, -1), -1)
    n = np.isfinite(s).sum(-1, keepdims=True)
    # The middle pair of the n finite entries (the same entry twice when n is odd).
    lo = np.take_along_axis(s, np.maximum(n - 1, 0) // 2, -1)
    hi = np.take_along_axis(s, np.minimum(n // 2, s.shape[-1] - 1), -1)
    out = ((lo + hi) / 2)[..., 0]
    return np.where(n[..., 0] > 0, out, np.nan)


def _outside_share(dist: np.ndarray, rest: np.ndarray, reject: float) -> np.ndarray:
    """(N, N): the share of the frames with both markers seen (dist (S, N, N)) whose
    distance is off rest (N, N) by more than reject metres (any leading frame axis:
    (S, N) against (N,) gives (N,))."""
    with np.errstate(invalid="ignore"):
        return (np.abs(dist - rest) > reject).sum(0) / np.maximum(np.isfinite(dist).sum(0), 1)


def rigid_pairs(markers: np.ndarray, check: RigidCheck, voted: np.ndarray | None = None,
                voted_labels: np.ndarray | None = None, sure: np.ndarray | None = None) -> RigidPairs:
    """Each label's most rigid partners from the labeled markers (T, N, 3) (NaN: not
    seen), over at most check.sample_frames evenly spaced frames. voted (T, N) bool: the
    markers whose point votes for its label itself (check_labels); for a pair of labels
    both in voted_labels (N,) bool, max_outside is tested on the frames where both are,
    and max_outside_unvoted on every frame. sure (T, N) bool: the markers whose point
    votes for its label surely; with check.sure_pairs, a label of voted_labels left with
    fewer than check.sure_partners partners tries again on every frame where it and the
    partner are sure (_sure_pairs), and keeps what it finds there when that is more."""
    T, N, _ = markers.shape
    for name, given in (("voted", voted), ("sure", sure)):
        if given is not None and np.shape(given) != (T, N):
            raise ValueError(f"rigid_pairs: {name} must be ({T}, {N}) bool like the markers, got shape {np.shape(given)}")
    step = max(1, -(-T // check.sample_frames))
    sample = markers[::step]
    diff = sample[:, :, None] - sample[:, None]
    dist = np.sqrt(np.einsum("sijc,sijc->sij", diff, diff))  # (S, N, N), NaN where either is missing
    count = np.isfinite(dist).sum(0)
    rest = nan_median(dist, 0)
    spread = nan_median(np.abs(dist - rest), 0)
    outside = _outside_share(dist, rest, check.reject)
    if voted is not None and voted_labels is not None and np.any(voted_labels):
        mine = np.asarray(voted_labels, bool)
        both_voted = voted[::step, :, None] & voted[::step, None]
        on_votes = _outside_share(np.where(both_voted, dist, np.nan), rest, check.reject)
        on_votes = np.where(outside <= check.max_outside_unvoted, on_votes, np.inf)
        outside = np.where(mine[:, None] & mine[None], on_votes, outside)
    rigid = _passes_rigid_tests(count, rest, spread, outside, check) & ~np.eye(N, dtype=bool)
    if sure is not None and voted_labels is not None and check.sure_pairs > 0:
        sure = np.asarray(sure, bool)
        for i in np.nonzero(np.asarray(voted_labels, bool) & (rigid.sum(1) < check.sure_partners))[0]:
            again = _sure_pairs(markers, sure, i, check)
            if again is not None and again[0].sum() > rigid[i].sum():
                rigid[i], spread[i], rest[i] = again
    K = min(check.partners, max(N - 1, 1))
    partners = np.argsort(np.where(rigid, spread, np.inf), 1, kind="stable")[:, :K]
    return RigidPairs(partners.astype(np.int64), np.take_along_axis(rest, partners, 1).astype(np.float32),
                      np.take_along_axis(rigid, partners, 1))


def _passes_rigid_tests(count, rest, spread, outside, check: RigidCheck) -> np.ndarray:
    """Which pairs count as rigid (bool, the inputs' shape): seen together in at least
    check.min_frames frames (count), median distance (rest, metres) under
    check.max_distance, median absolute deviation (spread, metres) under check.max_spread
    and at most check.max_outside of the frames off by more than check.reject (outside)."""
    return ((count >= check.min_frames) & (rest < check.max_distance) & (spread < check.max_spread)
            & (outside <= check.max_outside))


def _sure_pairs(markers: np.ndarray, sure: np.ndarray, i: int, check: RigidCheck):
    """Label i's row of rigid_pairs' tests (rigid (N,) bool, spread (N,), rest (N,) metres)
    over every frame where both markers (T, N, 3) are sure (T, N) bool: a label seen in
    too few sampled frames, or bent by a ghost that held it, measured on its sure frames.
    None when label i is sure in fewer than check.min_frames frames."""
    frames = np.nonzero(sure[:, i])[0]
    N = markers.shape[1]
    if len(frames) < check.min_frames:
        return None
    partner = np.where(sure[frames, :, None], markers[frames], np.nan)
    dist = np.linalg.norm(partner - markers[frames, i][:, None], axis=-1)  # (F, N), NaN where either is not sure
    count = np.isfinite(dist).sum(0)
    rest = nan_median(dist, 0)
    spread = nan_median(np.abs(dist - rest), 0)
    outside = _outside_share(dist, rest, check.reject)
    return _passes_rigid_tests(count, rest, spread, outside, check) & (np.arange(N) != i), spread, rest


def _median_residuals(x: np.ndarray, frames: np.ndarray, labels: np.ndarray, markers: np.ndarray,
                      pairs: RigidPairs, moved: tuple | None = None) -> tuple[np.ndarray, np.ndarray]:
    """For points x (M, 3) in frames (M,) tried as labels (M,): the median over the label's
    partners seen in that frame of | |x - p_j| - rest_j | (metres, NaN when none is seen)
    and how many were seen (M,), by the C++ kernel (kernels.rigid_residuals). moved:
    (labels (M,), positions (M, 3)): for each point, one label whose position in its
    frame is taken to be the given one instead."""
    partners = np.where(pairs.valid, pairs.partners, -1)
    moved_labels, moved_points = (None, None) if moved is None else (moved[0], np.asarray(moved[1], np.float32))
    return kernels.rigid_residuals(np.asarray(x, np.float32), frames, labels, markers, partners, pairs.rest,
                                   moved_labels, moved_points)


def _point_residuals(points, frame, labels, markers, pairs) -> tuple[np.ndarray, np.ndarray]:
    """(P,) median residual of every labeled point as its own label (NaN for the others)
    and (P,) how many of its partners were seen. The kernel keeps no per-partner
    temporaries, so the whole take goes at once."""
    residual, seen = np.full(len(labels), np.nan), np.zeros(len(labels), np.int64)
    real = np.nonzero(labels >= 0)[0]
    residual[real], seen[real] = _median_residuals(points[real], frame[real], labels[real], markers, pairs)
    return residual, seen


def _refresh_residuals(points, frame, labels, markers, pairs, residual, seen, changed_frames) -> None:
    """residual, seen (P,) (_point_residuals) of the labeled points of changed_frames
    recomputed in place: only the frames where labels moved have new residuals."""
    again = np.nonzero(np.isin(frame, changed_frames) & (labels >= 0))[0]
    residual[again], seen[again] = _median_residuals(points[again], frame[again], labels[again], markers, pairs)


def _same_frame_pairs(first: np.ndarray, second: np.ndarray, frame: np.ndarray,
                      later_only: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Every pair (a, b) of a in the sorted point ids `first` and b in the sorted
    `second` that share a frame (b > a only, with later_only)."""
    fb = frame[second]
    lo = np.searchsorted(second, first, "right") if later_only else np.searchsorted(fb, frame[first], "left")
    count = np.maximum(np.searchsorted(fb, frame[first], "right") - lo, 0)
    a = np.repeat(np.arange(len(first)), count)
    b = np.repeat(lo, count) + np.arange(len(a)) - np.repeat(np.cumsum(count) - count, count)
    return first[a], second[b]


def _doubtful(residual: np.ndarray, seen: np.ndarray, check: RigidCheck) -> np.ndarray:
    """(P,) bool: the points that fit their label worse than check.swap_above over at least
    MIN_REJECT_PARTNERS partners seen (residual, seen: _point_residuals)."""
    return (seen >= MIN_REJECT_PARTNERS) & (residual > check.swap_above)


def _exchanges(points, frame, labels, markers, pairs, check, residual, seen) -> tuple[np.ndarray, np.ndarray]:
    """(a, b) point ids whose labels are to be exchanged. a fits its label worse than
    check.swap_above; b is either another such point of its frame (the two swap labels)
    or a free point of its frame (b takes a's label, a none); they lie within
    check.max_distance, and the exchange cuts the summed residual to under
    check.swap_gain of what it was. Best gain first, each point in at most one.
    residual, seen: _point_residuals of the labels."""
    doubtful = np.nonzero(_doubtful(residual, seen, check))[0]
    swap_a, swap_b = _same_frame_pairs(doubtful, doubtful, frame, later_only=True)
    move_a, move_b = _same_frame_pairs(doubtful, np.nonzero(labels < 0)[0], frame)
    a, b = np.r_[swap_a, move_a], np.r_[swap_b, move_b]
    near = np.einsum("mc,mc->m", points[a] - points[b], points[a] - points[b]) < check.max_distance ** 2
    a, b = a[near], b[near]  # farther apart, no pair holds both
    if not len(a):
        return a, b
    la, lb = labels[a], labels[b]
    swap = lb >= 0
    # Each as the other's label, with the other moved to its place among the partners.
    ra = _median_residuals(points[b], frame[b], la, markers, pairs, (lb, points[a]))[0]
    rb = np.zeros(len(a), np.float32)
    rb[swap] = _median_residuals(points[a[swap]], frame[a[swap]], lb[swap], markers, pairs,
                                 (la[swap], points[b[swap]]))[0]
    before = residual[a] + np.where(swap, residual[b], 0)
    after = ra + rb
    ok = np.isfinite(after) & (after < check.swap_gain * before)
    return _best_first(a[ok], b[ok], (before - after)[ok], len(labels))


def _best_first(a: np.ndarray, b: np.ndarray, gain: np.ndarray, n_points: int) -> tuple[np.ndarray, np.ndarray]:
    """The candidate pairs (a, b) of point ids (M,) kept in order of falling gain (M,),
    ties in their order, each point in at most one of those kept."""
    taken = np.zeros(n_points, bool)
    keep = np.zeros(len(a), bool)
    for i in np.argsort(-gain, kind="stable"):  # few: a frame's doubtful points or strict fits
        if not taken[a[i]] and not taken[b[i]]:
            taken[a[i]] = taken[b[i]] = keep[i] = True
    return a[keep], b[keep]


def _frame_neighbours(points, offsets, frame, k) -> np.ndarray:
    """(P, k + 1) point ids: each point's k + 1 nearest points of its frame, itself
    included (by distance, then index: kernels.knn_positions), -1 where its frame has
    fewer points."""
    padded, counts = kernels.pad_ragged(points, offsets)
    slot = np.arange(len(points)) - offsets[frame]
    idx = kernels.knn_positions(padded, min(k + 1, padded.shape[1]), counts)[0][frame, slot]
    repeated = np.zeros(idx.shape, bool)
    repeated[:, 1:] = idx[:, 1:] == idx[:, :-1]  # frames of fewer points repeat their farthest
    return np.where(repeated, -1, offsets[frame][:, None] + idx)


def _takeovers(points, neighbours, frame, labels, markers, pairs, check, residual, seen, misfit_labels,
               relabel_from) -> tuple[np.ndarray, np.ndarray]:
    """(a, b) point ids: b, among the points of a's frame nearest a (neighbours (P, k + 1):
    _frame_neighbours) and unlabeled or holding a label of relabel_from, takes a's label,
    one of misfit_labels ((N,) bool; None: any), when b fits it within
    check.relabel_within over check.relabel_partners partners seen (b's own label counted
    missing, as it then is) and under check.swap_gain times a's residual (over
    MIN_REJECT_PARTNERS partners seen). Best gain first, each point in at most one.
    residual, seen: _point_residuals of the labels."""
    held = labels >= 0
    target = held & (seen >= MIN_REJECT_PARTNERS)
    if misfit_labels is not None:
        target &= misfit_labels[np.maximum(labels, 0)]
    takers = ~held | relabel_from[np.maximum(labels, 0)]
    ids = np.nonzero(target)[0]
    b = neighbours[ids]
    a = np.broadcast_to(ids[:, None], b.shape)
    keep = (b >= 0) & (b != a)
    keep[keep] = takers[b[keep]]
    a, b = a[keep], b[keep]
    if not len(a):
        return a, b
    missing = np.full((len(b), 3), np.nan, np.float32)
    fit, n_seen = _median_residuals(points[b], frame[b], labels[a], markers, pairs, (labels[b], missing))
    ok = (n_seen >= check.relabel_partners) & (fit < check.relabel_within) & (fit < check.swap_gain * residual[a])
    return _best_first(a[ok], b[ok], (residual[a] - fit)[ok], len(labels))


def _fills(points, offsets, frame, labels, markers, pairs, check, residual, seen,
           misfit_labels=None, relabel_from=None) -> tuple[np.ndarray, np.ndarray]:
    """(point ids, label ids) of the free points that take a missing label (see the module):
    the unlabeled ones and, with check.fill_from_unchecked, those whose label has no
    partner seen in their frame; with check.fill_from_misfits, also the doubtful ones
    (_doubtful of residual, seen (P,)), when the missing label cuts their residual to
    under check.swap_gain of it and is one of misfit_labels ((N,) bool; None: any); with
    check.relabel_within, also the others holding a label of relabel_from ((N,) bool),
    for a missing label of misfit_labels with check.relabel_partners partners seen that
    they fit within check.relabel_within."""
    seen_partners = (pairs.valid[None] & np.isfinite(markers[:, pairs.partners, 0])).sum(2)  # (T, N)
    free = labels < 0
    if check.fill_from_unchecked:
        free |= seen_partners[frame, np.maximum(labels, 0)] == 0
    held = (labels >= 0) & ~free  # labeled points whose label is checked
    doubtful = held & _doubtful(residual, seen, check)
    own = np.full(len(labels), np.inf)
    if check.fill_from_misfits:
        own[doubtful] = residual[doubtful]
        free |= doubtful
    relabel = np.zeros(len(labels), bool)
    if check.relabel_within > 0 and relabel_from is not None:
        relabel = held & ~doubtful & relabel_from[np.maximum(labels, 0)]
        free |= relabel
    free = np.nonzero(free)[0]
    missing_t, missing_l = np.nonzero(np.isnan(markers[..., 0]) & (seen_partners >= check.fill_partners))
    if not len(free) or not len(missing_t):
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    # Every (free point, missing label) pair of the same frame.
    T = len(offsets) - 1
    first = np.searchsorted(missing_t, np.arange(T + 1))  # missing labels of frame t: first[t]..first[t+1]
    per_point = (first[1:] - first[:-1])[frame[free]]
    cand_point = np.repeat(free, per_point)
    start = np.repeat(first[frame[free]], per_point)
    within = np.arange(len(cand_point)) - np.repeat(np.cumsum(per_point) - per_point, per_point)
    cand_slot = start + within  # index into missing_t / missing_l
    cand_label = missing_l[cand_slot]
    moving = np.isfinite(own[cand_point]) | relabel[cand_point]  # labeled points that would change label
    keep = np.ones(len(cand_point), bool) if misfit_labels is None else ~moving | misfit_labels[cand_label]
    keep &= ~relabel[cand_point] | (seen_partners[missing_t[cand_slot], cand_label] >= check.relabel_partners)
    cand_point, cand_slot, cand_label = cand_point[keep], cand_slot[keep], cand_label[keep]
    if not len(cand_point):
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    score = _median_residuals(points[cand_point], frame[cand_point], cand_label, markers, pairs)[0].astype(np.float64)
    # Per missing label: its best free point, which must beat the next one by the margin.
    order = np.lexsort((score, cand_slot))
    slot_sorted, score_sorted = cand_slot[order], score[order]
    head = np.r_[True, slot_sorted[1:] != slot_sorted[:-1]]
    best = np.nonzero(head)[0]
    has_second = np.r_[best[1:], len(order)] - best > 1
    second = np.where(has_second, score_sorted[np.minimum(best + 1, len(order) - 1)], np.inf)
    ok = (score_sorted[best] < check.accept) & (second >= check.margin * score_sorted[best])
    ok &= score_sorted[best] < check.swap_gain * own[cand_point[order[best]]]  # inf for the free ones
    ok &= ~relabel[cand_point[order[best]]] | (score_sorted[best] < check.relabel_within)
    chosen = order[best[ok]]
    if not len(chosen):
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    # A point claimed by two labels goes to the one it fits best.
    chosen = chosen[np.lexsort((score[chosen], cand_point[chosen]))]
    keep = np.r_[True, cand_point[chosen][1:] != cand_point[chosen][:-1]]
    chosen = chosen[keep]
    return cand_point[chosen], cand_label[chosen]


def swapped_sides(pairs: RigidPairs, mirror: np.ndarray, side: np.ndarray) -> np.ndarray:
    """(N,) bool: the labels whose points lie on the other side of the body for most of
    the take, so that they and their mirror labels are to be exchanged throughout.
    mirror (N,) int: each label's left/right mirror (-1: none); side (N,) int: +1 left,
    -1 right, 0 neither.

    A label is on the wrong side when at least 2 of its rigid partners (pairs, learned
    from the labels themselves), and more of them than on its own side, carry the other
    side, counting only partners whose mirror is neither the label itself nor another of
    its partners (a head band's or the pelvis' markers have their mirrors beside them:
    those segments span both sides). It swaps with its mirror when that is on the wrong
    side too: one foot's marker labeled as the other's for a whole take, and the other
    way round. (A still head's band may find a shoulder marker among its partners and
    lose its own side's front marker: one side's evidence alone is too weak.)"""
    N = len(mirror)
    partner = np.where(pairs.valid, pairs.partners, -1)  # (N, K)
    their_mirror = np.where(partner >= 0, mirror[np.maximum(partner, 0)], -1)
    beside = (their_mirror[:, :, None] == partner[:, None, :]).any(2) & (their_mirror >= 0)
    usable = (partner >= 0) & ~beside & (their_mirror != np.arange(N)[:, None])
    sided = np.where(usable, side[np.maximum(partner, 0)], 0)
    own = side[:, None]
    other = ((sided == -own) & (own != 0)).sum(1)
    same = ((sided == own) & (own != 0)).sum(1)
    wrong = (other >= 2) & (other > same)
    has_mirror = mirror >= 0
    m = np.maximum(mirror, 0)
    return wrong & has_mirror & wrong[m]


def check_labels(points: np.ndarray, offsets: np.ndarray, labels: np.ndarray, n_labels: int,
                 check: RigidCheck = RigidCheck(), votes: np.ndarray | None = None,
                 voted_labels: np.ndarray | None = None, misfit_labels: np.ndarray | None = None,
                 relabel_from: np.ndarray | None = None, mirror: np.ndarray | None = None,
                 side: np.ndarray | None = None, sure_votes: np.ndarray | None = None) -> np.ndarray:
    """The labels (P,) int32 after the rigid check (module docstring): doubtful labels
    exchanged, rejected points -1, free points that fit a missing label given it; still
    at most one point per label and frame. points (P, 3) metres,
    offsets (T + 1,), labels (P,) in [-1, n_labels) with at most one point per label and
    frame (as label_batches resolves them). Inputs are not modified.

    votes (P,) int: each point's own label in its frame alone (-1: none), as its
    confidences vote in the tracklets; voted_labels (N,) bool: the labels whose pairs
    are tested against max_outside only in the frames where both points hold their own
    vote (None for either: in every frame). Where two tracklets cross and swap their
    markers for a stretch of the take, the swapped frames lie off the pair's median;
    over a tenth of the take they would make a rigid pair look bent and leave the swap
    unchecked, while the swapped points seldom vote for the labels they were given.
    label_batches gives it for the body's labels: finger pairs that bend lie off their
    median mostly where the labeler is unsure as well, so on the voted frames alone
    many would pass as rigid (docs/labeling.md has the figures).

    misfit_labels (N,) bool: with check.fill_from_misfits, the only labels a doubtful
    point may be moved to (None: any); label_batches gives the body's, since finger
    pairs bend (moved between finger labels, such points made about as many errors as
    they mended on training-split takes).

    relabel_from (N,) bool: with check.relabel_within, the labels whose points the fill
    may take for a missing label of misfit_labels on a strict fit, and (check.relabel_held)
    that may, like the unlabeled points, take such a label from the point that holds it
    (None: none of either; with misfit_labels None the targets are any labels);
    label_batches gives every label (check.relabel_body; the fingers' alone without).

    mirror (N,) int, side (N,) int: with check.side_check, each label's left/right mirror
    (-1: none; mirror[mirror[i]] == i) and its side (+1 left, -1 right, 0 for a label
    without a mirror), for swapped_sides; both or neither (pipeline.mirror_labels makes
    them from the names).

    sure_votes (P,) int: with check.sure_pairs and voted_labels, each point's own vote where
    it is sure (-1 elsewhere; label_batches: the votes of at least check.sure_pairs
    confidence), from which the voted labels left with fewer than check.sure_partners
    partners learn their pairs again (rigid_pairs)."""
    points = np.asarray(points, np.float32)
    labels = np.asarray(labels)
    offsets = np.asarray(offsets, np.int64)
    if points.ndim != 2 or points.shape[1] != 3 or labels.shape != (len(points),):
        raise ValueError(f"check_labels: expected points (P, 3) and labels (P,), got {points.shape} and {labels.shape}")
    if offsets.ndim != 1 or len(offsets) < 1 or offsets[0] != 0 or offsets[-1] != len(points) or (np.diff(offsets) < 0).any():
        raise ValueError("check_labels: offsets must rise from 0 to the number of points")
    if len(labels) and (labels.min() < -1 or labels.max() >= n_labels):
        raise ValueError(f"check_labels: labels must lie in [-1, {n_labels}), got {labels.min()}..{labels.max()}")
    if votes is not None:
        votes = np.asarray(votes)
        if votes.shape != labels.shape or votes.dtype.kind not in "iu":
            raise ValueError(f"check_labels: votes must be ({len(labels)},) integers, got shape {votes.shape} {votes.dtype}")
    if sure_votes is not None:
        sure_votes = np.asarray(sure_votes)
        if sure_votes.shape != labels.shape or sure_votes.dtype.kind not in "iu":
            raise ValueError(f"check_labels: sure_votes must be ({len(labels)},) integers, "
                             f"got shape {sure_votes.shape} {sure_votes.dtype}")
    for name, given in (("voted_labels", voted_labels), ("misfit_labels", misfit_labels), ("relabel_from", relabel_from)):
        if given is not None and np.shape(given) != (n_labels,):
            raise ValueError(f"check_labels: {name} must be ({n_labels},) bool, got shape {np.shape(given)}")
    misfit_labels = None if misfit_labels is None else np.asarray(misfit_labels, bool)
    relabel_from = None if relabel_from is None else np.asarray(relabel_from, bool)
    if (mirror is None) != (side is None):
        raise ValueError("check_labels: mirror and side go together: give both or neither")
    if mirror is not None:
        mirror, side = np.asarray(mirror), np.asarray(side)
        if mirror.shape != (n_labels,) or side.shape != (n_labels,) or mirror.dtype.kind not in "iu" \
                or side.dtype.kind not in "iu":
            raise ValueError(f"check_labels: mirror and side must be ({n_labels},) integers, "
                             f"got {mirror.shape} {mirror.dtype} and {side.shape} {side.dtype}")
        paired = mirror >= 0
        if (mirror >= n_labels).any() or (mirror < -1).any() or (mirror[paired] == np.nonzero(paired)[0]).any() \
                or (mirror[mirror[paired]] != np.nonzero(paired)[0]).any():
            raise ValueError("check_labels: mirror must pair labels two by two (mirror[mirror[i]] == i, -1 for none)")
        if not np.isin(side, (-1, 0, 1)).all() or (side[paired] == 0).any() or (side[paired] != -side[mirror[paired]]).any() \
                or (side[~paired] != 0).any():
            raise ValueError("check_labels: side must be +1 / -1 for mirrored labels (opposite to their mirror's), 0 for the others")
        mirror, side = mirror.astype(np.int64), side.astype(np.int64)
    out = labels.astype(np.int32, copy=True)
    if not len(points) or n_labels < 2:
        return out
    frame = np.repeat(np.arange(len(offsets) - 1), np.diff(offsets))

    def holding_their_vote(out, given):
        """(T, N) bool: the labels whose point holds its vote in `given` (P,), or None."""
        if given is None or voted_labels is None:
            return None
        mask = np.zeros((len(offsets) - 1, n_labels), bool)
        own = (out >= 0) & (out == given)
        mask[frame[own], out[own]] = True
        return mask

    def learned(out):
        markers = labeled_markers(points, offsets, out, n_labels)
        sure = holding_their_vote(out, sure_votes) if check.sure_pairs > 0 else None
        return markers, rigid_pairs(markers, check, holding_their_vote(out, votes), voted_labels, sure)

    neighbours = None
    for _ in range(check.passes):
        markers, pairs = learned(out)
        if not pairs.valid.any():
            break
        if check.side_check and mirror is not None:
            swap = swapped_sides(pairs, mirror, side)
            if swap.any():
                moved = (out >= 0) & swap[np.maximum(out, 0)]
                out[moved] = mirror[out[moved]]
                markers, pairs = learned(out)
        residual, seen = _point_residuals(points, frame, out, markers, pairs)
        if check.swap_above < np.inf:
            a, b = _exchanges(points, frame, out, markers, pairs, check, residual, seen)
            if len(a):
                label_a, label_b = out[a], out[b]
                out[a], out[b] = label_b, label_a
                markers[frame[b], label_a] = points[b]
                swapped = label_b >= 0  # the others were moves: a is free now
                markers[frame[a][swapped], label_b[swapped]] = points[a][swapped]
                _refresh_residuals(points, frame, out, markers, pairs, residual, seen, frame[a])
        if check.relabel_held and check.relabel_within > 0 and relabel_from is not None:
            if neighbours is None:  # the points do not move: one search serves every round
                neighbours = _frame_neighbours(points, offsets, frame, TAKEOVER_NEIGHBOURS)
            a, b = _takeovers(points, neighbours, frame, out, markers, pairs, check, residual, seen, misfit_labels,
                              relabel_from)
            if len(a):
                label_a, label_b = out[a], out[b]
                out[b], out[a] = label_a, -1
                markers[frame[b], label_a] = points[b]
                was = label_b >= 0
                markers[frame[b[was]], label_b[was]] = np.nan
                _refresh_residuals(points, frame, out, markers, pairs, residual, seen, frame[a])
        drop = (out >= 0) & (seen >= MIN_REJECT_PARTNERS) & (residual > check.reject)  # moved ones are free
        markers[frame[drop], out[drop]] = np.nan
        out[drop] = -1
        point, label = _fills(points, offsets, frame, out, markers, pairs, check, residual, seen, misfit_labels,
                              relabel_from)
        out[point] = label
    return out
