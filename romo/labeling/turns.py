"""Guard against the body aligner turning the body round.

Now and then the body aligner takes a body's back for its front for a second or more:
on training-split take 17 (of 32) its rotation jumps by 119 deg between two frames and
stays 136-179 deg off the root's for 150 frames. In that frame the segmenter swaps the
hands and the body net labels the left side as the right: body / hand F1 82.30 / 55.20
on that take. No body turns that fast: the root turned at most 4.3 deg per frame in
the 32 takes (120 Hz).

The aligner's rotations alone cannot say which side of such a jump is right (on take
17 it leaves the turned stretch in steps of 31-39 deg, so no path through its
rotations is smoother than the one it took). The body net can: in a turned frame it is less sure of its labels. Over
take 17's turned stretch its certainty (networks._body_certainty: summed over a
frame's points, 66 on average) is 30.4 in the aligner's frames and 39.5 in the true
ones; outside the stretch 41.7 and 41.8. So around every jump of more than `jump_deg`,
each frame whose rotation disagrees by more than `agree_deg` with the last one on the
other side of the jump is labeled both ways by the segmenter and the body net, and
keeps the rotation under which the body net is surer (networks.body_rotations), over
`smooth_s` either side.

Measured with the fifteenth release's nets and the TurnGuard defaults, training split:
- take 17, body / hand F1: with grasps 82.30 / 55.20 -> 99.12 / 97.86, with procedural
  fingers 74.60 / 55.30 -> 99.21 / 94.52. smooth_s was chosen there, the only take of
  the 32 with such a turn: body errors with grasps / procedural fingers 279 / 1,350 at
  0.05 s, 279 / 559 at 0.1 s, 279 / 238 at 0.2 s;
- 32 takes, grasps 99.11 / 95.84 -> 99.43 / 96.71, procedural fingers 98.88 / 93.52 ->
  99.34 / 94.30; the first 16 takes (no turn) unchanged;
- cost: the guard contested 223 of the 16,994 frames of the 32 grasp takes (219 in
  take 17, 4 in take 23, whose aligner blips for four frames), 156 with procedural
  fingers; each contested frame goes through the segmenter and the body net twice more.

Rotations are (T, 3, 3) root rotations (world = R @ root frame), as the aligner gives them.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class TurnGuard:
    """jump_deg: degrees; consecutive (valid) frames whose rotations differ by more than this
        are a jump. No body turns that fast at 30 frames/s or more (the fastest of 32
        training-split takes turned 4.3 deg per frame at 120 Hz, 17 at 30).
    agree_deg: degrees; a frame near a jump is contested while its rotation is more than
        this from the reference (the last rotation on the other side of the jump). The
        window ends at the first frame that agrees.
    window_s: seconds; the longest stretch contested on either side of a jump.
    hold_s: seconds; the rotation on one side of a jump is a reference for the other side
        only where it holds (the valid frames within hold_s beyond it all agree with it):
        a blip of a few frames that jumps back is not one.
    smooth_s: seconds; a contested frame takes the reference where the body net's gain
        in certainty from it, summed over the contested frames within smooth_s on either
        side, is positive (prefer_reference): one frame's certainty is noisy.
    """

    jump_deg: float = 60.0
    agree_deg: float = 45.0
    window_s: float = 3.0
    hold_s: float = 0.1
    smooth_s: float = 0.2

    def __post_init__(self):
        checks = {
            "jump_deg": (self.jump_deg, "in (0, 180] degrees", 0 < self.jump_deg <= 180),
            "agree_deg": (self.agree_deg, "in [0, 180) degrees", 0 <= self.agree_deg < 180),
            "window_s": (self.window_s, "> 0 seconds", 0 < self.window_s < np.inf),
            "hold_s": (self.hold_s, ">= 0 seconds", 0 <= self.hold_s < np.inf),
            "smooth_s": (self.smooth_s, ">= 0 seconds", 0 <= self.smooth_s < np.inf),
        }
        for name, (value, expected, ok) in checks.items():
            if not ok:
                raise ValueError(f"TurnGuard.{name}: expected {expected}, got {value!r}")

    def window_frames(self, rate: float) -> int:
        """Frames in window_s at `rate` Hz (at least 1)."""
        return max(1, int(round(self.window_s * rate)))

    def hold_frames(self, rate: float) -> int:
        """Frames in hold_s at `rate` Hz (0: every rotation holds)."""
        return int(round(self.hold_s * rate))

    def smooth_frames(self, rate: float) -> int:
        """Frames in smooth_s at `rate` Hz (0: each frame alone)."""
        return int(round(self.smooth_s * rate))


def geodesic_deg(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Angles (...,) in degrees between rotations A and B (..., 3, 3): acos((tr(A^T B) - 1) / 2)."""
    cos = (np.einsum("...ij,...ij->...", np.asarray(A, np.float64), np.asarray(B, np.float64)) - 1) / 2
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def rotation_jumps(R: np.ndarray, valid: np.ndarray, jump_deg: float) -> np.ndarray:
    """(J, 2) int64 pairs (p, t) of consecutive valid frames (p < t, no valid frame between)
    whose rotations R (T, 3, 3) differ by more than jump_deg degrees. valid (T,) bool."""
    idx = np.nonzero(np.asarray(valid, bool))[0]
    if len(idx) < 2:
        return np.zeros((0, 2), np.int64)
    step = geodesic_deg(R[idx[:-1]], R[idx[1:]])
    k = np.nonzero(step > jump_deg)[0]
    return np.stack([idx[k], idx[k + 1]], 1).astype(np.int64)


def _one_side(R: np.ndarray, valid: np.ndarray, start: int, stop: int, step: int, reference: np.ndarray,
              agree_deg: float) -> np.ndarray:
    """Valid frames from start towards stop (exclusive) by step that disagree with
    reference by more than agree_deg, up to the first valid frame that agrees."""
    frames = np.arange(start, stop, step)
    frames = frames[valid[frames]]
    agree = geodesic_deg(R[frames], reference) <= agree_deg
    return frames[:np.argmax(agree)] if agree.any() else frames


def _holds(R: np.ndarray, valid: np.ndarray, t: int, step: int, frames: int, agree_deg: float) -> bool:
    """Whether R[t] holds: the valid frames among the `frames` beyond t in direction step
    (+1 or -1) exist (none past the take's ends) and lie within agree_deg of it."""
    end = t + step * frames
    if end < 0 or end >= len(R):
        return False
    beyond = np.arange(t + step, end + step, step)
    beyond = beyond[valid[beyond]]
    return bool((geodesic_deg(R[beyond], R[t]) <= agree_deg).all())


def contested_frames(R: np.ndarray, valid: np.ndarray, guard: TurnGuard,
                     rate: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The frames near the aligner's jumps to be labeled both ways, and their references.

    For each jump (p, t) (rotation_jumps): forward, frames t, t + 1, ... (at most
    guard.window_frames(rate)) against R[p], where R[p] holds over the frames before p;
    backward, frames p, p - 1, ... against R[t], where R[t] holds over the frames after
    t (_holds, guard.hold_frames(rate)); each side ends at its first valid frame within
    agree_deg of its reference. A frame contested from several jumps keeps its first
    (jumps in time order, forward first).

    Returns frames (K,) int64 ascending, references (K, 3, 3) of R's dtype and windows
    (K,) int64: which side of which jump contests the frame (2 x jump + 1 forward, + 0
    backward), so that the decisions are smoothed within a window only (prefer_reference)."""
    R = np.asarray(R)
    valid = np.asarray(valid, bool)
    if R.ndim != 3 or R.shape[1:] != (3, 3) or valid.shape != R.shape[:1]:
        raise ValueError(f"contested_frames: expected R (T, 3, 3) and valid (T,), got {R.shape} and {valid.shape}")
    T, W, H = len(R), guard.window_frames(rate), guard.hold_frames(rate)
    reference: dict[int, tuple[np.ndarray, int]] = {}
    for j, (p, t) in enumerate(rotation_jumps(R, valid, guard.jump_deg)):
        if _holds(R, valid, p, -1, H, guard.agree_deg):
            for frame in _one_side(R, valid, t, min(T, t + W), 1, R[p], guard.agree_deg):
                reference.setdefault(frame, (R[p], 2 * j + 1))
        if _holds(R, valid, t, 1, H, guard.agree_deg):
            for frame in _one_side(R, valid, p, max(-1, p - W), -1, R[t], guard.agree_deg):
                reference.setdefault(frame, (R[t], 2 * j))
    frames = np.array(sorted(reference), np.int64)
    refs = np.stack([reference[f][0] for f in frames]) if len(frames) else np.zeros((0, 3, 3), R.dtype)
    windows = np.array([reference[f][1] for f in frames], np.int64)
    return frames, refs, windows


def prefer_reference(frames: np.ndarray, gain: np.ndarray, half_width: int,
                     windows: np.ndarray | None = None) -> np.ndarray:
    """(K,) bool: which contested frames (K,) int ascending take their reference, given
    the body net's gain in certainty from it (K,) (reference minus own): those where the
    gain summed over the contested frames of their window (windows (K,) int, as
    contested_frames gives them; None: one window) at most half_width frames away
    (itself included) is positive. Windows stay apart: on the two sides of one jump the
    references differ, and so does what the gain says."""
    frames = np.asarray(frames, np.int64)
    gain = np.asarray(gain, np.float64)
    windows = np.zeros(len(frames), np.int64) if windows is None else np.asarray(windows, np.int64)
    if frames.ndim != 1 or gain.shape != frames.shape or windows.shape != frames.shape:
        raise ValueError(f"prefer_reference: expected frames, gain and windows of one shape (K,), got "
                         f"{frames.shape}, {gain.shape} and {windows.shape}")
    if half_width < 0:
        raise ValueError(f"prefer_reference: half_width must be >= 0, got {half_width}")
    out = np.zeros(len(frames), bool)
    for w in np.unique(windows):
        k = np.nonzero(windows == w)[0]
        f = frames[k]
        total = np.r_[0.0, np.cumsum(gain[k])]
        lo = np.searchsorted(f, f - half_width, "left")
        hi = np.searchsorted(f, f + half_width, "right")
        out[k] = total[hi] - total[lo] > 0
    return out
