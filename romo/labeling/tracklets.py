"""The tracklet stage of labeling, with thresholds that follow the frame rate."""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from romo import kernels
from romo.labeling.sides import most_confident_points


@dataclass(frozen=True)
class TrackletConfig:
    """Tracklet thresholds in time and space, independent of the frame rate.

    window_s: seconds spanned by the edge window; W = max(1, round(window_s * rate)) frames.
        A tracklet is a clique over its window, so th_pos must cover how far a marker
        moves in window_s (else tracklets break every W frames).
    th_pos: metres, the largest distance of two points of one tracklet within the window,
        measured in the body's moving frame when follow_body is on.
    th_pos_hand: metres, th_pos for the points a labeler sees as fingers (most of their
        confidence on hand labels; see pipeline.label_batches), measured in their hand's
        moving frame when follow_hands is on. Finger markers sit 1-2 cm apart, so in world
        positions a tracklet steps onto the next finger when its own marker is hidden
        (third default model, 16 training-split takes: hand F1 85.34 at 1.2 cm, 86.91 at
        3 mm, 86.88 without tracklets), and at 3 mm finger tracklets seldom outlast the
        edge window. follow_hands: track each hand's finger points in a frame that moves
        with the hand (PartMotion). With the fifth default model on 16 training-split
        takes, body / hand F1: 97.60 / 90.54 without it (3 mm); with it 97.66 / 90.68 at
        3 mm, 97.65 / 91.71 at 8 mm, 97.66 / 92.08 at 12 mm, 97.66 / 91.94 at 16 mm.
        Finger tracklets on 4 of those takes were 1.9 points long on average (99.5 %
        pure) without it, 145 (99.3 % pure) with it at 12 mm.
        With the thirteenth release's model and the fingers' own window of 1/30 s
        (hand_window_s), 16 training-split takes, grasps / procedural fingers, hand F1:
        96.45 / 93.76 at 13 mm, 96.65 / 94.41 at 14 mm, 96.69 / 94.51 at 15 mm, 96.66 /
        94.65 at 16 mm, 96.04 / 94.48 at 18 mm (bodies 99.27-99.28 / 99.17-99.19); with
        the body's window, 95.87 / 93.96 at 15 mm.
    hand_window_s: seconds, the edge window of the fingers' tracklets (None: window_s;
        otherwise pipeline.label_batches tracks the fingers' points in a stream of their
        own, PartTrackletStreams). Most finger errors were short tracklets labeled from
        their own few votes (16 training-split grasp takes: 6,678 of 8,050 hand errors lay
        in 889 tracklets labeled other than most of their points' marker, 7.5 points long
        on average): a finger marker hidden for more than a frame starts a new tracklet.
        The body's points are better off with the short window: with one window for all,
        body F1 on those takes fell from 99.26 to 99.25 (grasps) and 99.19 to 99.18
        (procedural fingers) at 1/40 s, to 99.17 and 99.05 at 1/30 s. With the thirteenth
        release's model, body / hand F1 on those takes, grasps then procedural: 99.26 /
        95.82 and 99.19 / 93.74 with the body's window and 12 mm; at 15 mm 99.28 / 96.51
        and 99.19 / 94.39 at 1/40 s, 99.28 / 96.69 and 99.19 / 94.51 at 1/30 s, 99.28 /
        96.55 and 99.18 / 93.89 at 1/24 s; on 32 takes 99.04 / 94.97 and 98.86 / 92.79
        before, 99.06 / 95.56 and 98.85 / 93.42 at 1/30 s and 16 mm. Finger tracklets
        (those holding a finger's point) on the 16 grasp takes: 4,623, 34.6 points long
        on average and 98.31 % pure before; 2,368, 67.6 long, 97.48 % pure at 1/30 s and
        16 mm.
    hand_split_ratio: in the fingers' stream (hand_window_s set), a point starts a new
        tracklet where another point of its frame lies closer than hand_split_ratio times
        its own distance to the tracklet's previous point (TrackletStream's split_ratio):
        the greedy clustering took a link that positions alone contradict, and a
        tracklet that steps there from one finger's marker to the next takes one label
        for both. None: never. On 8 training-split grasp takes (fourteenth release),
        507 of 76,902 finger links stepped from one marker to another, 467 of them with
        both markers seen in both frames (two fingertips 9.5 mm apart, median); the
        test flags 80 links at 0.5, 48 of them such steps, and 492 at 1 (197 steps).
        Body / hand F1 on 16 training-split takes, grasps then procedural fingers:
        99.28 / 96.66 and 99.18 / 94.65 without it; 99.27 / 96.93 and 99.18 / 94.64 at
        0.4, 99.27 / 96.94 and 99.18 / 94.69 at 0.5, 99.27 / 97.05 and 99.17 / 94.46 at
        0.6, 99.27 / 97.06 and 99.18 / 94.57 at 0.7, 99.27 / 96.84 and 99.19 / 94.62 at
        1; on 32 takes 99.06 / 95.56 and 98.85 / 93.42 without it, 99.06 / 95.76 and
        98.85 / 93.55 at 0.5, 99.06 / 95.87 and 98.85 / 93.50 at 0.6 (cut after
        clustering the whole take; 0.5 was measured in the stream too). The test is a
        ratio of distances: it does not depend on the frame rate.
    part_keep_speed: m/s; each point is tracked with the part (body, left hand, right
        hand) of its predecessor, the nearest point of the frame before, where that lies
        within part_keep_speed / rate (part_keep_radius: 3 cm at 120 Hz, 6 cm at 60 Hz)
        and every other point of that frame over 1 / part_keep_ratio times as far
        (StickyParts); a point without one takes the part that holds over half its
        label mass, and so does every point with None. A point that changes part
        changes tracking stream and moving frame, and that ends its tracklet: on 8
        training-split grasp takes (grab profile, sixteenth release) 1,379 of the 3,587
        broken links between one finger marker's points in consecutive frames were
        such changes, 743 of them the thumb's proximal marker (THM3), whose mass wavers
        about one half between the body net's hand-back label and the hand net's; and
        tracklets under 50 points held 63 % of the hand errors (error rate 20-33 %
        under 20 points, 0.8 % over 200). Body / hand F1 on 64 training-split takes of
        each finger kind (seeds 424,242 + i and 616,161 + i, production and grab in
        turn), grasps then procedural fingers: 99.40 / 96.13 and 99.18 / 93.13 with
        None; 99.43 / 96.39 and 99.27 / 94.01 at 2.4 m/s, 99.43 / 96.35 and 99.28 /
        94.09 at 3.6, 99.44 / 96.37 and 99.29 / 94.18 at 5.4 (ratio 0.5); 99.44 / 96.38
        and 99.29 / 94.20 at 3.6 m/s and ratio 0.7. In a first version, keeping the part
        only for points whose own largest share was under 0.8 or 0.9 gained less (hands
        96.29-96.33 and 93.55-93.69), and so did a running mean of the shares along the
        chain (96.37 and 93.87). Decimated (16 takes of each kind), grasps then
        procedural: 60 Hz 99.16 / 96.62 -> 99.21 / 96.80 and 99.12 / 94.12 -> 99.18 /
        94.68; 30 Hz 99.13 / 95.71 -> 99.18 / 96.21 and 98.94 / 92.71 -> 99.07 / 92.95.
    part_keep_ratio: see part_keep_speed; a ratio of distances, the same at every rate.
    th_fet: largest 1 - cos between two points' features (ignored without features). At
        12 mm with follow_hands (16 training-split takes): 97.66 / 92.08 at 0.5,
        97.73 / 92.19 at 0.75, 97.73 / 92.28 at 1, 97.73 / 92.30 at 2 (no threshold);
        1 keeps out only edges between points of opposed features.
    lam: metres per unit of 1 - cos in the edge weight (the order in which edges merge).
        With the body and hands followed (16 training-split takes): 97.83 / 92.18 at 0,
        97.87 / 92.39 at 0.02, 97.87 / 92.26 at 0.05, 97.89 / 92.31 at 0.1,
        97.94 / 92.37 at 0.2, 97.91 / 92.32 at 0.5.
    q: order of the L-q norm that pools confidences per tracklet (0: voting, each member
        one vote for its arg-max, the dustbin included). Voting is the default: on 16
        training-split synthetic takes with the third default model (dustbin weight 0.5,
        steady rotations), body / hand F1 were 92.92 / 86.41 at q = 0, 92.09 / 86.25 at
        0.5, 92.06 / 86.23 at 1 and 92.07 / 86.14 at 2. A wrong member's confidence can
        outweigh several right ones at q >= 1; a vote cannot. With the fifth model and
        the hands followed (12 mm): 97.66 / 92.08 at q = 0, 97.49 / 91.42 at q = 1.
    split_conflicts: where a tracklet's label is taken in some of its frames (by a
        tracklet visited before it), it keeps that label in its other frames and its
        members there take its next candidates (kernels.tracklet_labels); without it
        the whole tracklet moves to its next candidate free in every frame, or becomes
        a ghost. With the fourth default model, 5.3 % of the finger points on 8
        training-split takes were ghosts for that reason alone; on 16 training-split
        takes splitting raised body / hand F1 from 94.57 / 88.05 to 95.38 / 88.09.
    follow_body: track the body's points in a frame that follows the body the same way
        (PartMotion; th_pos is then measured there). With the fifth default model and the
        hands followed, on 16 training-split takes, body / hand F1: 97.73 / 92.28 without
        it at 6 cm (97.43 at 4.5 cm); with it 97.55 at 3 cm, 97.78 at 4 cm, 97.87 at
        4.5 cm, 97.87 / 92.31 at 5 cm, 97.72 at 6 cm.
    hand_match_radius: metres; with follow_hands, each hand's per-frame step (from its
        labels' most confident points) is refined by pairing its points with their
        nearest points of the frame before within this radius (PartMotion,
        _matched_steps); 0 turns it off. Not scaled with the frame rate: it bounds the
        error of the labels' step, not the motion. With the seventh default model on 16
        training-split takes, body / hand F1: 98.29 / 92.36 without it, 98.29 / 92.97 at
        4.5 cm (grab takes 97.94 / 91.62 -> 97.95 / 92.48); in an offline version that
        left each batch's first frame unrefined, 98.30 / 92.73 at 3 cm, 98.29 / 92.94 at
        4.5 cm, 98.29 / 92.95 at 6 cm, 92.97 with three iterations. On 8 of those takes,
        hand steps from the true points (an oracle) gave 90.04 against 88.59 without
        refinement and 89.35 offline at 4.5 cm.
    window_growth: the thresholds (th_pos, th_pos_hand) grow over the edge window, from
        themselves at one frame to (1 + window_growth) times at W frames, linearly
        (growth_per_frame; none when W = 1): a marker moves further over two frames than
        over one. With the hands matched (above), 16 training-split takes, body / hand
        F1: 98.29 / 92.97 at 0, 98.28 / 93.01 at 0.25, 98.36 / 92.96 at 0.5, 98.32 / 92.62
        at 0.75; 32 takes: 98.28 / 92.15 at 0, 98.48 / 92.13 at 0.5. Measured at 120 Hz
        (W = 2). Positions only on the real 240 Hz captures (W = 4, 6 cm), purity
        KneeltoProne01 / PronetoRun01 fell / rose from 99.95 / 98.10 % to 98.91 / 98.81 %
        at 0.5, so `romo eval tracklets` keeps 0.
    share_prior_s: the order in which tracklets take their labels (where two claim one
        label in a frame, the first visited keeps it): descending share of their members'
        votes for their best label (q = 0; for q > 0 the power mean of their
        confidences), shrunk as if share_prior_s seconds more members had voted for
        nothing (share_prior(rate) members; 15 at 120 Hz). None: descending best
        score, the votes themselves (RoMo's order), by which a long tracklet that votes
        40 % for a label outranks a short one that votes for it alone. With the ninth
        default model, 16 training-split takes, body / hand F1: 98.89 / 94.00 by score;
        by share with a prior of 0 / 5 / 10 / 15 / 20 / 30 / 60 frames 98.76 / 94.00,
        99.00 / 94.40, 99.01 / 94.46, 99.02 / 94.46, 99.02 / 94.41, 98.98 / 94.40,
        98.97 / 94.23; on 32 takes 98.89 / 93.16 by score, 98.94 / 93.73 at 15 frames.

    th_pos without any following (positions only) was measured on the labeled real
    captures of ../shared/data/c3d/raw at 240 Hz (`romo eval tracklets`, window 1/60 s,
    default there WORLD_TH_POS): purity KneeltoProne01 / PronetoRun01 99.77 / 97.85 %
    at 4 cm, 99.95 / 98.10 % at 6 cm, 99.19 / 98.64 % at 8 cm; 6 cm also raised body F1
    from 90.4 to 91.3 on 4 training-split synthetic takes (120 Hz) with the second
    default model.
    """

    window_s: float = 1.0 / 60.0
    th_pos: float = 0.05
    th_pos_hand: float = 0.016
    th_fet: float = 1.0
    lam: float = 0.2
    q: float = 0.0
    split_conflicts: bool = True
    follow_hands: bool = True
    follow_body: bool = True
    hand_match_radius: float = 0.045
    window_growth: float = 0.5
    share_prior_s: float | None = 0.125
    hand_window_s: float | None = 1.0 / 30.0
    hand_split_ratio: float | None = 0.5
    part_keep_speed: float | None = 3.6
    part_keep_ratio: float = 0.5

    def __post_init__(self):
        if not (self.window_s > 0 and self.th_pos > 0 and self.th_pos_hand > 0 and self.th_fet >= 0 and self.lam >= 0
                and self.q >= 0 and self.hand_match_radius >= 0 and self.window_growth >= 0):
            raise ValueError("TrackletConfig: expected window_s, th_pos, th_pos_hand > 0 and th_fet, lam, q >= 0 "
                             f"and hand_match_radius, window_growth >= 0, got {self}")
        if self.hand_window_s is not None and not (0 < self.hand_window_s < np.inf):
            raise ValueError(f"TrackletConfig.hand_window_s: expected None or > 0 seconds, got {self.hand_window_s!r}")
        if self.hand_split_ratio is not None and not (0 < self.hand_split_ratio < np.inf):
            raise ValueError(f"TrackletConfig.hand_split_ratio: expected None or > 0, got {self.hand_split_ratio!r}")
        if self.part_keep_speed is not None and not (0 < self.part_keep_speed < np.inf):
            raise ValueError(f"TrackletConfig.part_keep_speed: expected None or > 0 m/s, got {self.part_keep_speed!r}")
        if not 0 < self.part_keep_ratio <= 1:
            raise ValueError(f"TrackletConfig.part_keep_ratio: expected a ratio in (0, 1], "
                             f"got {self.part_keep_ratio!r}")
        if self.share_prior_s is not None and not (0 <= self.share_prior_s < np.inf):
            raise ValueError(f"TrackletConfig.share_prior_s: expected None or >= 0 seconds, got {self.share_prior_s!r}")

    def share_prior(self, rate: float) -> float | None:
        """share_prior_s in members (frames) at `rate` Hz, as kernels.labels_from_candidates
        takes it (None: tracklets ranked by their best score)."""
        if not rate > 0:
            raise ValueError(f"rate: expected > 0 Hz, got {rate}")
        return None if self.share_prior_s is None else self.share_prior_s * rate

    def part_keep_radius(self, rate: float) -> float | None:
        """Metres: how far a point's predecessor may lie in the frame before at `rate` Hz
        (StickyParts; part_keep_speed over one frame), None: parts are not kept."""
        if not rate > 0:
            raise ValueError(f"rate: expected > 0 Hz, got {rate}")
        return None if self.part_keep_speed is None else self.part_keep_speed / rate

    def window(self, rate: float) -> int:
        """The edge window in frames at `rate` Hz."""
        if not rate > 0:
            raise ValueError(f"rate: expected > 0 Hz, got {rate}")
        return max(1, int(round(self.window_s * rate)))

    def growth_per_frame(self, rate: float) -> float:
        """The thresholds' growth per frame of an edge beyond the first at `rate` Hz
        (kernels.build_tracklets' gap_growth): window_growth spread over the window."""
        W = self.window(rate)
        return self.window_growth / (W - 1) if W > 1 else 0.0


WORLD_TH_POS = 0.06  # metres: th_pos for tracklets from world positions alone (romo eval tracklets)


def tracklets_of(points: np.ndarray, offsets: np.ndarray, rate: float, config: TrackletConfig = TrackletConfig(),
                 features: np.ndarray | None = None) -> np.ndarray:
    """Tracklet id per point (P,) for a raw cloud (points (P, 3) metres, offsets (T + 1,)) at `rate` Hz."""
    return kernels.build_tracklets(points, offsets, features, window=config.window(rate), th_pos=config.th_pos,
                                   th_fet=config.th_fet, lam=config.lam, gap_growth=config.growth_per_frame(rate))


# A label's most confident point of a frame marks it when at least this sure (sixth default
# model, 16 training-split takes, body / hand F1: 98.05 / 92.20 at 0.15, 98.07 / 92.22 at 0.3,
# 98.06 / 92.15 at 0.5).
PART_MOTION_CONFIDENCE = 0.3
GROUP_SHIFT = 1000.0  # metres between the tracking spaces of the parts followed (PartMotion)


def _median_of_finite(x: np.ndarray) -> np.ndarray:
    """(T, 3): per row and coordinate the median over axis 1 of x (T, M, 3) of its finite
    values (rows are all-finite or all-NaN per entry); 0 where there are none
    (np.nanmedian's result, without its per-slice cost)."""
    if x.shape[1] == 0:
        return np.zeros((len(x), 3))
    s = np.sort(x, axis=1)  # NaN sorts last
    n = np.isfinite(s).sum(1)  # (T, 3)
    lo = np.take_along_axis(s, np.maximum((n - 1) // 2, 0)[:, None], 1)[:, 0]
    hi = np.take_along_axis(s, np.minimum(n // 2, x.shape[1] - 1)[:, None], 1)[:, 0]
    return np.where(n > 0, 0.5 * (lo + hi), 0.0)


def _padded_frames(points: np.ndarray, frame: np.ndarray, n_frames: int) -> np.ndarray:
    """(T, m, 3): the points (P, 3) of each frame (frame (P,) ascending), m the most in one
    frame, NaN rows after a frame's last."""
    count = np.bincount(frame, minlength=n_frames)
    out = np.full((n_frames, max(int(count.max(initial=0)), 1), 3), np.nan)
    start = np.concatenate([[0], np.cumsum(count)[:-1]])
    out[frame, np.arange(len(frame)) - start[frame]] = points
    return out


def _check_offsets(offsets: np.ndarray, P: int) -> None:
    """ValueError unless offsets (int64) are (T + 1,) non-decreasing from 0 to P."""
    if offsets.ndim != 1 or len(offsets) < 1 or offsets[0] != 0 or offsets[-1] != P or (np.diff(offsets) < 0).any():
        raise ValueError(f"offsets: expected (T + 1,) non-decreasing from 0 to P = {P}")


MATCH_ITERATIONS = 2
MATCH_MIN_PAIRS = 3


def _matched_steps(step: np.ndarray, before: np.ndarray, after: np.ndarray, radius: float) -> np.ndarray:
    """A part's steps (T, 3) metres refined by its points: per frame, each point of `after`
    (T, m, 3; NaN rows: none) is paired with the point of `before` (the frame before,
    same layout) nearest to it once the step is taken out, if within `radius` metres,
    and the step moves by the median residual of the pairs (a translation-only ICP,
    MATCH_ITERATIONS times). A frame with fewer than MATCH_MIN_PAIRS pairs keeps its
    step. Unlike the labels' most confident points, the nearest points need no label:
    where the labeler swaps two fingers from one frame to the next, their most
    confident points jump by the fingers' spacing while the points themselves do not."""
    step = step.copy()
    for _ in range(MATCH_ITERATIONS):
        moved = after - step[:, None]  # (T, m, 3)
        d = np.linalg.norm(moved[:, :, None] - before[:, None], axis=-1)  # (T, m, m'), NaN for padding
        d = np.where(np.isnan(d), np.inf, d)
        j = d.argmin(2)
        near = np.take_along_axis(d, j[..., None], 2)[..., 0] <= radius  # (T, m)
        residual = moved - np.take_along_axis(before, j[..., None], 1)
        residual[~near] = np.nan
        enough = near.sum(1) >= MATCH_MIN_PAIRS
        step[enough] += _median_of_finite(residual[enough])
    return step


def majority_parts(confidences: np.ndarray, groups) -> np.ndarray:
    """(P,) int64 for each point (confidences (P, L + 1), last column the dustbin) the
    index of the group of labels (groups: disjoint label arrays) that holds over half
    its label mass, -1 where none does."""
    mass = confidences[:, :-1].sum(1)
    if not len(groups):
        return np.full(len(mass), -1, np.int64)
    over = np.stack([confidences[:, g].sum(1) > 0.5 * mass for g in groups], 1)
    return np.where(over.any(1), over.argmax(1), -1).astype(np.int64)


class PartMotion:
    """Tracking positions that follow each part (the body, each hand), so that its markers
    can be tracked with a tighter threshold however fast the part moves (label_batches).

    A finger marker moves up to 2 cm per frame at 120 Hz with the hand, as far as the
    next finger's markers lie from it, so in world positions only a threshold of a few
    mm keeps finger tracklets pure, and then they break within a few frames (1.9
    points long on average on 4 training-split takes with the fifth default model).
    Each part's translation is taken out instead: per frame, the median over the part's
    labels of the displacement of each label's most confident point (at least
    PART_MOTION_CONFIDENCE) from the frame before, where the label is found in both
    (0 where none is), summed over the take. The median of ten or more labels shrugs
    off a few wrong ones; a drift is harmless, since tracklets only compare points one
    edge window apart. On those takes, with the hand's rotation also taken out the same
    way (Kabsch), finger tracklets did no better. With a match radius, a part's step is
    then refined by its points themselves (_matched_steps): each is paired with the
    nearest point of the part in the frame before.

    A point belongs to a part when over half its label mass is on that part's labels
    (or when positions' `part` says so: label_batches passes StickyParts'); its
    tracking position is p - offset(frame) + GROUP_SHIFT along axis k (part k = 0, 1, 2
    of the groups given), so that no edge joins points of different parts. Other
    points (ghosts, mostly) keep their positions. State (each label's last position,
    the part's points in the last frame and the summed offset) carries from batch to
    batch.
    """

    def __init__(self, groups, match_radius=None):
        """groups: one (M_k,) array of label indices per part followed (at most 3).
        match_radius: per group, metres (0: none), the radius of the nearest-point
        refinement of its steps (_matched_steps); None: 0 for every group."""
        self.groups = [np.asarray(g, np.int64) for g in groups]
        if len(self.groups) > 3:
            raise ValueError(f"groups: expected at most 3 parts (one axis each), got {len(self.groups)}")
        radius = np.zeros(len(self.groups)) if match_radius is None else np.asarray(match_radius, np.float64)
        if radius.shape != (len(self.groups),) or not (np.isfinite(radius) & (radius >= 0)).all():
            raise ValueError(f"match_radius: expected {len(self.groups)} finite radii >= 0 (metres), got {match_radius}")
        self.match_radius = radius
        self._last = [np.full((len(g), 3), np.nan) for g in self.groups]
        self._offset = [np.zeros(3) for _ in self.groups]
        self._last_points = [np.zeros((0, 3)) for _ in self.groups]  # the part's points in the last frame seen

    def _advance(self, k: int, confidences: np.ndarray, points: np.ndarray, frame: np.ndarray,
                 n_frames: int, mine: np.ndarray) -> np.ndarray:
        """(n_frames, 3) float64 metres: part k's summed displacement at each frame of the
        next batch (frame (P,) of each point, confidences (P, L + 1), points (P, 3), mine
        (P,) the points of part k); the state moves on to the batch's end."""
        found = most_confident_points(confidences, frame, points, self.groups[k], n_frames,
                                      PART_MOTION_CONFIDENCE).astype(np.float64)
        pos = np.concatenate([self._last[k][None], found])
        step = _median_of_finite(pos[1:] - pos[:-1])  # (T, M, 3) -> (T, 3); NaN where a label is missing in either frame
        if self.match_radius[k] > 0 and n_frames:
            # The last frame seen, then the batch's frames: (T + 1, m, 3).
            last = self._last_points[k]
            seq = _padded_frames(np.concatenate([last, points[mine]]).astype(np.float64),
                                 np.concatenate([np.zeros(len(last), np.int64), frame[mine] + 1]), n_frames + 1)
            step = _matched_steps(step, seq[:-1], seq[1:], self.match_radius[k])
            self._last_points[k] = seq[-1][np.isfinite(seq[-1, :, 0])]
        out = self._offset[k] + np.cumsum(step, axis=0)
        if n_frames:
            self._last[k], self._offset[k] = found[-1], out[-1]
        return out

    def positions(self, points: np.ndarray, offsets: np.ndarray, confidences: np.ndarray,
                  part: np.ndarray | None = None) -> np.ndarray:
        """Tracking positions (P, 3) float32 of the next batch's points (points (P, 3)
        metres, offsets (T + 1,), confidences (P, L + 1), last column the dustbin). part:
        (P,) each point's part as an index into the groups (-1: none; StickyParts),
        None: the group holding over half its label mass."""
        points = np.asarray(points)
        offsets = np.asarray(offsets, np.int64)
        P = len(points)
        if points.ndim != 2 or points.shape[1] != 3:
            raise ValueError(f"points: expected shape (P, 3), got {points.shape}")
        _check_offsets(offsets, P)
        if np.ndim(confidences) != 2 or len(confidences) != P:
            raise ValueError(f"confidences: expected shape ({P}, L + 1), got {np.shape(confidences)}")
        top = max((int(g.max(initial=-1)) for g in self.groups), default=-1)
        if top >= confidences.shape[1] - 1:
            raise ValueError(f"label {top} of the groups: expected below the {confidences.shape[1] - 1} labels of the confidences")
        T = len(offsets) - 1
        frame = np.repeat(np.arange(T), np.diff(offsets))
        out = np.array(points, np.float64)
        if part is not None and np.shape(part) != (P,):
            raise ValueError(f"part: expected shape ({P},), got {np.shape(part)}")
        part = majority_parts(confidences, self.groups) if part is None else np.asarray(part)
        for k in range(len(self.groups)):
            mine = part == k
            off = self._advance(k, confidences, points, frame, T, mine)
            out[mine] += GROUP_SHIFT * np.eye(3)[k] - off[frame[mine]]
        return out.astype(np.float32)


def _nearest_before(points: np.ndarray, offsets: np.ndarray, radius: float, ratio: float) -> np.ndarray:
    """(P,) int64 for each point (points (P, 3) float32 metres, offsets (T + 1,)) the index of its
    predecessor: the nearest point of the frame before, when it lies within radius and
    every other point of that frame lies over 1 / ratio times as far; -1 where there is
    none (the first frame, too far or ambiguous)."""
    P = len(points)
    out = np.full(P, -1, np.int64)
    # Every pair of consecutive frames within radius / ratio: the nearest and its rivals.
    later, earlier, dist = kernels.tracklet_edges(points, offsets, None, window=1, th_pos=radius / ratio, lam=0.0)
    if not len(later):
        return out
    # The edges come sorted by their later point: per point, the nearest and the runner-up.
    start = np.nonzero(np.r_[True, later[1:] != later[:-1]])[0]
    count = np.diff(np.r_[start, len(later)])
    d1 = np.minimum.reduceat(dist, start)
    is_min = dist == np.repeat(d1, count)
    seen = np.cumsum(is_min)
    nearest = is_min & (seen - np.repeat(seen[start] - is_min[start], count) == 1)  # first nearest only
    d2 = np.minimum.reduceat(np.where(nearest, np.inf, dist), start)
    ok = (d1 <= radius) & (d1 < ratio * d2)
    out[later[start[ok]]] = earlier[nearest][ok]
    return out


class StickyParts:
    """The part (body, left hand, right hand) each point is tracked with, kept along
    its chain of predecessors.

    On its own a point belongs to part k when over half its label mass lies on part
    k's labels (groups[k]; -1: none). A point with a predecessor (_nearest_before: the
    nearest point of the frame before, within radius and without a rival nearly as
    near) takes its predecessor's part instead, unless that is none, so a chain of
    points keeps the first part one of its points had. The parts decide the tracking
    stream and the moving frame of each point (PartTrackletStreams, PartMotion), and a
    point that changes stream ends its tracklet: the thumb's proximal marker beside
    the hand-back marker, whose mass wavers about one half between the body net's
    labels and the hand net's, changed stream between 743 of 8,081 pairs of
    consecutive frames on 8 training-split grab takes (TrackletConfig.part_keep_speed).
    The last frame's points and parts carry from batch to batch.
    """

    def __init__(self, groups, radius: float, ratio: float):
        self.groups = [np.asarray(g, np.int64) for g in groups]
        if not (np.isfinite(radius) and radius > 0):
            raise ValueError(f"radius: expected metres > 0, got {radius!r}")
        if not 0 < ratio <= 1:
            raise ValueError(f"ratio: expected a ratio of distances in (0, 1], got {ratio!r}")
        self.radius, self.ratio = float(radius), float(ratio)
        self._last_points = np.zeros((0, 3), np.float32)  # float32, as kernels.tracklet_edges takes them
        self._last_parts = np.zeros(0, np.int64)

    def own_parts(self, confidences: np.ndarray) -> np.ndarray:
        """(P,) int64 the part holding over half of each point's label mass (confidences
        (P, L + 1), last column the dustbin), -1 where none does (majority_parts)."""
        return majority_parts(np.asarray(confidences), self.groups)

    def parts(self, points: np.ndarray, offsets: np.ndarray, confidences: np.ndarray) -> np.ndarray:
        """(P,) int64 the part of each of the next batch's points (points (P, 3) metres,
        offsets (T + 1,), confidences (P, L + 1)); -1 none."""
        points = np.asarray(points, np.float32)
        offsets = np.asarray(offsets, np.int64)
        P = len(points)
        _check_offsets(offsets, P)
        if np.ndim(confidences) != 2 or len(confidences) != P:
            raise ValueError(f"confidences: expected shape ({P}, L + 1), got {np.shape(confidences)}")
        T, n_last = len(offsets) - 1, len(self._last_points)
        bounds = np.r_[0, offsets + n_last]  # frame 0: the last batch's last frame, then the batch's
        pred = _nearest_before(np.concatenate([self._last_points, points]), bounds, self.radius, self.ratio)
        part = np.concatenate([self._last_parts, self.own_parts(confidences)])
        for t in range(1, T + 1):  # frame by frame, each point after its predecessor
            a, b = bounds[t], bounds[t + 1]
            before = pred[a:b]
            kept = np.where(before >= 0, part[np.maximum(before, 0)], -1)
            part[a:b] = np.where(kept >= 0, kept, part[a:b])
        part = part[n_last:]
        if T:  # the batch's last frame (perhaps empty) is the next batch's frame before
            a = offsets[T - 1]
            self._last_points, self._last_parts = points[a:].copy(), part[a:].copy()
        return part


def split_ambiguous_links(points: np.ndarray, counts: np.ndarray, ids: np.ndarray, ratio: float, first: int = 0,
                          next_id: int | None = None) -> np.ndarray:
    """Tracklet ids (P,) with each tracklet cut before every point i (index >= first) whose
    link from the tracklet's previous point p is ambiguous: another point of i's frame
    lies closer to p than ratio x |x_i - x_p|. From such a point on, the tracklet's
    points take a new id (next_id, next_id + 1, ...; default max(ids) + 1), in the order
    of their tracklets' ids and frames. points (P, 3) metres in frame order, counts
    (F,) points per frame, ids (P,) as kernels.build_tracklets gives them (-1: none)."""
    points = np.asarray(points, np.float32)
    counts = np.asarray(counts, np.int64)
    ids = np.asarray(ids, np.int64)
    P = len(points)
    if not (0 < ratio < np.inf):
        raise ValueError(f"ratio: expected > 0, got {ratio!r}")
    if points.shape != (P, 3) or ids.shape != (P,) or counts.ndim != 1 or counts.sum() != P or (counts < 0).any():
        raise ValueError(f"expected points (P, 3), ids (P,) and counts (F,) >= 0 summing to P, got "
                         f"{points.shape}, {ids.shape} and {counts.shape} (sum {counts.sum()})")
    frame = np.repeat(np.arange(len(counts)), counts)
    real = np.nonzero(ids >= 0)[0]
    order = real[np.lexsort((frame[real], ids[real]))]  # by tracklet, then frame
    same = ids[order[1:]] == ids[order[:-1]]
    cur, prev = order[1:][same], order[:-1][same]
    keep = cur >= first
    cur, prev = cur[keep], prev[keep]
    if not len(cur):
        return ids
    own = np.linalg.norm(points[cur] - points[prev], axis=1)
    # Distances from p to every point of i's frame (padding rows: inf), i's own left out.
    d = np.linalg.norm(_padded_frames(points, frame, len(counts))[frame[cur]] - points[prev][:, None], axis=2)
    d[np.isnan(d)] = np.inf
    slot = np.arange(P) - np.r_[0, np.cumsum(counts)[:-1]][frame]
    d[np.arange(len(cur)), slot[cur]] = np.inf
    cut = np.zeros(P, bool)
    cut[cur[d.min(1) < ratio * own]] = True
    if not cut.any():
        return ids
    # Along `order` a cut starts a new piece, and every point after it in its tracklet follows.
    c = cut[order]
    start = np.r_[True, ~same]
    cum = np.cumsum(c)
    moved = cum > (cum - c)[start][np.cumsum(start) - 1]  # a cut at or before it in its tracklet
    out = ids.copy()
    out[order[moved]] = (int(ids.max()) + 1 if next_id is None else next_id) + np.cumsum(c[moved]) - 1
    return out


class TrackletStream:
    """Tracklets of a take built frame batch by frame batch, with bounded memory.

    Each push clusters its frames together with the last `window` frames of the
    batches before (kernels.build_tracklets with fixed_ids): tracklets carry across
    batch boundaries and keep their ids. Only those frames' points and features are
    kept between pushes. Within a batch the clustering is the whole-take greedy one;
    at a boundary, two tracklets that both reach back before it are not merged there.
    """

    def __init__(self, rate: float, config: TrackletConfig = TrackletConfig(), split_ratio: float | None = None):
        """split_ratio: a pushed point whose distance to its tracklet's previous point is
        over 1 / split_ratio times that previous point's distance to another point of the
        pushed point's frame starts a new tracklet (split_ambiguous_links); None: never."""
        if split_ratio is not None and not (0 < split_ratio < np.inf):
            raise ValueError(f"split_ratio: expected None or > 0, got {split_ratio!r}")
        self.split_ratio = split_ratio
        self.config = config
        self.window = config.window(rate)
        self.gap_growth = config.growth_per_frame(rate)
        self.n_tracklets = 0
        self._points = np.zeros((0, 3), np.float32)
        self._counts = np.zeros(0, np.int64)  # points per kept frame
        self._features = None
        self._ids = np.zeros(0, np.int64)
        self._th = np.zeros(0, np.float32)

    @property
    def open_ids(self) -> np.ndarray:
        """Ids of the tracklets that can still grow: those holding a point of the kept frames."""
        return np.unique(self._ids[self._ids >= 0])

    def push(self, points: np.ndarray, offsets: np.ndarray, features: np.ndarray | None = None,
             point_th_pos: np.ndarray | None = None) -> np.ndarray:
        """The tracklet ids (P,) of the next frames' points (points (P, 3) metres, offsets
        (T + 1,), features (P, d) or None; give features in every push or in none).
        point_th_pos: (P,) metres, each point's distance threshold (None: config.th_pos)."""
        points = np.asarray(points, np.float32)
        offsets = np.asarray(offsets, np.int64)
        if offsets.ndim != 1 or len(offsets) < 1 or offsets[0] != 0 or offsets[-1] != len(points):
            raise ValueError(f"offsets: expected (T + 1,) from 0 to P = {len(points)}")
        if (features is None) != (self._features is None) and len(self._ids) and len(points):
            raise ValueError("features: give them in every push or in none")
        if features is None and self._features is not None and not len(points):
            features = np.zeros((0, self._features.shape[1]), np.float32)  # an empty batch keeps the features on
        c = self.config
        n_fixed = len(self._ids)
        all_points = np.concatenate([self._points, points])
        counts = np.concatenate([self._counts, np.diff(offsets)])
        all_offsets = np.r_[0, np.cumsum(counts)].astype(np.int64)
        all_features = None
        if features is not None:
            features = np.asarray(features, np.float32)
            old = self._features
            if old is None or not len(old):
                old = np.zeros((0, features.shape[1]), np.float32)
            if not len(features):  # an empty batch's features may have any width
                features = np.zeros((0, old.shape[1]), np.float32)
            if features.ndim != 2 or len(features) != len(points) or features.shape[1] != old.shape[1]:
                raise ValueError(f"features: expected shape ({len(points)}, {old.shape[1] or 'd'}), got {features.shape}")
            all_features = np.concatenate([old, features])
        th = np.full(len(points), c.th_pos, np.float32) if point_th_pos is None else np.asarray(point_th_pos, np.float32)
        if th.shape != (len(points),):
            raise ValueError(f"point_th_pos: expected shape ({len(points)},), got {th.shape}")
        all_th = np.concatenate([self._th, th])
        ids = kernels.build_tracklets(all_points, all_offsets, all_features, window=self.window, th_pos=c.th_pos,
                                      th_fet=c.th_fet, lam=c.lam, fixed_ids=self._ids, first_new_id=self.n_tracklets,
                                      point_th_pos=all_th, gap_growth=self.gap_growth)
        self.n_tracklets = max(self.n_tracklets, int(ids.max(initial=-1)) + 1)
        if self.split_ratio is not None:
            ids = split_ambiguous_links(all_points, counts, ids, self.split_ratio, n_fixed, self.n_tracklets)
            self.n_tracklets = max(self.n_tracklets, int(ids.max(initial=-1)) + 1)
        # Keep the last `window` frames for the next push.
        keep_frames = min(self.window, len(counts))
        start = all_offsets[len(counts) - keep_frames]
        self._points, self._counts, self._ids = all_points[start:], counts[len(counts) - keep_frames:], ids[start:]
        self._th = all_th[start:]
        self._features = None if all_features is None else all_features[start:]
        return ids[n_fixed:]


class PartTrackletStreams:
    """Two TrackletStreams side by side, one for the body's points and one for the
    fingers' (each point's group given per push), so that each has its own edge window:
    TrackletConfig.window_s for the body, hand_window_s (None: window_s) for the fingers.
    The fingers' stream also cuts its ambiguous links (TrackletConfig.hand_split_ratio).
    The two groups never share a tracklet; ids are 2 i for the body stream's tracklet i
    and 2 i + 1 for the fingers' (unique over the take, increasing with i)."""

    def __init__(self, rate: float, config: TrackletConfig = TrackletConfig()):
        hand = config if config.hand_window_s is None else replace(config, window_s=config.hand_window_s)
        self.streams = (TrackletStream(rate, config), TrackletStream(rate, hand, config.hand_split_ratio))

    @property
    def open_ids(self) -> np.ndarray:
        """Ids of the tracklets that can still grow, in both groups (sorted)."""
        return np.sort(np.concatenate([2 * s.open_ids + g for g, s in enumerate(self.streams)]))

    def push(self, points: np.ndarray, offsets: np.ndarray, features: np.ndarray | None,
             point_th_pos: np.ndarray | None, fingers: np.ndarray) -> np.ndarray:
        """The tracklet ids (P,) of the next frames' points, as TrackletStream.push, with
        fingers (P,) bool: the points tracked in the fingers' stream."""
        points = np.asarray(points, np.float32)
        offsets = np.asarray(offsets, np.int64)
        P = len(points)
        _check_offsets(offsets, P)
        fingers = np.asarray(fingers)
        if fingers.dtype != bool or fingers.shape != (P,):
            raise ValueError(f"fingers: expected a bool array of shape ({P},), got {fingers.dtype} {fingers.shape}")
        frame = np.repeat(np.arange(len(offsets) - 1), np.diff(offsets))
        ids = np.empty(P, np.int64)
        for g, (stream, sel) in enumerate(zip(self.streams, (~fingers, fingers))):
            off = np.r_[0, np.cumsum(np.bincount(frame[sel], minlength=len(offsets) - 1))].astype(np.int64)
            got = stream.push(points[sel], off, None if features is None else features[sel],
                              None if point_th_pos is None else np.asarray(point_th_pos)[sel])
            ids[sel] = np.where(got >= 0, 2 * got + g, -1)
        return ids


class ScorePool:
    """The L-q pooled label scores of a take's tracklets, summed batch by batch, with
    bounded memory.

    Open tracklets (those that may still grow) keep their sums over all L + 1 columns
    (kernels.tracklet_score_sums); a closed one keeps only its candidates, the labels
    it can still take (kernels.label_candidates), its max_candidates best at most
    (0: all): usually one or two, none for a ghost. `labels` then resolves the take's
    conflicts (kernels.labels_from_candidates) as kernels.tracklet_labels does on the
    whole take's confidences: exactly so, unless a tracklet finds all its kept
    candidates taken (it is then a ghost, where the whole take would give it its
    next best label). split_conflicts: conflicts resolved per member, as
    kernels.tracklet_labels' split_conflicts (TrackletConfig.split_conflicts);
    share_prior: members, tracklets ranked by their score's share (as there;
    TrackletConfig.share_prior), None: by the score.
    """

    def __init__(self, n_columns: int, q: float, max_candidates: int = 8, split_conflicts: bool = False,
                 share_prior: float | None = None):
        self.q = q
        self.split_conflicts = split_conflicts
        self.share_prior = share_prior
        self.max_candidates = max_candidates
        self.n_labels = n_columns - 1
        self.open_ids = np.zeros(0, np.int64)  # sorted
        self.open_sums = np.zeros((0, n_columns), np.float64)
        self._closed = []  # (ids (m,), ptr (m + 1,), labels (C,), scores (C,)) per close

    def add(self, ids: np.ndarray, confidences: np.ndarray) -> None:
        """Adds the confidences (P, L + 1) of points with tracklet ids (P,) (-1: none)."""
        real = ids >= 0
        if not real.any():
            return
        used, local = np.unique(ids[real], return_inverse=True)
        part = kernels.tracklet_score_sums(local, np.ascontiguousarray(confidences[real]), self.q, len(used))
        merged = np.union1d(self.open_ids, used)
        sums = np.zeros((len(merged), self.open_sums.shape[1]), np.float64)
        sums[np.searchsorted(merged, self.open_ids)] = self.open_sums
        sums[np.searchsorted(merged, used)] += part
        self.open_ids, self.open_sums = merged, sums

    def close_all_but(self, still_open: np.ndarray) -> None:
        """Closes every open tracklet not in still_open (ids that may still get points)."""
        keep = np.isin(self.open_ids, still_open)
        if (~keep).any():
            ptr, labels, scores = kernels.label_candidates(self.open_sums[~keep], self.q, self.max_candidates)
            self._closed.append((self.open_ids[~keep], ptr, labels, scores))
        self.open_ids, self.open_sums = self.open_ids[keep], self.open_sums[keep]

    def labels(self, ids: np.ndarray, offsets: np.ndarray) -> np.ndarray:
        """Closes every tracklet and returns the label of each point (P,) int32 (-1 ghost)."""
        self.close_all_but(np.zeros(0, np.int64))
        n = int(ids.max(initial=-1)) + 1
        count = np.zeros(n + 1, np.int64)
        rows_label, rows_score, rows_tid = [], [], []
        for tid, ptr, lab, sc in self._closed:
            per = np.diff(ptr)
            count[tid + 1] += per
            rows_tid.append(np.repeat(tid, per))
            rows_label.append(lab)
            rows_score.append(sc)
        tid = np.concatenate(rows_tid) if rows_tid else np.zeros(0, np.int64)
        order = np.argsort(tid, kind="stable")
        lab = np.concatenate(rows_label)[order] if rows_label else np.zeros(0, np.int32)
        sc = np.concatenate(rows_score)[order] if rows_score else np.zeros(0, np.float32)
        return kernels.labels_from_candidates(ids, offsets, np.cumsum(count), lab, sc, self.n_labels,
                                              self.split_conflicts, self.share_prior, self.q)[0]
