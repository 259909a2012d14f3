"""Which of two markers at the wrist is on the thumb side: a geometric test from the fingers.

The wrist (IWR, OWR) and hand-back (IHAND, OHAND) markers come in pairs, one on the
thumb side ("inner") and one on the little-finger side ("outer"). The body net sees
the arm without the fingers and so cannot tell the two apart once the forearm turns:
it gives them about as often swapped as right. The hand net's fingers can: the inner
marker of a pair is nearer a thumb-side finger marker (IDX3 for the hand-back pair,
THM3 for the wrist pair) and farther from the little finger's (PNK3). On the true
markers of synthetic takes, comparing the two markers of a pair this way
(d(A, ref_out) - d(A, ref_in) against the same for B) was right in every one of
3,375 and 3,039 frames (hand-back and wrist pairs); for one marker alone (its sign)
it was right in 83 % of hand-back frames.

`resolve_sides` moves the mass a point gives the pair, and only that, between the
pair's two labels; the tracklet stage then works on the result.
"""
from __future__ import annotations

import numpy as np

# (inner label, outer label, thumb-side reference finger, little-finger reference), suffixes
SIDE_PAIRS = (("IHAND", "OHAND", "IDX3", "PNK3"), ("IWR", "OWR", "THM3", "PNK3"))


def side_pairs(names) -> np.ndarray:
    """(K, 4) label indices (inner, outer, thumb-side ref, little-finger ref) of the pairs
    of SIDE_PAIRS whose four markers `names` (a marker set) has, for the L and R sides."""
    index = {n: i for i, n in enumerate(names)}
    out = [[index[side + n] for n in pair] for side in ("L", "R") for pair in SIDE_PAIRS
           if all(side + n in index for n in pair)]
    return np.asarray(out, np.int64).reshape(-1, 4)


def most_confident_points(conf: np.ndarray, frame: np.ndarray, points: np.ndarray, labels, n_frames: int,
                          min_confidence: float) -> np.ndarray:
    """(n_frames, M, 3): for each of the M labels, the point of each frame with its highest
    confidence, where that reaches min_confidence (NaN elsewhere; of tied points, the
    last). conf (V, L + 1) confidences, frame (V,) frame of each point, points (V, 3)."""
    labels = np.asarray(labels, np.int64).reshape(-1)
    out = np.full((n_frames, len(labels), 3), np.nan, np.float32)
    if not len(labels) or not len(conf):
        return out
    c = conf[:, labels]  # (V, M)
    best = np.full((n_frames, len(labels)), -np.inf, c.dtype)
    order = np.argsort(frame, kind="stable") if (np.diff(frame) < 0).any() else np.arange(len(frame))
    f = frame[order]
    starts = np.nonzero(np.r_[True, f[1:] != f[:-1]])[0]
    best[f[starts]] = np.maximum.reduceat(c[order], starts, axis=0)  # per frame and label (np.maximum.at is slower)
    v, j = np.nonzero((c >= min_confidence) & (c == best[frame]))
    out[frame[v], j] = points[v]
    return out


def _two_most(mass: np.ndarray, frame: np.ndarray, candidate: np.ndarray):
    """Per frame, the candidate point with the most mass and the next one: (first (F,),
    second (F,) with -1 where the frame has one candidate) point indices."""
    idx = np.nonzero(candidate)[0]
    if len(idx) == 0:
        return idx, idx
    idx = idx[np.lexsort((-mass[idx], frame[idx]))]
    f = frame[idx]
    start = np.r_[True, f[1:] != f[:-1]]
    first = idx[start]
    second = np.full(len(first), -1, np.int64)
    has = np.r_[~start[1:], False][start]  # the frame's next point is in the same frame
    second[has] = idx[np.nonzero(start)[0][has] + 1]
    return first, second


def resolve_sides(conf: np.ndarray, points: np.ndarray, frame: np.ndarray, n_frames: int, pairs: np.ndarray,
                  min_reference: float = 0.3, min_mass: float = 0.2, scale: float = 0.01) -> np.ndarray:
    """Confidences (V, L + 1) with each side pair's mass split by the thumb-side test.

    conf: (V, L + 1) per-point confidences of V points; points (V, 3) metres; frame (V,)
    frame of each point in [0, n_frames); pairs: side_pairs(names). Per frame and pair,
    the reference fingers are the points most confident of them (at least
    min_reference); the points giving the pair at least min_mass, the two with most
    mass, are A and B. With m(x) = d(x, ref_out) - d(x, ref_in) (metres, > 0: nearer
    the thumb side), A is inner with weight w = sigmoid((m(A) - m(B)) / scale) (B alone
    absent: sigmoid(m(A) / scale)); A's pair mass goes w to inner and 1 - w to outer,
    B's the other way round. Other points, and frames without both references, keep
    their confidences. Returns a new array."""
    out = np.array(conf, np.float32, copy=True)
    if len(pairs) == 0 or len(conf) == 0:
        return out
    for inner, outer, ref_in, ref_out in pairs:
        ref = most_confident_points(conf, frame, points, (ref_in, ref_out), n_frames, min_reference)
        margin = (np.linalg.norm(points - ref[frame, 1], axis=1) - np.linalg.norm(points - ref[frame, 0], axis=1))
        mass = conf[:, inner] + conf[:, outer]
        a, b = _two_most(mass, frame, (mass >= min_mass) & np.isfinite(margin))
        if len(a) == 0:
            continue
        rel = margin[a] - np.where(b >= 0, margin[np.maximum(b, 0)], 0.0)
        w = 1.0 / (1.0 + np.exp(-np.clip(rel / scale, -50, 50)))
        out[a, inner], out[a, outer] = mass[a] * w, mass[a] * (1 - w)
        b_ok = b >= 0
        bb = b[b_ok]
        out[bb, inner], out[bb, outer] = mass[bb] * (1 - w[b_ok]), mass[bb] * w[b_ok]
    return out
