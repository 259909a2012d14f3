"""Padded training batches from synthetic takes (frames drawn at random).

A batch holds, per frame, the raw cloud centred on its mean, the true root
rotation (the alignment target), the part of each point (0 body, 1 left hand,
2 right hand, 3 ghost) and its marker label (-1 ghost).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from romo.kernels import centre_frames, pad_ragged, repack
from romo.synth.takes import SynthTake


@dataclass(frozen=True, eq=False)
class FrameBatch:
    """points (B, n, 3) float32 centred metres; mask (B, n) bool; parts (B, n) int64 (3 = ghost);
    labels (B, n) int64 (-1 ghost); root_rot (B, 3, 3) float32; centre (B, 3) the removed mean."""

    points: np.ndarray
    mask: np.ndarray
    parts: np.ndarray
    labels: np.ndarray
    root_rot: np.ndarray
    centre: np.ndarray


def sample_frames(take: SynthTake, layout_parts: np.ndarray, n_frames: int, rng: np.random.Generator) -> FrameBatch:
    """n_frames random frames of a take as a padded batch (layout_parts: (N,) part id of each marker)."""
    if take.n_frames == 0:
        raise ValueError("sample_frames: the take has no frames")
    frames = rng.integers(0, take.n_frames, n_frames)
    starts, ends = take.offsets[frames], take.offsets[frames + 1]
    idx = np.concatenate([np.arange(s, e) for s, e in zip(starts, ends)])
    offsets = np.r_[0, np.cumsum(ends - starts)]
    pts, counts = pad_ragged(take.points[idx], offsets)
    labels, _ = pad_ragged(take.labels[idx].astype(np.int64), offsets, fill=-1)
    parts = np.where(labels >= 0, np.asarray(layout_parts)[np.maximum(labels, 0)], 3).astype(np.int64)
    mask = np.arange(pts.shape[1])[None] < counts[:, None]
    pts, centre = centre_frames(pts, mask)
    # The root's global rotation is its local one (it has no parent).
    return FrameBatch(pts, mask, parts, labels, take.local_rot[frames, 0].astype(np.float32), centre.astype(np.float32))


def small_rotations(n: int, std_deg: float, rng: np.random.Generator) -> np.ndarray:
    """(n, 3, 3) float32 rotations about random axes by normal angles of std std_deg."""
    from romo.synth.rotations import axis_angle_to_matrix

    axis = rng.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    return axis_angle_to_matrix(axis * np.deg2rad(rng.normal(0, std_deg, (n, 1)))).astype(np.float32)


def aligned_points(fb: FrameBatch, noise_deg: float, rng: np.random.Generator) -> np.ndarray:
    """The centred clouds turned by the inverse true root rotation, then by a small error
    of std noise_deg (what an imperfect alignment net leaves): (B, n, 3) float32."""
    R = fb.root_rot @ small_rotations(len(fb.root_rot), noise_deg, rng)
    return np.einsum("bji,bnj->bni", R, fb.points).astype(np.float32)


def body_batch(fb: FrameBatch, rng: np.random.Generator, noise_deg: float = 4.0, leak: float = 0.02):
    """The body net's input: aligned body points and ghosts (the segmenter's body and ghost
    classes), plus a share `leak` of finger points as segmentation errors. Returns
    (points, mask, labels) with labels 0..52 for body markers, -1 otherwise."""
    pts = aligned_points(fb, noise_deg, rng)
    keep = fb.mask & ((fb.parts == 0) | (fb.parts == 3) | (rng.random(fb.mask.shape) < leak))
    labels = np.where(fb.parts == 0, fb.labels, -1)
    return repack(pts, keep, labels)


def _true_hand_frames(fb: FrameBatch, pts: np.ndarray, rig, side: str):
    """Hand frames (R (B, 3, 3), t (B, 3), ok (B,)) fitted to the true wrist markers of one
    side; pts: the batch's points, mirrored for the left hand."""
    from romo.labeling.hands import fit_hand_frames

    B = len(pts)
    wrist = np.full((B, 4, 3), np.nan, np.float32)
    for j, m in enumerate(rig.wrist_index[side]):
        hit = fb.mask & (fb.labels == m)
        has = hit.any(1)
        wrist[has, j] = pts[has, hit[has].argmax(1)]
    return fit_hand_frames(wrist, rig)


def hand_align_batch(fb: FrameBatch, rig, rng: np.random.Generator, radius: float = 0.17, centre_noise: float = 0.01,
                     other_keep: float = 0.2):
    """The hand aligner's input, two samples per frame (left mirrored, then right), only
    where the hand has a finger point and 3 wrist markers are seen: the points within
    `radius` metres of the fingers' centroid (moved by a normal error of std
    centre_noise metres per axis, as a segmentation leaves it), centred on that
    centroid: fingers, ghosts, the hand's wrist and hand-back markers, and each other
    body marker or finger of the other hand with probability other_keep (the pipeline
    drops those the body net or the segmenter is sure of: markers near a hand, of a
    thigh or the other hand, made the aligner's error grow with their number). Target: the hand frame fitted to the true wrist markers.
    Returns (points (S, m, 3), mask (S, m), R (S, 3, 3)) float32 / bool."""
    from romo.labeling.hands import MIRROR

    outs = []
    for side, part in (("left", 1), ("right", 2)):
        pts = fb.points @ MIRROR.T if side == "left" else fb.points
        R, _, ok = _true_hand_frames(fb, pts, rig, side)
        fingers = fb.mask & (fb.parts == part)
        ok &= fingers.any(1)
        centre = np.where(fingers[..., None], pts, 0).sum(1) / np.maximum(fingers.sum(1), 1)[:, None]
        centre = centre + rng.normal(0, centre_noise, centre.shape)
        local = pts - centre[:, None]
        other = ((fb.parts == 0) & ~np.isin(fb.labels, rig.wrist_index[side])) | (fb.parts == 3 - part)
        keep = fb.mask & ok[:, None] & (np.linalg.norm(local, axis=-1) < radius) & (~other | (rng.random(other.shape) < other_keep))
        outs.append((local[ok], keep[ok], R[ok]))
    local = np.concatenate([o[0] for o in outs]).astype(np.float32)
    keep = np.concatenate([o[1] for o in outs])
    R = np.concatenate([o[2] for o in outs]).astype(np.float32)
    pts, mask = repack(local, keep)
    return pts, mask, R


def hand_batch(fb: FrameBatch, rig, rng: np.random.Generator, noise_deg: float = 3.0, ghost_share: float = 0.5,
               ghost_radius: float = 0.04, leak: float = 0.01, frame: str = "wrist", body_noise_deg: float = 10.0,
               centre_noise: float = 0.01, wrist_share: float = 0.0, wrist_labels: bool = False):
    """The hand net's input, two samples per frame (left mirrored, then right): a hand's
    finger points, plus a share of the ghosts whose nearest marker point is of that hand
    (within ghost_radius metres) and a share `leak` of other points within 15 cm, in the hand frame
    fitted to the true wrist markers with a rotation error of std noise_deg. Frames where
    fewer than 3 wrist markers are seen keep no points. Returns (points, mask, labels)
    with labels 0..F-1 in finger order, -1 otherwise.

    wrist_share: the probability that each of the hand's own wrist and hand-back
    markers (IWR, OWR, IHAND, OHAND) is kept, as a null (the segmenter sends many of
    them to the hand nets); they do not move the hand's centre ("own"). Frames "wrist" and
    "own" only. wrist_labels: those markers, when kept, are labels F..F+3 (in the order
    of HandRig.wrist_index) instead of nulls.

    frame="own": the hand frame's rotation (with its error of std noise_deg, as a hand
    aligner leaves it), but each cloud centred on the mean of its kept points (moved by
    a normal error of std centre_noise metres per axis) instead of on the fitted
    translation: what the pipeline gives when a hand aligner sets the frames.

    frame="body": no hand frame; the clouds stay in the body's aligned frame (true root
    rotation with an error of std body_noise_deg), mirrored for the left hand and
    centred on their own mean, as the pipeline gives them when the model's hand net
    was trained so."""
    from romo.labeling.hands import MIRROR, to_hand_frame

    B, n, _ = fb.points.shape
    real = fb.mask & (fb.labels >= 0)
    d = np.linalg.norm(fb.points[:, :, None] - fb.points[:, None], axis=-1)
    d = np.where(real[:, None, :], d, np.inf)
    d[:, np.arange(n), np.arange(n)] = np.inf
    nearest = d.argmin(2)
    near_part = np.take_along_axis(fb.parts, nearest, 1)
    near_ok = np.take_along_axis(d, nearest[..., None], 2)[..., 0] < ghost_radius
    if frame not in ("wrist", "own", "body"):
        raise ValueError(f"hand_batch: frame must be 'wrist', 'own' or 'body', got {frame!r}")
    aligned = aligned_points(fb, body_noise_deg, rng) if frame == "body" else None
    outs = []
    for side, part in (("left", 1), ("right", 2)):
        if frame == "body":
            pts = aligned @ MIRROR.T if side == "left" else aligned
            fingers = fb.mask & (fb.parts == part)
            ok = fingers.any(1)
            centre = np.where(fingers[..., None], pts, 0).sum(1) / np.maximum(fingers.sum(1), 1)[:, None]
            near = np.linalg.norm(pts - centre[:, None], axis=-1) < 0.15
            ghost = (fb.parts == 3) & (near_part == part) & near_ok & (rng.random((B, n)) < ghost_share)
            keep = fb.mask & ok[:, None] & (fingers | ghost | (near & (rng.random((B, n)) < leak)))
            own = np.where(keep[..., None], pts, 0).sum(1) / np.maximum(keep.sum(1), 1)[:, None]
            local = np.where(keep[..., None], pts - own[:, None], 0).astype(np.float32)
            labels = np.where(fb.parts == part, fb.labels - rig.finger_index[side][0], -1)
            outs.append((local, keep, labels))
            continue
        pts = fb.points @ MIRROR.T if side == "left" else fb.points
        R, t, ok = _true_hand_frames(fb, pts, rig, side)
        # The fit's error turns the hand about itself (the frame's origin is far away).
        local = to_hand_frame(pts, fb.mask, R, t, rig) @ small_rotations(B, noise_deg, rng)
        ghost = (fb.parts == 3) & (near_part == part) & near_ok & (rng.random((B, n)) < ghost_share)
        # Segmentation errors happen at the hand's edge: only points near it leak in.
        leaked = (np.linalg.norm(local, axis=-1) < 0.15) & (rng.random((B, n)) < leak)
        keep = fb.mask & ok[:, None] & ((fb.parts == part) | ghost | leaked)
        if frame == "own":
            own = np.where(keep[..., None], local, 0).sum(1) / np.maximum(keep.sum(1), 1)[:, None]
            local = (local - (own + rng.normal(0, centre_noise, own.shape))[:, None]).astype(np.float32)
        wrist_markers = np.asarray(rig.wrist_index[side])
        if wrist_share > 0:  # drawn only then: batches without it stay as they were
            wrist = np.isin(fb.labels, wrist_markers) & (rng.random((B, n)) < wrist_share)
            keep |= fb.mask & ok[:, None] & wrist
        first = rig.finger_index[side][0]
        labels = np.where(fb.parts == part, fb.labels - first, -1)
        if wrist_labels:
            F = len(rig.finger_index[side])
            for j, m in enumerate(wrist_markers):
                labels = np.where(fb.labels == m, F + j, labels)
        outs.append((np.where(keep[..., None], local, 0), keep, labels))
    local = np.concatenate([o[0] for o in outs])
    keep = np.concatenate([o[1] for o in outs])
    labels = np.concatenate([o[2] for o in outs])
    return repack(local, keep, labels)
