"""The labeling pipeline (RoMo Sec. 3), frame batch by frame batch:

1. centre each frame on its mean; the aligner's rotation (projected onto SO(3); gross
   errors replaced from the neighbouring frames; where it jumps further than a body
   turns, the body net's second opinion, turns.py) turns it into the body's root frame;
   these rotations are worked out for the whole take first (body_rotations);
2. the segmenter gives each point P(body), P(left hand), P(right hand), P(ghost);
3. the body net labels the body and ghost points (53 labels + dustbin, Sinkhorn in C++);
4. each hand's frame comes from the hand aligner (the points around the hand's centre, a
   mean shift on the segmenter's P(hand); gross errors replaced from the neighbouring
   frames by hands.steady_rotations) or, in models without one, from the body net's
   wrist and hand-back markers (hands.py); the hand net labels each hand's points in it
   (10 labels + dustbin; the left hand mirrored); with a hand aligner, the frames are
   then fitted again to the wrist and hand-back markers that pass found, the hand net
   labels each hand again, and per frame each hand keeps the pass it is surer under
   (hand_refit.py);
5. the wrist and hand-back pairs' mass split by which of the two is on the thumb side
   of the fingers the hand net found (sides.py);
6. tracklets from positions and features (C++; the body's and each hand's points in
   a frame that follows that part, tracklets.PartMotion), carried from batch to batch, L-q
   pooled labels with per-frame conflicts resolved (C++) at the end of the take;
7. the rigid check (rigid.py): labels that break the take's rigid marker distances are
   exchanged or dropped, and free points that fit a missing label take it; labeled markers out
   (label_batches: bounded memory on long takes);
8. with config.hand_adaptation, a copy of the hand net adapted to the take on the hand
   clouds of steps 1-7 and the labels they gave (adaptation.py), and steps 1-7 again
   with it; steps 1-3 and step 4's hand frames come back from the first pass where it
   kept them (networks.BodyStages, HandAdaptation.reuse_frames); once per round
   (HandAdaptation.rounds, 2 as shipped), each round adapting the last round's net again
   on the labels of the pass it gave (the first pass's clouds).

A single whole-cloud net (the SOMA-like baseline) replaces 2-4 when the model has one.
Steps 1-4 are the network stage (networks.py: network_batches), 5-7 the labeling stage
(this module: label_batches, so step 5 works on any confidences); config.py holds the
settings of both (LabelConfig).
"""
from __future__ import annotations

import contextlib
from dataclasses import replace

import numpy as np

from romo import kernels
from romo.labeling.adaptation import HandClouds, adapted_model
from romo.labeling.config import LABEL_STAGE_FIELDS, LabelConfig
from romo.labeling.continuity import mend_glitches
from romo.labeling.networks import BodyStages, body_rotations, network_batches, network_confidences
from romo.labeling.rigid import check_labels, labeled_markers
from romo.labeling.sides import resolve_sides, side_pairs
from romo.labeling.tracklets import PartMotion, PartTrackletStreams, ScorePool, StickyParts, TrackletStream
from romo.takes import LabeledTake, RawTake

__all__ = ["LABEL_STAGE_FIELDS", "LabelConfig", "TOP_K", "body_rotations", "check_metres", "label_batches", "label_take",
           "labels_from_confidences", "mirror_labels", "network_batches", "network_confidences", "own_votes"]


MAX_FRAME_EXTENT = 50.0  # metres: more than any capture volume, less than a body in millimetres or centimetres


def check_metres(raw: RawTake) -> None:
    """ValueError when the take's frames span more than MAX_FRAME_EXTENT (the median over
    its frames of two or more points of each frame's largest extent along an axis):
    its points are not in metres."""
    counts = np.diff(raw.offsets)
    starts = raw.offsets[:-1][counts > 0]
    if not len(starts):
        return
    extent = np.maximum.reduceat(raw.points, starts) - np.minimum.reduceat(raw.points, starts)
    extent = extent[counts[counts > 0] > 1]
    if len(extent) and (spread := float(np.median(extent.max(1)))) > MAX_FRAME_EXTENT:
        raise ValueError(f"points: a frame spans {spread:.4g} units (median over frames), more than any capture "
                         f"volume in metres ({MAX_FRAME_EXTENT:g} m): romo expects metres (millimetres divide by 1000)")


# Mean confidences of the labeled points (LabeledTake.mean_confidence), measured on
# 2026-12-24 with the twenty-fourth release: 0.746-0.972 per take on the 64 training-split
# takes of the seed-616,161 selection sets (grasps and procedural fingers, production and
# grab alternating; medians 0.931 and 0.902); 0.297-0.554 on the 19 files (15 captures) of
# other marker sets in ../shared/data/c3d (docs/labeling.md, "When the labels are in doubt").
LOW_MEAN_CONFIDENCE = 0.65


def labeling_doubt(labeled: LabeledTake, threshold: float = LOW_MEAN_CONFIDENCE) -> str | None:
    """A warning for labels to check by eye: a take without points (a file whose markers
    are all invalid), no point labeled, or the labels' mean confidence under `threshold`,
    as where the capture is not the model's marker suit or not one actor. None when the
    labels look like those of the model's own takes."""
    suit = f"takes of the model's own {len(labeled.marker_names)}-marker suit"
    if not len(labeled.point_labels):
        return f"the take has no point in its {labeled.markers.shape[0]} frames: nothing was labeled"
    if not (labeled.point_labels >= 0).any():
        return (f"none of the {len(labeled.point_labels)} points was labeled (all taken for ghosts; {suit} label "
                f"most of theirs): is this capture of that suit, and in metres?")
    mean = labeled.mean_confidence
    if mean >= threshold:
        return None
    return (f"the labels' mean confidence is {mean:.2f}, under {threshold:g} ({suit}: about 0.9): is this "
            f"capture of that suit and of one actor? Check the labels before using them")


def label_take(raw: RawTake, model=None, config: LabelConfig = LabelConfig()) -> LabeledTake:
    """Labels a raw take (points in metres, any frame rate; frames spanning more than
    MAX_FRAME_EXTENT are refused, check_metres) with a LabelingModel (None: the
    default model shipped with romo); see the module docstring for the stages. Memory
    stays bounded on long takes: the networks' confidences and features live for one
    batch of config.batch_frames frames (label_batches), and with config.hand_adaptation
    the first pass keeps the hand clouds of at most its max_frames frames and, for the
    passes after it, the body stage of at most its reuse_frames frames (networks.BodyStages)."""
    check_metres(raw)
    if model is None:
        from romo.labeling.model import load_model

        model = load_model()
    adaptation = config.hand_adaptation if model.staged else None
    clouds = None if adaptation is None else HandClouds(raw.n_frames, adaptation.max_frames)
    stages = None if adaptation is None else BodyStages(adaptation.reuse_frames)
    labeled = _one_pass(raw, model, config, clouds, stages)
    if adaptation is None:
        return labeled
    for round_ in range(adaptation.rounds):
        adapted = adapted_model(model, clouds, labeled.point_labels, adaptation)
        if adapted is model:  # nothing adapted: the same labels
            return labeled
        model = adapted
        if round_ == adaptation.rounds - 1:
            del clouds  # the last pass needs them no more: freed before it runs
        labeled = _one_pass(raw, model, config, body_stages=stages)
    return labeled


def _one_pass(raw: RawTake, model, config: LabelConfig, hand_clouds: HandClouds | None = None,
              body_stages: BodyStages | None = None) -> LabeledTake:
    """Steps 1-7 of the module docstring (hand_clouds and body_stages: kept and taken as
    network_batches says)."""
    # Closed on any exit, so that an error in the labeling stage cannot leave torch single-threaded.
    with contextlib.closing(network_batches(model, raw, config, hand_clouds, body_stages)) as batches:
        return label_batches(raw, batches, tuple(model.marker_names), config, model.parts)


def labels_from_confidences(raw: RawTake, conf: np.ndarray, feats: np.ndarray, names, config: LabelConfig,
                            parts: np.ndarray | None = None) -> LabeledTake:
    """The tracklet and labeling stages on given per-point confidences (P, N + 1) and
    features (P, d) of a whole take, batch by batch as label_take runs them (parts: as
    in label_batches)."""
    if conf.shape != (len(raw.points), len(names) + 1):
        raise ValueError(f"conf: expected shape ({len(raw.points)}, {len(names) + 1}), got {conf.shape}")
    if feats.shape[0] != len(raw.points):
        raise ValueError(f"feats: expected {len(raw.points)} rows, got {feats.shape}")
    T, off = raw.n_frames, raw.offsets

    def batches():
        for t0 in range(0, T, config.batch_frames):
            t1 = min(T, t0 + config.batch_frames)
            yield t0, t1, conf[off[t0]:off[t1]], feats[off[t0]:off[t1]]

    return label_batches(raw, batches(), names, config, parts)


TOP_K = 8  # per-point confidences kept for the final labels (see label_batches)


def mirror_labels(names, among: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Each label's left/right mirror (N,) int (-1: none) and side (N,) int8 (+1 left, -1
    right, 0 neither), by name: "L" + x and "R" + x are mirrors when both are labels
    (LMT1 and RMT1, LFHD and RFHD). among (N,) bool: only these labels get a mirror (None: all)."""
    index = {n: i for i, n in enumerate(names)}
    mirror = np.full(len(names), -1, np.int64)
    side = np.zeros(len(names), np.int8)
    allowed = np.ones(len(names), bool) if among is None else np.asarray(among, bool)
    for i, n in enumerate(names):
        j = index.get(("R" if n[:1] == "L" else "L") + n[1:]) if n[:1] in ("L", "R") else None
        if j is not None and allowed[i] and allowed[j]:
            mirror[i], side[i] = j, 1 if n[0] == "L" else -1
    return mirror, side


def own_votes(top_labels: np.ndarray, top_conf: np.ndarray, dustbin: np.ndarray, dustbin_weight: float) -> np.ndarray:
    """(P,) int64: the label each point votes for alone, as in the tracklets' votes (q = 0):
    its most confident label (top_labels (P, k), top_conf (P, k)), or -1 where
    dustbin_weight x its dustbin confidence (P,) is higher."""
    if not len(top_labels):
        return np.zeros(0, np.int64)
    best = np.take_along_axis(top_labels, top_conf.argmax(1)[:, None], 1)[:, 0].astype(np.int64)
    return np.where(top_conf.max(1) >= dustbin_weight * dustbin, best, -1)


def label_batches(raw: RawTake, batches, names, config: LabelConfig, parts: np.ndarray | None = None) -> LabeledTake:
    """The tracklet and labeling stages, batch by batch: `batches` yields (t0, t1,
    confidences (V, N + 1), features (V, d) or None) for consecutive frame ranges.

    parts: (N,) part of each label (0 body, 1 left hand, 2 right hand) or None. A point
    with more than half its label confidence on hand labels is tracked with
    config.tracklets.th_pos_hand instead of th_pos (None: th_pos for every point), in
    positions that follow its hand (PartMotion) when config.tracklets.follow_hands,
    and with hand_window_s set, in a stream of its own with that edge window
    (PartTrackletStreams); the body's points follow the body when
    config.tracklets.follow_body. With config.tracklets.part_keep_speed, a point takes
    the part of its predecessor in the frame before (StickyParts) for all of these,
    so that a point whose mass wavers about one half keeps its stream.

    With config.resolve_sides, each batch's confidences first go through
    sides.resolve_sides (the pairs of `names` it knows; none: unchanged); then their
    dustbin column is weighted by config.dustbin_weight for the label decisions below.

    Tracklets carry across batches (TrackletStream) and their L-q sums add up
    (ScorePool); the labels are resolved once the take is over, then go through the
    rigid check (config.rigid, romo.labeling.rigid.check_labels; given parts and with
    config.rigid.use_votes, with each point's own vote and the body's labels as
    voted_labels; the body's labels as misfit_labels, and as relabel_from every label with
    config.rigid.relabel_body, else the fingers'; with config.rigid.sure_pairs, the votes
    of at least that confidence as sure_votes), with the continuity check (config.continuity,
    romo.labeling.continuity.mend_glitches, every label) before and after it. Between
    batches only the tracklet ids (P,), each point's TOP_K most confident labels with their
    confidences and its dustbin confidence are kept, with the sums of the open
    tracklets and the candidate labels of the closed ones (ScorePool). A point's
    reported confidence is that of its final label when the label is among its TOP_K
    (always so when the confidence is over 1 / (TOP_K + 1), since a row sums to at
    most 1), else 0. Without tracklets (config.use_tracklets False) each frame's
    conflicts are resolved within its batch, by confidence (for any q).
    """
    import torch

    T, P, N = raw.n_frames, len(raw.points), len(names)
    off = raw.offsets
    if parts is not None and np.shape(parts) != (N,):
        raise ValueError(f"parts: expected shape ({N},), got {np.shape(parts)}")
    hand_labels = None if parts is None else np.nonzero(np.asarray(parts) > 0)[0]
    pairs = side_pairs(names)
    q = config.tracklets.q
    k = min(TOP_K, N)
    top_labels = np.zeros((P, k), np.int16)
    top_conf = np.zeros((P, k), np.float32)
    dustbin = np.zeros(P, np.float32)
    labels = np.full(P, -1, np.int32)
    ids = np.full(P, -1, np.int64)
    # Fingers get their own edge window (TrackletConfig.hand_window_s) in a stream of their own.
    by_part = config.tracklets.hand_window_s is not None and hand_labels is not None and len(hand_labels) > 0
    stream = None
    if config.use_tracklets:
        stream = (PartTrackletStreams if by_part else TrackletStream)(raw.rate, config.tracklets)
    motion = None
    followed = [k for k, on in ((0, config.tracklets.follow_body), (1, config.tracklets.follow_hands),
                                (2, config.tracklets.follow_hands)) if on]
    part_labels = None if parts is None else [np.nonzero(np.asarray(parts) == k)[0] for k in range(3)]
    if stream is not None and followed and parts is not None:
        motion = PartMotion([part_labels[k] for k in followed],
                            [config.tracklets.hand_match_radius if k > 0 else 0.0 for k in followed])
    sticky = None
    keep_radius = config.tracklets.part_keep_radius(raw.rate)
    if stream is not None and parts is not None and keep_radius is not None:
        sticky = StickyParts(part_labels, keep_radius, config.tracklets.part_keep_ratio)
        # part (0 body, 1 left, 2 right, -1 none) -> its index among the parts followed
        followed_index = np.array([followed.index(k) if k in followed else -1 for k in range(3)] + [-1])
    pool = ScorePool(N + 1, q, split_conflicts=config.tracklets.split_conflicts,
                     share_prior=config.tracklets.share_prior(raw.rate))
    done = 0
    for t0, t1, c, f in batches:
        a, b = off[t0], off[t1]
        if t0 != done or c.shape != (b - a, N + 1):
            raise ValueError(f"batch of frames {t0}..{t1}: expected frames from {done} and confidences of shape "
                             f"({b - a}, {N + 1}), got {c.shape}")
        done = t1
        local = off[t0:t1 + 1] - a
        if config.resolve_sides and len(pairs) and b > a:
            c = resolve_sides(c, raw.points[a:b], np.repeat(np.arange(t1 - t0), np.diff(local)), t1 - t0, pairs)
        if b > a:
            if k < N:  # torch's top-k: twice as fast as numpy's argpartition on rows of 73
                best = torch.topk(torch.from_numpy(np.ascontiguousarray(c[:, :N])), k, dim=1).indices.numpy()
            else:
                best = np.broadcast_to(np.arange(N), (b - a, N))
            top_labels[a:b] = best
            top_conf[a:b] = np.take_along_axis(c, best, 1)
            dustbin[a:b] = c[:, N]
            if config.dustbin_weight != 1.0:
                c = c.copy()  # the caller's confidences stay as they are
                c[:, N] *= config.dustbin_weight
        if stream is not None:
            use_f = config.use_features and f is not None
            th = fingers = part = None
            if hand_labels is not None and len(hand_labels):
                fingers = c[:, hand_labels].sum(1) > 0.5 * c[:, :N].sum(1)
            if sticky is not None:  # each point's part kept along its chain of predecessors
                whole = sticky.parts(raw.points[a:b], local, c)
                part = followed_index[whole]
                if fingers is not None:
                    fingers = np.where(whole >= 0, whole > 0, fingers)
            if fingers is not None:
                th = np.where(fingers, config.tracklets.th_pos_hand, config.tracklets.th_pos).astype(np.float32)
            track = raw.points[a:b] if motion is None else motion.positions(raw.points[a:b], local, c, part)
            groups = (fingers,) if by_part else ()  # PartTrackletStreams: which stream each point goes to
            ids[a:b] = stream.push(track, local, f if use_f else None, th, *groups)
            pool.add(ids[a:b], c)
            pool.close_all_but(stream.open_ids)
        elif b > a:
            # Each point alone: every q > 0 scores a label by its confidence, while votes
            # (q = 0) would all be 1 and leave the frame's conflicts to point order.
            labels[a:b] = kernels.tracklet_labels(np.arange(b - a, dtype=np.int64), local, c, q if q > 0 else 1.0)[0]
    if done != T:
        raise ValueError(f"batches ended at frame {done} of {T}")
    if stream is not None:
        labels = pool.labels(ids, off)
        if config.continuity is not None and config.continuity.before_rigid:  # fewer glitches in the pairs it learns
            before = replace(config.continuity, take_unpredicted=False)
            labels = mend_glitches(raw.points, off, labels, np.arange(N), before, raw.rate)
        if config.rigid is not None:
            votes, voted_labels = None, None
            body_labels = None if parts is None else np.asarray(parts) == 0
            if config.rigid.use_votes and parts is not None:
                votes = own_votes(top_labels, top_conf, dustbin, config.dustbin_weight)
                voted_labels = body_labels
            yielding = None  # the labels whose points may yield to a strict fit of a body label
            if parts is not None:
                yielding = np.ones(N, bool) if config.rigid.relabel_body else np.asarray(parts) > 0
            mirror, side = mirror_labels(names, body_labels)
            sure_votes = None
            if votes is not None and config.rigid.sure_pairs > 0:
                sure_votes = np.where(top_conf.max(1) >= config.rigid.sure_pairs, votes, -1)
            labels = check_labels(raw.points, off, labels, N, config.rigid, votes, voted_labels, body_labels,
                                  yielding, mirror, side, sure_votes)
        if config.continuity is not None:
            labels = mend_glitches(raw.points, off, labels, np.arange(N), config.continuity, raw.rate)
    markers = labeled_markers(raw.points, off, labels, N)
    real = labels >= 0
    own = top_labels == labels[:, None]
    found = own.any(1) & real
    confidence = np.where(found, top_conf[np.arange(P), own.argmax(1)], np.where(real, 0, dustbin))
    return LabeledTake(markers, labels, confidence.astype(np.float32), tuple(names), raw.rate)
