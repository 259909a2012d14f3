"""Hand frames: each hand's finger cloud is put into the right hand's rest frame before
its labeling net sees it.

Fingers turn with the wrist in every direction, so in the body-aligned frame a hand
cloud can face anywhere. The body's four wrist and hand-back markers (IWR, OWR, IHAND,
OHAND), labeled by the body net, fix the hand's pose: a rigid fit (Kabsch) of their rest
positions to the observed ones. In that frame the fingers differ only by flexion,
actor and placement. The left hand is mirrored (x -> -x) first, so one net, trained on
both hands, labels both (labels are in the same finger order for either side).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from romo import kernels
from romo.labeling.turns import geodesic_deg

WRIST_MARKERS = ("IWR", "OWR", "IHAND", "OHAND")
WRIST_WEIGHTS = (0.2, 0.2, 1.0, 1.0)
MIRROR = np.diag([-1.0, 1.0, 1.0]).astype(np.float32)


@dataclass(frozen=True)
class HandRig:
    """The right hand's rest geometry (metres, template frame) that hand frames fit to.

    wrist: (4, 3) rest positions of RIWR, ROWR, RIHAND, ROHAND.
    centre: (3,) the rest centroid of the fingers: hand clouds are centred on it.
    wrist_index: {side: (4,) layout indices of that side's wrist markers}.
    finger_index: {side: (F,) layout indices of that side's finger markers, in label order}.
    """

    wrist: np.ndarray
    centre: np.ndarray
    wrist_index: dict
    finger_index: dict

    @classmethod
    def from_layout(cls, layout) -> HandRig:
        names = list(layout.names)
        try:
            wrist_index = {s: np.array([names.index(s[0].upper() + m) for m in WRIST_MARKERS]) for s in ("left", "right")}
        except ValueError:
            raise ValueError(f"hand frames need the markers {[p + m for p in 'LR' for m in WRIST_MARKERS]} in the layout") from None
        finger_index = {"left": np.nonzero(layout.parts == 1)[0], "right": np.nonzero(layout.parts == 2)[0]}
        if len(finger_index["left"]) != len(finger_index["right"]) or not len(finger_index["right"]):
            raise ValueError("hand frames need as many left (part 1) as right (part 2) finger markers")
        rest = np.asarray(layout.rest_positions, np.float32)
        return cls(rest[wrist_index["right"]], rest[finger_index["right"]].mean(0), wrist_index, finger_index)


def widened(clouds: np.ndarray, n: int, fill=0) -> np.ndarray:
    """(C, n, ...) the clouds (C, m, ...) (points, masks, ids: any trailing shape) padded
    with fill from slot m to n >= m, as the hand net's padded batches hold them."""
    if n < clouds.shape[1]:
        raise ValueError(f"widened: expected a width n >= {clouds.shape[1]}, got {n}")
    return np.pad(clouds, [(0, 0), (0, n - clouds.shape[1])] + [(0, 0)] * (clouds.ndim - 2), constant_values=fill)


def rigid_fit(observed: np.ndarray, rest: np.ndarray, weights, min_markers: int = 3,
              max_rms: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Weighted rigid fits (Kabsch, C++) of rest marker positions to observed ones.

    Args:
        observed: (B, M, 3) metres, NaN where a marker is not seen.
        rest: (M, 3) metres; weights: (M,) per-marker weights.
        max_rms: metres; fits whose weighted RMS residual is larger are not ok.
    Returns:
        R (B, 3, 3), t (B, 3) with observed ~ R @ rest + t, and ok (B,) bool (at least
        min_markers seen and within max_rms; elsewhere R = I, t = 0).
    """
    observed = np.asarray(observed, np.float32)
    M = len(rest)
    if observed.ndim != 3 or observed.shape[1:] != (M, 3):
        raise ValueError(f"observed: expected shape (B, {M}, 3), got {observed.shape}")
    seen = np.isfinite(observed).all(-1)
    ok = seen.sum(1) >= min_markers
    w = (seen & ok[:, None]) * np.asarray(weights, np.float64)
    n = np.maximum(w.sum(1, keepdims=True), 1e-12)
    obs = np.where(seen[..., None], observed, 0).astype(np.float64)
    rest = np.broadcast_to(np.asarray(rest, np.float64), obs.shape)
    mo = (w[..., None] * obs).sum(1) / n
    mr = (w[..., None] * rest).sum(1) / n
    R = kernels.kabsch(np.ascontiguousarray(rest - mr[:, None]), np.ascontiguousarray(obs - mo[:, None]), np.ascontiguousarray(w))
    t = mo - np.einsum("bij,bj->bi", R, mr)
    if max_rms is not None:
        res = np.linalg.norm(np.einsum("bij,bmj->bmi", R, rest) + t[:, None] - obs, axis=-1) ** 2
        rms = np.sqrt((w * res).sum(1) / np.maximum(w.sum(1), 1e-12))
        ok = ok & (rms <= max_rms)
    R[~ok] = np.eye(3)
    t[~ok] = 0
    return R.astype(np.float32), t.astype(np.float32), ok


def fit_hand_frames(observed: np.ndarray, rig: HandRig, min_markers: int = 3,
                    max_rms: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rigid fits of the rest wrist markers to observed ones (right-hand convention; mirror
    a left hand's markers first): rigid_fit with the WRIST_WEIGHTS.

    Args:
        observed: (B, 4, 3) metres, NaN where a marker is not seen.
        max_rms: metres; fits whose weighted RMS residual is larger are not ok.
    Returns:
        R (B, 3, 3), t (B, 3) with observed ~ R @ rest + t, and ok (B,) bool.

    The hand-back markers weigh 1, the wrist markers 0.2 (WRIST_WEIGHTS): the wrist
    markers sit on the forearm, so they leave the hand's rigid frame when the wrist
    bends, and they fix only the roll about the hand-back line.
    """
    observed = np.asarray(observed, np.float32)
    if observed.ndim != 3 or observed.shape[1:] != (4, 3):
        raise ValueError(f"observed: expected shape (B, 4, 3), got {observed.shape}")
    return rigid_fit(observed, rig.wrist, WRIST_WEIGHTS, min_markers, max_rms)


def fill_missing_frames(R: np.ndarray, t: np.ndarray, ok: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Frames without a fit take the rotation of the nearest fitted frame in time (ties: the
    earlier; identity when no frame has a fit); their translation is marked NaN (centre
    those clouds on themselves).
    Returns R, t and `fitted` (B,) bool, the frames that had their own fit."""
    t2 = t.copy()
    t2[~ok] = np.nan
    if ok.all() or not ok.any():
        return R, t2, ok.copy()
    return R[nearest_fitted(ok, len(ok))[0]], t2, ok.copy()


def nearest_fitted(fitted: np.ndarray, reach: int) -> tuple[np.ndarray, np.ndarray]:
    """For frames (B,) with or without a fit: the index of the nearest fitted frame (B,)
    (ties: the earlier; itself where fitted) and whether it lies within reach frames."""
    B = len(fitted)
    t = np.arange(B)
    idx = np.nonzero(fitted)[0]
    if not len(idx):
        return t, np.zeros(B, bool)
    pos = np.searchsorted(idx, t)
    before = idx[np.clip(pos - 1, 0, len(idx) - 1)]
    after = idx[np.clip(pos, 0, len(idx) - 1)]
    nearest = np.where(np.abs(t - before) <= np.abs(after - t), before, after)
    return nearest, np.abs(nearest - t) <= reach


def to_hand_frame(points: np.ndarray, mask: np.ndarray, R: np.ndarray, t: np.ndarray, rig: HandRig) -> np.ndarray:
    """Hand clouds (B, n, 3) metres into the rest hand frame, centred on the rest fingers'
    centroid: R^T (p - t) - centre. Where t is NaN (no fit of its own) the cloud is
    centred on its own mean instead. Padding (mask False) becomes 0."""
    own = np.isnan(t).any(-1)
    count = np.maximum(mask.sum(1), 1)[:, None]
    mean = np.where(mask[..., None], points, 0).sum(1) / count
    local = np.einsum("bji,bnj->bni", R, points - np.where(own[:, None], mean, t)[:, None])
    local = local - np.where(own[:, None], 0, rig.centre)[:, None]
    return np.where(mask[..., None], local, 0).astype(np.float32)


def steady_rotations(R: np.ndarray, valid: np.ndarray, window: int, max_deg: float) -> np.ndarray:
    """Rotations R (B, 3, 3) of consecutive frames with their gross errors replaced: each
    valid one (valid (B,) bool) more than max_deg degrees from the medoid of the valid
    rotations within `window` frames on either side (itself included) becomes that
    medoid. The medoid is the window's rotation with the least sum of geodesic angles to
    the others (the frame's own on a tie). Invalid rows are returned as they are; window
    0 changes nothing.

    Why: the hand aligner's error is mostly small with a tail of frames seen rolled by
    45-180 deg, in which the hand net labels almost no finger right (on 8 training-split
    takes, 8.6 % of the finger points lay in frames off by more than 45 deg, with 13 %
    and 5 % of them right); such frames come singly or in short runs, so a neighbourhood
    medoid recovers them while a hand turning smoothly stays within max_deg of its own.
    The pipeline treats the body aligner's rotations the same way."""
    out = np.array(R, copy=True)
    idx = np.nonzero(valid)[0]
    if window <= 0 or len(idx) < 2:
        return out
    Rv = R[idx].astype(np.float64)
    n, W = len(idx), window
    # A valid frame's window is a run [first, last] of the valid frames in time order, at
    # most W places from it on either side; two frames of one window are at most 2W places
    # apart. So every angle needed lies in a band of the pairwise matrix, (n, 4W + 1):
    # band[i, d] = angle(frame i, frame i + d - 2W), and a window's costs are differences
    # of prefix sums over that band (O(n W), where comparing every pair of each window
    # took O(n W^2): 0.014 s against 0.046 s for the body's and hands' windows of the
    # quick bench's 600 frames at 120 Hz; on 600 random rotations 0.005 s at W = 30, where
    # the pairwise version took 0.11 s at W = 24).
    first = np.searchsorted(idx, idx - W, "left")
    last = np.searchsorted(idx, idx + W, "right") - 1
    other = np.arange(n)[:, None] + np.arange(-2 * W, 2 * W + 1)[None]
    inside = (other >= 0) & (other < n)
    flat = Rv.reshape(n, 9)
    cos = (np.einsum("nk,nmk->nm", flat, flat[np.clip(other, 0, n - 1)]) - 1) / 2  # trace(A^T B) = <A, B>
    band = np.where(inside, np.arccos(np.clip(cos, -1, 1)), 0.0)
    # The diagonal is zero by definition: computed, it is not, for matrices orthonormal to float32 only.
    band[:, 2 * W] = 0.0
    prefix = np.concatenate([np.zeros((n, 1)), np.cumsum(band, 1)], 1)  # prefix[i, e] = sum of band[i, :e]
    # Candidate medoids of frame c: frames j = c + a, a in [-W, W], inside c's window.
    cand = np.arange(n)[:, None] + np.arange(-W, W + 1)[None]  # (n, 2W + 1)
    ok = (cand >= first[:, None]) & (cand <= last[:, None])
    j = np.clip(cand, 0, n - 1)
    cost = (prefix[j, np.clip(last[:, None] - j + 2 * W + 1, 0, 4 * W + 1)]
            - prefix[j, np.clip(first[:, None] - j + 2 * W, 0, 4 * W + 1)])
    cost = np.where(ok, cost, np.inf)
    # The frame itself wins a tie (two rotations alone in a window tie, whatever they are).
    best = np.where(cost[:, W] <= cost.min(1) + 1e-6, W, cost.argmin(1))
    medoid = Rv[np.clip(np.arange(n) + best - W, 0, n - 1)]
    off = geodesic_deg(Rv, medoid)
    replace = off > max_deg
    out[idx[replace]] = medoid[replace].astype(out.dtype)
    return out
