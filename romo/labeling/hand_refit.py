"""Hand frames fitted again to the wrist and hand-back markers the first pass found.

The hand net was trained in hand frames fitted to a hand's true wrist and hand-back
markers (IWR, OWR, IHAND, OHAND; train.batches.hand_batch). At inference the hand
aligner gives those frames from the points around the hand, and it is often off: on
8 training-split grab takes with the seventeenth release it was a median 12.8 deg from
the fit to the true markers with grasps, 17.4 deg with procedural fingers, and more
than 30 deg off in 7.7 % and 21.7 % of the hand frames. With the fit to the true
markers in its place (an oracle), hand F1 on those takes rose from 94.73 to 95.52 and
from 91.59 to 93.73.

After the first pass (hand aligner, hand net) the labels of those markers are known
well enough to fit the frame to them: per frame, each marker's most confident point
(at least `min_confidence` of the first pass's mixture) and the rigid fit of the rest
markers to them (hands.fit_hand_frames), where three or more are found and the fit's
weighted RMS residual is within `max_rms`. The fitted frames go through the same
steady filter as the hand aligner's (hands.steady_rotations) and lend their rotation
to frames without a fit within `fill_s`; the other frames keep the hand aligner's.
On the 8 grab takes above, 98.9 % and 98.0 % of the hand frames got a frame so (the
rest keep the aligner's), a median 0 deg from the fit to the true markers (the same
points were picked), and 4.1 % and 7.6 % of those more than 30 deg off.

The hand net then labels each hand again in those frames, and per frame and hand the
pass under which it is surer (its summed best finger confidence over the hand's
points) is kept; then once more (`passes` 2), fitted to the markers as the answers kept
so far find them: a frame fitted to wrong picks makes the net unsure, and the hand
aligner's frame is sometimes the better one for the net even where it is a few degrees
from the fit. Replacing the first pass outright gained less and lost more, take by take
(docs/labeling.md, the model card).

Rotations are hand frames as hands.fit_hand_frames gives them (rest hand frame ->
the batch's centred frame, right-hand convention: a left hand's points mirrored).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from romo.labeling.hands import HandRig, fit_hand_frames, nearest_fitted, steady_rotations


@dataclass(frozen=True)
class HandRefit:
    """min_confidence: a wrist or hand-back marker's most confident point in a frame (the
        first pass's mixture confidence) counts only at this confidence or over.
    max_rms: metres; a fit whose weighted RMS residual is larger is not used (a wrong pick).
    fill_s: seconds; a frame without a fit of its own takes the rotation of the nearest
        frame with one within this (0: none); beyond it, it keeps the hand aligner's.
    passes: how many times the frames are fitted and the hand net run again, each time
        to the markers as the answers kept so far find them (networks._refitted_hands);
        the net runs only on the hands whose frame moved since the pass before, and the
        passes end early when none did.
    """

    min_confidence: float = 0.2
    max_rms: float = 0.02
    fill_s: float = 0.05
    passes: int = 2

    def __post_init__(self):
        if not 0 <= self.min_confidence <= 1:
            raise ValueError(f"HandRefit.min_confidence: expected in [0, 1], got {self.min_confidence!r}")
        if not 0 < self.max_rms < np.inf:
            raise ValueError(f"HandRefit.max_rms: expected > 0 metres, got {self.max_rms!r}")
        if not 0 <= self.fill_s < np.inf:
            raise ValueError(f"HandRefit.fill_s: expected >= 0 seconds, got {self.fill_s!r}")
        if isinstance(self.passes, bool) or not isinstance(self.passes, (int, np.integer)) or self.passes < 1:
            raise ValueError(f"HandRefit.passes: expected an int >= 1, got {self.passes!r}")


def refit_hand_frames(found: np.ndarray, fallback: np.ndarray, rig: HandRig, refit: HandRefit, rate: float,
                      steady_s: float, steady_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """Hand frames fitted to the wrist and hand-back markers a first pass found.

    Args:
        found: (B, 4, 3) metres, per frame the hand's IWR, OWR, IHAND and OHAND
            (HandRig.wrist_index order) as found (each marker's most confident point, at
            least refit.min_confidence: sides.most_confident_points), NaN where not found;
            in the batch's centred frames, mirrored for a left hand.
        fallback: (B, 3, 3) the rotations to keep where no fit reaches (the hand aligner's).
        rate: frames per second (fill_s and steady_s in frames).
        steady_s, steady_deg: the steady filter's window and threshold (LabelConfig.hand_steady_s
            and hand_steady_deg; 0 s: off).
    Returns:
        R (B, 3, 3) float32 and refitted (B,) bool: the frames whose rotation is a fit's.
    """
    R, _, ok = fit_hand_frames(found, rig, max_rms=refit.max_rms)
    R = steady_rotations(R, ok, int(round(steady_s * rate)), steady_deg)
    nearest, near = nearest_fitted(ok, int(round(refit.fill_s * rate)))
    return np.where(near[:, None, None], R[nearest], fallback).astype(np.float32), near
