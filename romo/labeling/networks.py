"""The labeling pipeline's network stage (steps 1-4 of romo.labeling.pipeline), frame
batch by frame batch: per point the Sinkhorn confidences of its part net's labels and
the dustbin, and its features for the tracklets.

1. the aligner's rotation per frame, worked out for the whole take first
   (body_rotations: steady rotations, the turn guard of turns.py);
2. the segmenter's P(body), P(left hand), P(right hand), P(ghost) per point;
3. the body net on the body and ghost points (routed softly: _staged_batch);
4. each hand's frame (the hand aligner, or the body net's wrist and hand-back markers:
   hands.py) and the hand net in it, then the refit passes (hand_refit.py).

network_batches yields them batch by batch (side by side on the cores: workers);
network_confidences gathers a whole take's for evaluation. Steps 1-3 and the hand
frames of step 4 do not depend on the hand net: a BodyStages keeps them from one pass
for the next, which only changes the hand net (the adaptation's later passes).
"""
from __future__ import annotations

import collections
import concurrent.futures
import contextlib
import copy
import dataclasses
import threading

import numpy as np

from romo import kernels
from romo.kernels import centre_frames, repack
from romo.labeling.config import LabelConfig
from romo.labeling.hand_refit import refit_hand_frames
from romo.labeling.hands import (MIRROR, HandRig, fill_missing_frames, fit_hand_frames, rigid_fit, steady_rotations,
                                 to_hand_frame, widened)
from romo.labeling.sides import most_confident_points
from romo.labeling.turns import contested_frames, prefer_reference
from romo.takes import RawTake


def _sinkhorn_rows(scores, dustbin: float, iters: int, counts: np.ndarray) -> np.ndarray:
    """Sinkhorn confidences (C++ kernel) of a padded batch: (sum(counts), L + 1) rows of the
    valid points, last column the dustbin."""
    log_p = kernels.sinkhorn_log(np.ascontiguousarray(scores.numpy()), dustbin, iters, counts)
    return np.exp(log_p[:, :-1][np.arange(log_p.shape[1] - 1)[None] < counts[:, None]])


def _part_confidences(net, pts: np.ndarray, mask: np.ndarray, iters: int):
    """A labeling net on a padded batch: (rows (V, L + 1), features (V, d)) of the valid points in batch order."""
    import torch

    with torch.no_grad():
        f, scores = net.scores(torch.from_numpy(pts), torch.from_numpy(mask))
    counts = mask.sum(1)
    return _sinkhorn_rows(scores, float(net.dustbin.detach()), iters, counts), f.numpy()[mask]


def _hand_frames(body_rows: np.ndarray, body_frame: np.ndarray, body_pts: np.ndarray, n_frames: int,
                 rig: HandRig, side: str, min_confidence: float = 0.2, max_rms: float = 0.03):
    """Hand frames (R, t, fitted) per frame of a batch from the body net's confidences:
    each wrist marker is the body point of its frame with its highest confidence (when at
    least min_confidence). A fit whose weighted RMS residual exceeds max_rms metres (a
    wrong pick) is dropped, and the frame borrows a neighbour's rotation."""
    wrist = most_confident_points(body_rows, body_frame, body_pts, rig.wrist_index[side], n_frames, min_confidence)
    if side == "left":
        wrist = wrist @ MIRROR.T
    return fill_missing_frames(*fit_hand_frames(wrist, rig, max_rms=max_rms))


HAND_RADIUS = 0.17  # metres around a hand's centre that its aligner sees (hand_align_batch's radius)
# A hand aligner leaves out the points it surely need not see: another body marker than
# the hand's wrist markers (P(body) x the body net's confidence) or the other hand's.
SURE_OTHER = 0.5


HAND_CENTRE_RADIUS = 0.14  # metres: the thumb markers lie 10 cm from the fingers' centroid at rest
HAND_CENTRE_STEPS = 3


def _weighted_median(x: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Per row and coordinate, the weighted median of x (B, n, 3) with weights w (B, n) >= 0
    (a row of zero weight gives one of its values, which callers must not use)."""
    out = np.empty((len(x), 3), np.float32)
    half = 0.5 * w.sum(1)
    for axis in range(3):
        order = np.argsort(np.where(w > 0, x[..., axis], np.inf), axis=1)
        cw = np.cumsum(np.take_along_axis(w, order, 1), axis=1)
        pick = np.minimum((cw < half[:, None]).sum(1), x.shape[1] - 1)
        out[:, axis] = np.take_along_axis(x[..., axis], np.take_along_axis(order, pick[:, None], 1), 1)[:, 0]
    return out


def _hand_centres(src: np.ndarray, mask: np.ndarray, weight: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each frame's hand centre (B, 3) from its points src (B, n, 3) weighted by the
    segmenter's P(this hand) (B, n), and whether the frame has any weight (B,).

    The weighted mean of all points would be pulled by every far point the segmenter
    gives a little of this hand (measured: 6 cm off on a training-split take whose
    fingers it segmented well, and the hand aligner then off by a median 70 deg). So the
    centre starts at the weighted median and moves HAND_CENTRE_STEPS times to the
    weighted mean of the points within HAND_CENTRE_RADIUS of it (mean shift), which
    approximates the fingers' centroid the hand aligner and hand net were trained on."""
    w = np.where(mask, weight, 0.0).astype(np.float32)
    has = w.sum(1) > 0
    centre = _weighted_median(src, w)
    for _ in range(HAND_CENTRE_STEPS):
        near = w * (np.linalg.norm(src - centre[:, None], axis=-1) < HAND_CENTRE_RADIUS)
        total = near.sum(1)
        moved = (near[..., None] * src).sum(1) / np.maximum(total, 1e-12)[:, None]
        centre = np.where((total > 0)[:, None], moved, centre).astype(np.float32)
    return centre, has


def _aligned_hand_frames(model, src: np.ndarray, mask: np.ndarray, centre: np.ndarray,
                         has: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The hand aligner's rotation per frame (B, 3, 3) from the valid points (mask (B, n))
    within HAND_RADIUS of the hand centre (B, 3), and the frames it saw any point in (B,)
    (identity elsewhere, and where `has` is False); src: centred frames (B, n, 3),
    mirrored for a left hand."""
    import torch

    from romo.nets.align import rotation

    local = src - centre[:, None]
    keep = mask & has[:, None] & (np.linalg.norm(local, axis=-1) < HAND_RADIUS)
    R = np.broadcast_to(np.eye(3, dtype=np.float32), (len(src), 3, 3)).copy()
    rows = keep.any(1)
    if rows.any():
        hp, hm = repack(local[rows].astype(np.float32), keep[rows])
        with torch.no_grad():
            R[rows] = rotation(model.hand_aligner(torch.from_numpy(hp), torch.from_numpy(hm))).numpy()
    return R, rows


def _padded_from_body(values: np.ndarray, idx: np.ndarray, slot: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """(B, n) per point of the padded batch the value (V_b,) given to the body net's points
    idx (V_b,) among the batch's valid points, 0 (False) for the others and for padding;
    slot (B, n): each valid point's index."""
    flat = np.zeros(int(mask.sum()), values.dtype)
    flat[idx] = values
    return np.where(mask, flat[np.maximum(slot, 0)], flat.dtype.type(0))


WRIST_ROUTE_CONFIDENCE = 0.2  # the body net's confidence on a hand's wrist markers that routes a point to that hand net


def _wrist_routing(keep: np.ndarray, weight: np.ndarray, local: np.ndarray, has: np.ndarray, rows: np.ndarray,
                   idx: np.ndarray, slot: np.ndarray, mask: np.ndarray, wrist: np.ndarray, min_weight: float):
    """The points (B, n) a hand net with wrist labels sees, and their weights (B, n): besides
    `keep` (routed by the segmenter, weights P(hand)), every valid point within
    HAND_RADIUS of the hand's centre (local: in the hand frame about it; has (B,): the
    frame has a centre) to which the body net gives at least WRIST_ROUTE_CONFIDENCE
    summed over this hand's wrist and hand-back markers `wrist` (4,), with a weight of
    at least min_weight: the segmenter's body class would otherwise keep most wrist
    markers from the net that sees them beside the fingers (_mix_hand_part then weighs
    the two nets' answers by these weights). rows (V_b, 54): the body net's confidences
    of the valid points idx (V_b,); slot (B, n) each valid point's index."""
    wristy = _padded_from_body(rows[:, wrist].sum(1), idx, slot, mask)
    near = mask & has[:, None] & (np.linalg.norm(local, axis=-1) < HAND_RADIUS) & (wristy >= WRIST_ROUTE_CONFIDENCE)
    return keep | near, np.where(near, np.maximum(weight, min_weight), weight).astype(np.float32)


def _sure_other(rows: np.ndarray, idx: np.ndarray, weight: np.ndarray, wrist: np.ndarray, slot: np.ndarray,
                mask: np.ndarray) -> np.ndarray:
    """(B, n) the points the body net surely labels as a body marker other than a hand's
    wrist markers: P(body) x its best other label's confidence >= SURE_OTHER.
    rows (V_b, 54): the body net's confidences of the valid points idx (V_b,) with
    segmentation weights weight (V_b,); slot (B, n) each valid point's index."""
    other = np.ones(rows.shape[1] - 1, bool)
    other[wrist] = False
    return _padded_from_body(weight * rows[:, :-1][:, other].max(1) >= SURE_OTHER, idx, slot, mask)


def _strided_frames(seen: np.ndarray, step: int) -> tuple[np.ndarray, np.ndarray]:
    """For consecutive frames (B,) (seen: which have points) cut into blocks of `step`
    frames (the last may be shorter): the frame picked in each block (n_blocks,), the
    seen one nearest the block's middle (the earlier on a tie; any frame where none is
    seen), and each frame's block (B,)."""
    B = len(seen)
    block = np.arange(B) // step
    start = block * step
    middle = start + (np.minimum(step, B - start) - 1) // 2
    cost = np.abs(np.arange(B) - middle) + step * ~np.asarray(seen, bool)  # an unseen frame loses to any seen one
    order = np.lexsort((cost, block))  # stable: ties stay in frame order
    first = np.r_[True, block[order][1:] != block[order][:-1]]
    return order[first], block


def _aligner_rotations(model, pts: np.ndarray, mask: np.ndarray, config: LabelConfig, rate: float) -> np.ndarray:
    """(B, 3, 3) the aligner's root rotations of centred frames (B, n, 3), projected onto
    SO(3), with their gross errors replaced from the neighbouring frames of the batch
    (steady_rotations, config.body_steady_s at `rate` Hz). With config.body_align_step_s
    the aligner runs on one frame per block of frames (_strided_frames) and the block's
    frames share its rotation; the steady window is then counted in blocks."""
    import torch

    from romo.nets.align import rotation

    step = max(1, int(round(config.body_align_step_s * rate)))
    picks, block = _strided_frames(mask.any(1), step) if step > 1 else (slice(None), None)
    with torch.no_grad():
        R = rotation(model.aligner(torch.from_numpy(pts[picks]), torch.from_numpy(mask[picks]))).numpy()
    R = steady_rotations(R, mask[picks].any(1), int(round(config.body_steady_s * rate / step)), config.body_steady_deg)
    return R if block is None else R[block]


def _turned(pts: np.ndarray, mask: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Centred frames (B, n, 3) in the root frames of rotations R (B, 3, 3): R^T x."""
    return np.ascontiguousarray(np.einsum("bji,bnj->bni", R, pts).astype(np.float32) * mask[..., None])


def _aligned(model, pts: np.ndarray, mask: np.ndarray, config: LabelConfig, rate: float,
             rotations: np.ndarray | None = None) -> np.ndarray:
    """Centred frames (B, n, 3) turned by the inverse of the batch's root rotations
    (B, 3, 3) (body_rotations; None: the aligner's on this batch alone,
    _aligner_rotations); unchanged when the model has no aligner."""
    if model.aligner is None:
        return pts
    if rotations is None:
        rotations = _aligner_rotations(model, pts, mask, config, rate)
    return _turned(pts, mask, rotations)


def _frames_of(raw: RawTake, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Frames (F,) ascending of a take, padded and each centred on its mean: points
    (F, n, 3) and mask (F, n)."""
    off = raw.offsets
    if len(frames) and frames[-1] - frames[0] == len(frames) - 1:  # a run of frames: one slice
        a = off[frames[0]]
        points, local = raw.points[a:off[frames[-1] + 1]], off[frames[0]:frames[-1] + 2] - a
    else:
        points = raw.points[np.concatenate([np.arange(off[f], off[f + 1]) for f in frames])]
        local = np.r_[0, np.cumsum(off[frames + 1] - off[frames])].astype(np.int64)
    pts, counts = kernels.pad_ragged(points, local)
    mask = np.arange(pts.shape[1])[None] < counts[:, None]
    return centre_frames(pts, mask)[0], mask


def _frame_and_slot(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For a padded batch's mask (B, n): the frame of each valid point (V,), in batch
    order, and each valid point's index among the V (B, n) (-1 before the first)."""
    frame = np.broadcast_to(np.arange(len(mask))[:, None], mask.shape)[mask]
    return frame, np.cumsum(mask.ravel()).reshape(mask.shape) - 1


def _body_certainty(model, pts: np.ndarray, mask: np.ndarray, R: np.ndarray, config: LabelConfig) -> np.ndarray:
    """(B,) per centred frame (B, n, 3), the body net's summed certainty in the root frames
    of R (B, 3, 3): over the points routed to it, routing weight x its largest label
    confidence (the dustbin left out)."""
    B = len(pts)
    frame, slot = _frame_and_slot(mask)
    _, (rows, idx, w, _) = _segment_and_body(model, _turned(pts, mask, R), mask, slot, config)
    return np.bincount(frame[idx], w * rows[:, :-1].max(1), B) if len(idx) else np.zeros(B)


def _batch_rotations(model, raw: RawTake, config: LabelConfig, t0: int) -> np.ndarray:
    """(B, 3, 3) the aligner's rotations of the batch of frames from t0 (identity for a
    batch without points)."""
    frames = np.arange(t0, min(raw.n_frames, t0 + config.batch_frames))
    if raw.offsets[frames[-1] + 1] == raw.offsets[t0]:
        return np.tile(np.eye(3, dtype=np.float32), (len(frames), 1, 1))
    pts, mask = _frames_of(raw, frames)
    return _aligner_rotations(model, pts, mask, config, raw.rate)


def _certainty_gain(model, raw: RawTake, config: LabelConfig, frames: np.ndarray, own: np.ndarray,
                    reference: np.ndarray) -> np.ndarray:
    """(F,) the body net's certainty (_body_certainty) in frames (F,) under the rotations
    reference (F, 3, 3) minus that under own (F, 3, 3)."""
    pts, mask = _frames_of(raw, frames)
    return _body_certainty(model, pts, mask, reference, config) - _body_certainty(model, pts, mask, own, config)


def body_rotations(model, raw: RawTake, config: LabelConfig, run=map) -> np.ndarray | None:
    """(T, 3, 3) float32 the root rotation of every frame that the body's stages use (None
    for a model without an aligner or without stages). run: how the batches' work is
    mapped (map; network_batches passes its thread pool's).

    First the aligner's, batch by batch as the batches run (_aligner_rotations); then,
    with config.turn_guard, each frame that the guard contests (turns.contested_frames)
    keeps whichever of its own rotation and its reference the body net is surer under
    (_body_certainty, over the contested frames near it: turns.prefer_reference; its
    own on a tie). The contested frames go through the segmenter and the body net twice
    more, config.batch_frames at a time. A batch without points gets the identity."""
    if model.aligner is None or not model.staged:
        return None
    starts = range(0, raw.n_frames, config.batch_frames)
    R = np.concatenate([np.zeros((0, 3, 3), np.float32),
                        *run(lambda t0: _batch_rotations(model, raw, config, t0), starts)])
    if config.turn_guard is None:
        return R
    contested, reference, windows = contested_frames(R, np.diff(raw.offsets) > 0, config.turn_guard, raw.rate)
    parts = [slice(k, k + config.batch_frames) for k in range(0, len(contested), config.batch_frames)]
    gains = run(lambda part: _certainty_gain(model, raw, config, contested[part], R[contested[part]], reference[part]), parts)
    gain = np.concatenate([np.zeros(0), *gains])
    take = prefer_reference(contested, gain, config.turn_guard.smooth_frames(raw.rate), windows)
    R[contested[take]] = reference[take]
    return R


def _segment_and_body(model, aligned: np.ndarray, mask: np.ndarray, slot: np.ndarray, config: LabelConfig):
    """Segmentation weights {"body", "left", "right", "ghost"} (B, n) and the body net's run
    on the points routed to it: (rows (V_b, 54), slots (V_b,) among the batch's valid
    points, weights (V_b,), features (V_b, d)). slot (B, n): each valid point's index
    among them.

    A body net trained on whole clouds (model.body_sees_fingers) gets every point, and
    its confidences stand alone (weights 1); the segmenter's weights then only split the
    body dustbin between ghosts and hands (_body_routed_weights). Otherwise the body net
    gets the points whose P(body) + P(ghost) ("body") is over config.route_threshold,
    weighted by it."""
    import torch

    with torch.no_grad():
        prob = torch.softmax(model.segmenter(torch.from_numpy(aligned), torch.from_numpy(mask)), -1).numpy()
    weight = {"body": prob[..., 0] + prob[..., 3], "left": prob[..., 1], "right": prob[..., 2], "ghost": prob[..., 3]}
    if model.body_sees_fingers:
        keep, bweight = mask, np.ones(mask.shape, np.float32)
    else:
        keep, bweight = mask & (weight["body"] > config.route_threshold), weight["body"]
    bp, bm, bslot, bw = repack(aligned, keep, slot, bweight, fill=(0, -1, 0))
    rows, f = _part_confidences(model.body, bp, bm, config.sinkhorn_iters)
    return weight, (rows, bslot[bm], bw[bm], f)


def _body_routed_weights(weight: dict, rows: np.ndarray, idx: np.ndarray, slot: np.ndarray, mask: np.ndarray) -> dict:
    """Weights {"left", "right", "ghost"} (B, n) when the body net saw every point: its
    dustbin confidence ("no body marker") shared out in the segmenter's proportions of
    left hand, right hand and ghost. rows (V, 54): the body net's confidences of the
    valid points idx (V,); slot (B, n) each valid point's index."""
    not_body = _padded_from_body(rows[:, -1], idx, slot, mask)
    rest = weight["left"] + weight["right"] + weight["ghost"]
    share = not_body / np.maximum(rest, 1e-30)
    return {k: share * weight[k] for k in ("left", "right", "ghost")}


def _root_fit(model, rows: np.ndarray, slots: np.ndarray, frame: np.ndarray, aligned_flat: np.ndarray, n_frames: int,
              config: LabelConfig):
    """The residual root rotation per frame (B, 3, 3) and where it was fitted (B,): the
    waist markers (80 % on the pelvis) the body net is sure of (at least
    config.refine_min_confidence; the most confident point per marker) fitted rigidly
    to their rest positions. Identity where fewer than 3 are found or the fit's RMS
    exceeds 3 cm. rows: the body net's confidences of the points at `slots` among the
    batch's valid points (frame, aligned_flat: per valid point)."""
    found = most_confident_points(rows, frame[slots], aligned_flat[slots], model.waist_index, n_frames,
                                  config.refine_min_confidence)
    R, _, ok = rigid_fit(found, model.waist_rest, np.ones(len(model.waist_index)), 3, 0.03)
    return R, ok


def _staged_batch(model, pts: np.ndarray, mask: np.ndarray, config: LabelConfig, rate: float,
                  rotations: np.ndarray | None = None, hand_clouds=None, first_frame: int = 0, first_point: int = 0,
                  body_stages: BodyStages | None = None):
    """RoMo's stages on one padded batch of centred frames: align, segment, body net, hand
    frames (_body_stage), hand net. Returns per valid point (in batch order) the
    confidences over the 73 labels + dustbin and the features [body | left hand | right
    hand]. rate: frames per second (the steady rotations' windows, see
    hands.steady_rotations). body_stages: where the batch's body stage is taken from
    when an earlier pass kept it there, and kept when there is room (BodyStages).

    Routing is soft: a point goes to every part net whose segmentation probability is
    over config.route_threshold, and its confidences are the mixture
    P(label) = sum over parts of P(part) P(label | part). The body net's dustbin stands
    for ghosts (it is trained with them); a hand net's dustbin only says "not a label of
    this hand", so its share goes back to the body net's answer (_mix_hand_part). A hand
    net with wrist labels also sees the points the body net takes for its hand's wrist
    and hand-back markers (_wrist_routing, config.hand_wrist_weight). With a hand
    aligner and config.hand_refit, the hand net labels each hand a second time in
    frames fitted to the wrist and hand-back markers the first pass found, and per frame
    each hand keeps the pass it is surer under (_refitted_hands).
    Points on the wrist and the back of the hand, where body and hand meet, are thus
    labeled by both nets rather than lost to one. rotations: (B, 3, 3) the batch's root
    rotations (body_rotations); None: the aligner's on this batch (_aligned).
    """
    stage = None if body_stages is None else body_stages.batch(first_frame)
    if stage is None:
        stage = _body_stage(model, pts, mask, config, rate, rotations)
        if body_stages is not None:
            body_stages.keep(first_frame, len(pts), stage)
    n_finger = len(model.rig.finger_index["right"])
    conf, feats, hands = stage.mixture(n_finger), stage.features(model.hand.width), stage.hands  # new arrays: the stage is kept
    if hand_clouds is not None:
        ids = np.full(hands.mask.shape, -1, np.int64)
        ids[hands.mask] = first_point + hands.slots
        hand_clouds.add(first_frame + np.tile(np.arange(hands.B), 2), hands.points, hands.mask, ids,
                        np.repeat([0, 1], hands.B))
    if hands.mask.any():
        rows, f = _part_confidences(model.hand, hands.points, hands.mask, config.sinkhorn_iters)
        if config.hand_refit is not None and stage.about_centres:
            rows, f = _refitted_hands(model, conf, stage.body_rows, hands, rows, f, stage.about_centres, stage.mask,
                                      stage.frame, config, rate)
        _mix_hands(model, conf, feats, stage.body_rows, hands, rows, f, model.body.width)
    total = conf.sum(1, keepdims=True)
    return conf / np.maximum(total, 1e-12), feats


@dataclasses.dataclass(frozen=True)
class _BodyStage:
    """One batch's work before the hand net (_body_stage), the same for every hand net,
    for its V valid points: body_conf (V, 54) the mixture's 53 body columns and dustbin
    before the hands' answers (its finger columns are zero until then), body_feats
    (V, d_body) the body net's features, body_rows (V, 54) the body net's own
    confidences, the hand net's clouds (_HandBatch), about_centres (per side (about, R,
    keep), as _refitted_hands takes them; empty without a hand aligner), the batch's
    mask (B, n) and frame (V,) of each valid point."""

    body_conf: np.ndarray
    body_feats: np.ndarray
    body_rows: np.ndarray
    hands: _HandBatch
    about_centres: list
    mask: np.ndarray
    frame: np.ndarray

    def mixture(self, n_finger: int) -> np.ndarray:
        """(V, 53 + 2 n_finger + 1) a new copy of the mixture before the hands' answers."""
        conf = np.zeros((len(self.body_conf), self.body_conf.shape[1] + 2 * n_finger), np.float32)
        conf[:, :self.body_conf.shape[1] - 1] = self.body_conf[:, :-1]
        conf[:, -1] = self.body_conf[:, -1]
        return conf

    def features(self, d_hand: int) -> np.ndarray:
        """(V, d_body + 2 d_hand) a new copy of the features, the hands' columns zero."""
        feats = np.zeros((len(self.body_feats), self.body_feats.shape[1] + 2 * d_hand), np.float32)
        feats[:, :self.body_feats.shape[1]] = self.body_feats
        return feats


def _body_stage(model, pts: np.ndarray, mask: np.ndarray, config: LabelConfig, rate: float,
                rotations: np.ndarray | None = None) -> _BodyStage:
    """_staged_batch's stages up to the hand net: align, segment, body net, hand frames."""
    B = len(pts)
    aligned = _aligned(model, pts, mask, config, rate, rotations)
    frame, slot = _frame_and_slot(mask)
    weight, body_run = _segment_and_body(model, aligned, mask, slot, config)
    if config.refine_alignment:
        R, ok = _root_fit(model, body_run[0], body_run[1], frame, aligned[mask], B, config)
        aligned = _turned(aligned, mask, R)
        if ok.any():
            weight, body_run = _segment_and_body(model, aligned, mask, slot, config)
    V = int(mask.sum())
    rig = model.rig
    n_body = 53
    # Only the body's columns: the finger columns and hand features stay zero until the
    # hand net's answers (_BodyStage.mixture), and a BodyStages holds these for thousands of frames.
    body_conf = np.zeros((V, n_body + 1), np.float32)
    body_feats = np.zeros((V, model.body.width), np.float32)
    tau = config.route_threshold

    rows, idx, w, f = body_run
    w = w[:, None]
    body_conf[idx, :n_body] = w * rows[:, :-1]
    if model.body_sees_fingers:  # the body dustbin is ghosts and hands: only the ghosts' share stays a ghost's
        weight.update(_body_routed_weights(weight, rows, idx, slot, mask))
        body_conf[:, -1] = weight["ghost"][mask]  # every valid point, in batch order
    else:
        body_conf[idx, -1] = w[:, 0] * rows[:, -1]
    body_feats[idx] = f
    raw_flat = pts[mask]
    body_rows = np.zeros((V, n_body + 1), np.float32)  # the body net's own confidences, by slot
    body_rows[idx] = rows

    hand_in, hand_mask, hand_slot, hand_weight = [], [], [], []
    about_centres = []  # with a hand aligner, per side: the points about the hand's centre, its rotation, those kept
    hand_frame = model.hand_frame
    for side in ("left", "right"):
        keep = mask & (weight[side] > tau)
        if hand_frame == "own":  # the hand aligner's rotation, about the hand's own centre
            src = pts @ MIRROR.T if side == "left" else pts
            centre, has = _hand_centres(src, keep, weight[side])
            other_hand = weight["right" if side == "left" else "left"] >= SURE_OTHER
            clutter = _sure_other(rows, idx, w[:, 0], rig.wrist_index[side], slot, mask) | other_hand
            R, seen = _aligned_hand_frames(model, src, mask & ~clutter, centre, has)
            if config.hand_drop_sure_other:
                keep = keep & ~clutter
            R = steady_rotations(R, seen, int(round(config.hand_steady_s * rate)), config.hand_steady_deg)
            about = (src - centre[:, None]).astype(np.float32)
            src = np.einsum("bji,bnj->bni", R, about).astype(np.float32)
            hand_weight_side = weight[side]
            if model.hand_wrist_labels and config.hand_wrist_weight > 0:
                keep, hand_weight_side = _wrist_routing(keep, hand_weight_side, src, has, rows, idx, slot, mask,
                                                        rig.wrist_index[side], config.hand_wrist_weight)
            about_centres.append((about, R, keep))
            hp, hm, hs, hw = repack(src, keep, slot, hand_weight_side, fill=(0, -1, 0))
            hand_in.append(hp)
        else:
            if hand_frame == "body":  # the hand net was trained on aligned clouds centred on themselves
                R, t = np.broadcast_to(np.eye(3, dtype=np.float32), (B, 3, 3)), np.full((B, 3), np.nan, np.float32)
                base = aligned
            else:
                R, t, _ = _hand_frames(rows, frame[idx], raw_flat[idx], B, rig, side, config.hand_min_confidence,
                                       config.hand_max_rms)
                base = pts
            src = base @ MIRROR.T if side == "left" else base
            hp, hm, hs, hw = repack(src, keep, slot, weight[side], fill=(0, -1, 0))
            hand_in.append(to_hand_frame(hp, hm, R, t, rig))
        hand_mask.append(hm)
        hand_slot.append(hs)
        hand_weight.append(hw)
    hands = _HandBatch(hand_in, hand_mask, hand_slot, hand_weight, B)
    return _BodyStage(body_conf, body_feats, body_rows, hands, about_centres, mask, frame)


class _HandBatch:
    """Both hands' clouds for one hand-net call (left, then right): points (2B, n, 3),
    mask, slot (each point's index among the batch's valid points) and weight
    (P(this hand)), padded to one width; side (H,) 0 / 1 and slot (H,) of its H points."""

    def __init__(self, points, masks, slots, weights, B: int):
        n = max(h.shape[1] for h in points)
        self.points = np.concatenate([widened(h, n) for h in points]).astype(np.float32)
        self.mask = np.concatenate([widened(h, n, False) for h in masks])
        self.slots = np.concatenate([widened(h, n, -1) for h in slots])[self.mask]
        self.weights = np.concatenate([widened(h, n) for h in weights])[self.mask]
        self.side = np.repeat([0, 1], B)[:, None].repeat(n, 1)[self.mask]
        self.B = B

    def with_points(self, points_per_side):
        """The same clouds (same points, masks and weights) at other positions: (B, n_k, 3) per side."""
        out = copy.copy(self)
        n = self.points.shape[1]
        out.points = np.concatenate([widened(p, n) for p in points_per_side]).astype(np.float32)
        return out


def _mix_hands(model, conf, feats, body_rows, hands: _HandBatch, rows, f, d_body: int) -> None:
    """Adds both hands' answers (the hand net's rows (H, F + 1 or F + 5) and features (H, d)
    for the H points of `hands`) to the mixture conf (V, L + 1), in place, and their
    features to feats (V, d_body + 2 d) after the body's d_body columns (None: not kept)."""
    rig = model.rig
    n_body, n_finger = 53, len(rig.finger_index["right"])
    for k in (0, 1):
        sel = hands.side == k
        first = n_body + k * n_finger
        _mix_hand_part(conf, hands.slots[sel], hands.weights[sel], rows[sel],
                       body_rows if not model.body_sees_fingers else None, first, n_finger,
                       rig.wrist_index[("left", "right")[k]] if model.hand_wrist_labels else None)
        if feats is not None:
            d = f.shape[1]
            feats[hands.slots[sel], d_body + k * d:d_body + (k + 1) * d] = f[sel]


def _hand_certainty(hands: _HandBatch, rows: np.ndarray, frame: np.ndarray, n_finger: int) -> np.ndarray:
    """(2, B) per hand and frame the hand net's certainty: over the hand's points, the sum
    of P(this hand) x its best finger confidence (rows (H, F + 1 or F + 5) of the H points
    of `hands`). frame: (V,) each valid point's frame."""
    best = hands.weights * rows[:, :n_finger].max(1)
    at = frame[hands.slots]
    return np.stack([np.bincount(at[hands.side == k], best[hands.side == k], minlength=hands.B) for k in (0, 1)])


def _refitted_hands(model, conf, body_rows, hands: _HandBatch, rows, f, about_centres, mask, frame,
                    config: LabelConfig, rate: float):
    """The hand net's rows and features (H, .) after more passes in hand frames fitted to
    the wrist and hand-back markers the answers so far (first: rows, f) find (hand_refit.py,
    HandRefit.passes): per hand and frame, those of the pass whose certainty
    (_hand_certainty) is higher, pass against pass. conf: the
    mixture (V, L + 1) before the hands' answers; about_centres: per side, the batch's
    points about the hand's centre (B, n, 3) (mirrored for the left hand), the hand
    aligner's rotation (B, 3, 3) and the points kept for the hand net (B, n); mask (B, n)
    the batch's valid points, frame (V,) the frame of each.

    A hand whose frame in a pass is the one of the pass before (most of them from the
    second pass on: the markers found are the same) would get the same answer again, so
    the net runs only on the hands whose frame moved, and the passes stop when none did."""
    rig = model.rig
    n_finger = len(rig.finger_index["right"])
    sure = _hand_certainty(hands, rows, frame, n_finger)  # of the answers kept so far
    cloud = np.nonzero(hands.mask)[0]  # (H,) each point's cloud among the 2B (left hands, then right)
    before = [R for _, R, _ in about_centres]  # per side, the hand frames of the last pass
    for _ in range(config.hand_refit.passes):
        mixed = conf.copy()
        _mix_hands(model, mixed, None, body_rows, hands, rows, f, 0)
        mixed /= np.maximum(mixed.sum(1, keepdims=True), 1e-12)
        moved = []
        for k, (side, (about, R, _)) in enumerate(zip(("left", "right"), about_centres)):
            found = most_confident_points(mixed, frame, about[mask], rig.wrist_index[side], len(about),
                                          config.hand_refit.min_confidence)
            R, _ = refit_hand_frames(found, R, rig, config.hand_refit, rate, config.hand_steady_s,
                                     config.hand_steady_deg)
            moved.append(np.any(R != before[k], axis=(1, 2)))
            before[k] = R
        moved = np.concatenate(moved)  # (2B,)
        redo = moved[cloud]
        if not redo.any():
            break
        again = hands.with_points([repack(np.einsum("bji,bnj->bni", R, about).astype(np.float32), keep)[0]
                                   for R, (about, _, keep) in zip(before, about_centres)])
        width = int(again.mask[moved].sum(1).max())  # the clouds are packed to the front
        new_rows, new_f = _part_confidences(model.hand, again.points[moved, :width], again.mask[moved, :width],
                                            config.sinkhorn_iters)
        rows2, f2 = rows.copy(), f.copy()
        rows2[redo], f2[redo] = new_rows, new_f
        sure2 = _hand_certainty(hands, rows2, frame, n_finger)
        back = (sure > sure2)[hands.side, frame[hands.slots]][:, None]
        rows, f = np.where(back, rows, rows2), np.where(back, f, f2)
        sure = np.maximum(sure, sure2)
    return rows, f


def _mix_hand_part(conf: np.ndarray, idx: np.ndarray, weight: np.ndarray, hand_rows: np.ndarray,
                   body_rows: np.ndarray | None, first: int, n_finger: int, wrist_columns=None) -> None:
    """Adds one hand's share to the mixture conf (V, L + 1), in place: the points idx (H,)
    with P(this hand) weight (H,) and the hand net's confidences hand_rows (H, F + 1),
    or (H, F + 5) with its wrist labels, give weight x P(finger) to the F = n_finger
    finger columns from `first` (and weight x P(wrist marker) to the body columns
    wrist_columns (4,), the hand's IWR, OWR, IHAND, OHAND). The hand net's dustbin says
    "not a label of this hand", so its share weight x P(dustbin) goes back to the body
    part, spread as the body net's own confidences body_rows (V, 54) (labels and its
    ghost dustbin; zero for a point the body net did not see).
    body_rows None: the share is dropped (a body net that saw every point already
    weighs its own labels alone)."""
    F = n_finger
    conf[idx, first:first + F] = weight[:, None] * hand_rows[:, :F]
    if wrist_columns is not None:
        conf[idx[:, None], np.asarray(wrist_columns)[None, :]] += weight[:, None] * hand_rows[:, F:F + len(wrist_columns)]
    if body_rows is not None:
        back = (weight * hand_rows[:, -1])[:, None] * body_rows[idx]
        conf[idx, :body_rows.shape[1] - 1] += back[:, :-1]
        conf[idx, -1] += back[:, -1]


def _whole_batch(model, pts: np.ndarray, mask: np.ndarray, config: LabelConfig, rate: float):
    """One whole-cloud labeling net (optionally aligned first) on a padded batch."""
    return _part_confidences(model.whole, _aligned(model, pts, mask, config, rate), mask, config.sinkhorn_iters)


class BodyStages:
    """What a pass of a staged model's network stage would work out again in a later pass
    with another hand net (the adaptation's, adaptation.py): the take's root rotations
    (body_rotations, (T, 3, 3)) and, for at most max_frames frames, each batch's stage
    before the hand net (_body_stage: the aligned frames' segmentation, the body net, the
    hand frames), about 59 KB a frame at 80 points. network_batches keeps them in the
    first pass and takes them in each pass after it, which then runs the hand net alone on those
    batches and the whole network stage on the rest; the answers are the same either way.

    Good for one take, one config and the body stages of one model: a pass with a model
    whose aligner, segmenter, body net, hand aligner or configs are other objects, or on
    another take or config, raises a ValueError (the hand net and config.hand_adaptation
    may differ). Safe to fill from network_batches' threads."""

    def __init__(self, max_frames: int):
        if not isinstance(max_frames, (int, np.integer)) or isinstance(max_frames, bool) or max_frames < 0:
            raise ValueError(f"BodyStages: max_frames expected an int >= 0, got {max_frames!r}")
        self.max_frames = int(max_frames)
        self.rotations = None
        self._batches = {}
        self._frames = 0
        self._owner = None
        self._lock = threading.Lock()

    def __len__(self) -> int:
        """The frames whose batches are kept."""
        return self._frames

    def claim(self, model, raw: RawTake, config: LabelConfig) -> None:
        """Ties the stages to this take, config and model's body stages (the first call), or
        checks that a later pass has the same (ValueError if not)."""
        objects = (raw, model.aligner, model.segmenter, model.body, model.hand_aligner, model.configs)
        settings = dataclasses.replace(config, hand_adaptation=None, workers=None)
        with self._lock:
            if self._owner is None:
                self._owner = objects, settings
                return
        kept_objects, kept_settings = self._owner
        if not (all(a is b for a, b in zip(objects, kept_objects)) and settings == kept_settings):
            raise ValueError("BodyStages: kept for another take, config or model's body stages; a later pass "
                             "may change the hand net and config.hand_adaptation only")

    def batch(self, t0: int) -> _BodyStage | None:
        """The kept stage of the batch of frames from t0, or None."""
        return self._batches.get(t0)

    def keep(self, t0: int, n_frames: int, stage: _BodyStage) -> None:
        """Keeps the stage of the batch of n_frames frames from t0 if that stays within max_frames."""
        with self._lock:
            if t0 not in self._batches and self._frames + n_frames <= self.max_frames:
                self._batches[t0] = stage
                self._frames += n_frames


def network_batches(model, raw: RawTake, config: LabelConfig, hand_clouds=None,
                    body_stages: BodyStages | None = None):
    """Yields, in order, for each batch of config.batch_frames frames [t0, t1), (t0, t1,
    confidences (V, L + 1) (last column: dustbin), features (V, d)) of its V points;
    every frame is centred on its mean first.

    With W = config.workers (None: torch.get_num_threads()) over 1, W threads each run
    a whole batch with single-threaded operations, at most W + 1 batches ahead of the
    consumer (memory stays bounded): the networks' operations on ~80 points are too
    small to keep two threads busy, whole batches side by side are not. torch's thread
    count (process-wide) is 1 from the first batch until the generator is exhausted or
    closed (contextlib.closing, as label_take does), then restored; takes labeled at
    once from several threads restore it when the last one ends.

    The root rotations of the whole take come first (body_rotations, batch by batch on the
    same threads): the turn guard compares frames on both sides of the aligner's jumps,
    which may lie in different batches. They take (T, 3, 3) floats; nothing else is held
    for the take but what hand_clouds (an adaptation.HandClouds, or None) keeps of the
    hand net's clouds (a staged model's; bounded by its max_frames) and what body_stages
    (a BodyStages, or None; bounded by its max_frames) keeps for the next pass: a staged
    model's batches found there run the hand net alone."""
    if body_stages is not None and model.staged:
        body_stages.claim(model, raw, config)
    else:
        body_stages = None
    workers = _user_torch_threads() if config.workers is None else config.workers
    starts = range(0, raw.n_frames, config.batch_frames)
    if workers <= 1 or len(starts) <= 1:
        rotations = _take_rotations(model, raw, config, map, body_stages)
        for t0 in starts:
            yield _network_batch(model, raw, config, t0, rotations, hand_clouds, body_stages)
        return
    pool = concurrent.futures.ThreadPoolExecutor(workers, initializer=kernels.set_num_threads, initargs=(1,))
    pending = collections.deque()
    try:
        with _single_threaded_torch():
            rotations = _take_rotations(model, raw, config, pool.map, body_stages)
            for t0 in starts:
                pending.append(pool.submit(_network_batch, model, raw, config, t0, rotations, hand_clouds,
                                           body_stages))
                if len(pending) > workers:
                    yield pending.popleft().result()
            while pending:
                yield pending.popleft().result()
    finally:
        for future in pending:  # the consumer stopped early or a batch failed
            future.cancel()
        pool.shutdown(wait=True)


def _take_rotations(model, raw: RawTake, config: LabelConfig, run, body_stages: BodyStages | None):
    """body_rotations, taken from body_stages when an earlier pass kept them there."""
    if body_stages is None:
        return body_rotations(model, raw, config, run)
    if body_stages.rotations is None:
        body_stages.rotations = body_rotations(model, raw, config, run)
    return body_stages.rotations


# torch's thread count is process-wide: takes labeled at once from several threads share
# one single-threaded stretch, which the first to start opens and the last to end closes.
_TORCH_THREADS_LOCK = threading.Lock()
_torch_threads_users = 0
_torch_threads_before = 1


def _user_torch_threads() -> int:
    """torch's thread count as the user set it (not the 1 of a labeling under way)."""
    import torch

    with _TORCH_THREADS_LOCK:
        return _torch_threads_before if _torch_threads_users else torch.get_num_threads()


@contextlib.contextmanager
def _single_threaded_torch():
    """torch single-threaded inside; the user's thread count back when the last user leaves."""
    global _torch_threads_users, _torch_threads_before
    import torch

    with _TORCH_THREADS_LOCK:
        if _torch_threads_users == 0:
            _torch_threads_before = torch.get_num_threads()
            torch.set_num_threads(1)
        _torch_threads_users += 1
    try:
        yield
    finally:
        with _TORCH_THREADS_LOCK:
            _torch_threads_users -= 1
            if _torch_threads_users == 0:
                torch.set_num_threads(_torch_threads_before)


def _network_batch(model, raw: RawTake, config: LabelConfig, t0: int, rotations: np.ndarray | None = None,
                   hand_clouds=None, body_stages: BodyStages | None = None):
    """(t0, t1, confidences, features) of the batch of frames from t0 (network_batches);
    rotations: (T, 3, 3) the take's root rotations (body_rotations) or None; hand_clouds
    and body_stages: as in _staged_batch."""
    t1 = min(raw.n_frames, t0 + config.batch_frames)
    if raw.offsets[t1] == raw.offsets[t0]:
        return t0, t1, np.zeros((0, len(model.marker_names) + 1), np.float32), None
    pts, mask = _frames_of(raw, np.arange(t0, t1))
    if model.staged:
        c, f = _staged_batch(model, pts, mask, config, raw.rate, None if rotations is None else rotations[t0:t1],
                             hand_clouds, t0, int(raw.offsets[t0]), body_stages)
    else:
        c, f = _whole_batch(model, pts, mask, config, raw.rate)
    return t0, t1, c, f


def network_confidences(model, raw: RawTake, config: LabelConfig, hand_clouds=None,
                        body_stages: BodyStages | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Per-point confidences (P, L + 1) (last column: dustbin) and features (P, d) of a whole
    take (for evaluation: label_take itself never holds them for more than a batch);
    hand_clouds and body_stages: as in network_batches."""
    P = len(raw.points)
    conf = np.zeros((P, len(model.marker_names) + 1), np.float32)
    feats = None
    with contextlib.closing(network_batches(model, raw, config, hand_clouds, body_stages)) as batches:
        for t0, t1, c, f in batches:
            a, b = raw.offsets[t0], raw.offsets[t1]
            conf[a:b] = c
            if f is not None:
                feats = np.zeros((P, f.shape[1]), np.float32) if feats is None else feats
                feats[a:b] = f
    return conf, (np.zeros((P, 1), np.float32) if feats is None else feats)
