"""The labeling pipeline's settings (LabelConfig): which stages run and with what
thresholds. The network stage (networks.py) reads most of them, the labeling stage
(pipeline.label_batches) those in LABEL_STAGE_FIELDS."""
from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np

from romo.labeling.adaptation import HandAdaptation
from romo.labeling.continuity import ContinuityCheck
from romo.labeling.hand_refit import HandRefit
from romo.labeling.rigid import RigidCheck
from romo.labeling.tracklets import TrackletConfig
from romo.labeling.turns import TurnGuard


@dataclass(frozen=True)
class LabelConfig:
    """batch_frames: frames per network batch (memory stays bounded on long takes).
    use_tracklets: pool labels over tracklets (False: every point alone, per-frame conflicts only).
    use_features: tracklet edges use the network's point features (lambda term) besides positions.
    sinkhorn_iters: iterations of the inference Sinkhorn.
    route_threshold: a point goes to each part net whose segmentation probability exceeds
        this (soft routing, see networks._staged_batch); 0.5 and over routes each point to at most one.
    hand_min_confidence, hand_max_rms: how the hand frames pick wrist markers from the
        body net and reject bad fits (metres), see networks._hand_frames.
    dustbin_weight: the dustbin's weight against the labels where points and tracklets
        take their labels: a label must score over dustbin_weight x the dustbin score
        (per point, or pooled over a tracklet); 1: as the networks give it. The reported
        confidence of a ghost stays its dustbin confidence. With the tracklets ranked by
        share (tenth release), 16 training-split takes, body / hand F1: 99.02 / 94.44 at
        0.4, 99.02 / 94.46 at 0.5, 99.05 / 94.53 at 0.6, 99.06 / 94.54 at 0.7,
        99.09 / 94.55 at 0.8, 99.09 / 94.54 at 1; 32 takes 98.94 / 93.71 at 0.5,
        98.98 / 93.78 at 0.8 and at 1.
    resolve_sides: split the mass each point gives a wrist or hand-back pair (IWR/OWR,
        IHAND/OHAND) between its two labels by the thumb-side test on the fingers the
        hand nets found (romo.labeling.sides), before the tracklets. Off by default since
        the hand net labels those markers itself (fifth release): on 16 training-split
        takes body / hand F1 97.42 / 90.52 with it, 97.60 / 90.54 without; it had raised
        the fourth release's body F1 (docs/labeling.md).
    hand_steady_s, hand_steady_deg: a hand aligner's rotation more than hand_steady_deg
        degrees from the medoid of the hand's rotations within hand_steady_s seconds on
        either side is replaced by that medoid (hands.steady_rotations; 0 s: off).
    body_steady_s, body_steady_deg: the same for the body aligner's rotations.
    body_align_step_s: the body aligner runs on one frame in every
        max(1, round(body_align_step_s x rate)) (the one with points nearest the middle
        of each such block of a batch), and the block's other frames take its rotation
        (networks._strided_frames); 0: on every frame (the default). A speed option: the aligner
        is about a fifth of the labeling stage's work (one thread). At 1/60 s (every other
        frame at 120 Hz) the bench ran 584 and 523 frames/s against 547 and 407 without;
        at 1/30 s 576 and 598. Training-split body / hand F1 (the four 16-take sets,
        grasps and procedural fingers, seeds 424,242 + i and 616,161 + i): without
        99.38 / 97.48, 99.42 / 96.58, 99.66 / 96.76, 99.44 / 94.78; at 1/60 s
        99.37 / 97.55, 99.41 / 96.61, 99.68 / 96.95, 99.40 / 94.57; at 1/30 s
        99.36 / 97.28, 99.44 / 96.54, 99.54 / 96.83, 99.43 / 94.53.
    hand_drop_sure_other: a hand net (with a hand aligner) does not see the points its
        hand aligner leaves out (networks._sure_other, networks.SURE_OTHER): those the body net surely
        labels as another body marker, and the other hand's. On 6 training-split takes
        the points the segmenter routes to a hand net beside its fingers cost it 4.3
        points of finger accuracy (92.6 % against 96.9 % on the fingers alone), 0.8 of
        them the other hand's and 0.4 other body markers; on 16 takes dropping these
        raised body / hand F1 from 95.38 / 88.09 to 95.42 / 88.26 (single frame
        90.74 / 86.84 -> 90.75 / 87.09).
    hand_wrist_weight: with a hand net that labels the wrist and hand-back markers
        (LabelingModel.hand_wrist_labels; hand frames from a hand aligner), the points near a hand the body net takes
        for one of them go to that hand net too, weighing at least this much there
        (networks._wrist_routing); 0: off. With a first wrist-label hand net (hand_wl1 halfway
        through its run) on 16 training-split takes, body / hand F1 were 96.27 / 88.35
        at 0, 96.57 / 89.30 at 0.3, 97.00 / 89.61 at 0.6, 97.10 / 89.72 at 0.8 and
        96.99 / 89.66 at 1; with the finished hand_wl1: 96.27 / 89.46 at 0, 96.97 / 90.30
        at 0.6, 97.07 / 90.39 at 0.8, 97.08 / 90.40 at 1.
    rigid: the take-level check of the labels against the marker pairs that keep their
        distance (romo.labeling.rigid); None: off. It needs the whole take, so it runs
        with tracklets only (use_tracklets). On 16 training-split takes body / hand F1
        98.50 / 93.09 without it, 98.88 / 93.65 with it (docs/labeling.md).
    continuity: before the rigid check (ContinuityCheck.before_rigid) and again after it,
        every label checked against its own path through the frames around
        (romo.labeling.continuity.mend_glitches): a label whose point strays from where
        its positions a few frames before and after put it moves to the point there
        (twenty-second release); None: off. The run before the rigid check never takes
        a point whose label has no prediction there (ContinuityCheck.take_unpredicted is
        for the run after it). Like the rigid check it runs with tracklets only.
    workers: threads that run network batches side by side, each single-threaded
        (networks.network_batches); None: torch.get_num_threads(), 1: one batch at a time on
        torch's threads. The labels do not depend on it.
    refine_alignment: after a first body pass, fit the root rotation to the waist markers
        the body net found (refine_min_confidence) and run segmentation and body net again
        in the corrected frame (see networks._root_fit); twice the cost of those two nets.
    turn_guard: where the body aligner's rotation jumps further between two frames than a
        body turns, the frames around the jump that disagree with the rotation on its other
        side are labeled both ways by the segmenter and body net, and keep the rotation the
        body net is surer under (romo.labeling.turns, networks.body_rotations); None: off.
    hand_refit: with a hand aligner, the hand frames fitted again to the wrist and
        hand-back markers the first pass found, the hand net run again in them, and per
        frame and hand the pass it is surer under kept (romo.labeling.hand_refit,
        networks._staged_batch); None: off. The hand net runs once, then once per pass on the
        hands whose fitted frame moved since the pass before.
    hand_adaptation: after a first pass over the take, a copy of the hand net is adapted
        to the take on the hand clouds that pass fed it and the labels it ended with, and a
        second pass labels the take with it; as shipped (HandAdaptation.rounds = 2) the copy
        is adapted again on the second pass's labels and a third pass labels the take
        (romo.labeling.adaptation; pipeline.label_take); None: one pass. The passes after
        the first run the hand net and the stages after the networks alone (their body
        stage kept from the first), and each round's steps take a few seconds per take
        whatever its length.
    """

    batch_frames: int = 256
    route_threshold: float = 0.2
    hand_min_confidence: float = 0.2
    hand_max_rms: float = 0.03
    resolve_sides: bool = False
    dustbin_weight: float = 0.8
    hand_steady_s: float = 0.125
    hand_steady_deg: float = 40.0
    body_steady_s: float = 0.25
    body_steady_deg: float = 45.0
    body_align_step_s: float = 0.0
    hand_drop_sure_other: bool = True
    hand_wrist_weight: float = 0.8
    refine_alignment: bool = False
    refine_min_confidence: float = 0.5
    use_tracklets: bool = True
    use_features: bool = True
    sinkhorn_iters: int = 20
    workers: int | None = None
    tracklets: TrackletConfig = field(default_factory=TrackletConfig)
    rigid: RigidCheck | None = field(default_factory=RigidCheck)
    continuity: ContinuityCheck | None = field(default_factory=ContinuityCheck)
    turn_guard: TurnGuard | None = field(default_factory=TurnGuard)
    hand_refit: HandRefit | None = field(default_factory=HandRefit)
    hand_adaptation: HandAdaptation | None = field(default_factory=HandAdaptation)

    def __post_init__(self):
        checks = {
            "batch_frames": (self.batch_frames, "an int >= 1", isinstance(self.batch_frames, (int, np.integer))
                             and self.batch_frames >= 1),
            "sinkhorn_iters": (self.sinkhorn_iters, "an int >= 1", isinstance(self.sinkhorn_iters, (int, np.integer))
                               and self.sinkhorn_iters >= 1),
            "route_threshold": (self.route_threshold, "in [0, 1)", 0 <= self.route_threshold < 1),
            "hand_min_confidence": (self.hand_min_confidence, "in [0, 1]", 0 <= self.hand_min_confidence <= 1),
            "refine_min_confidence": (self.refine_min_confidence, "in [0, 1]", 0 <= self.refine_min_confidence <= 1),
            "hand_max_rms": (self.hand_max_rms, "> 0 metres", self.hand_max_rms > 0),
            "hand_steady_s": (self.hand_steady_s, ">= 0 seconds", 0 <= self.hand_steady_s < np.inf),
            "hand_steady_deg": (self.hand_steady_deg, "in [0, 180] degrees", 0 <= self.hand_steady_deg <= 180),
            "body_steady_s": (self.body_steady_s, ">= 0 seconds", 0 <= self.body_steady_s < np.inf),
            "body_steady_deg": (self.body_steady_deg, "in [0, 180] degrees", 0 <= self.body_steady_deg <= 180),
            "body_align_step_s": (self.body_align_step_s, ">= 0 seconds", 0 <= self.body_align_step_s < np.inf),
            "dustbin_weight": (self.dustbin_weight, "> 0", 0 < self.dustbin_weight < np.inf),
            "hand_wrist_weight": (self.hand_wrist_weight, "in [0, 1]", 0 <= self.hand_wrist_weight <= 1),
        }
        for name, (value, expected, ok) in checks.items():
            if not ok:
                raise ValueError(f"LabelConfig.{name}: expected {expected}, got {value!r}")
        if self.workers is not None and not (isinstance(self.workers, (int, np.integer)) and not isinstance(self.workers, bool)
                                             and self.workers >= 1):
            raise ValueError(f"LabelConfig.workers: expected an int >= 1 or None, got {self.workers!r}")
        if self.rigid is not None and not isinstance(self.rigid, RigidCheck):
            raise ValueError(f"LabelConfig.rigid: expected a RigidCheck or None, got {self.rigid!r}")
        if self.continuity is not None and not isinstance(self.continuity, ContinuityCheck):
            raise ValueError(f"LabelConfig.continuity: expected a ContinuityCheck or None, got {self.continuity!r}")
        if self.turn_guard is not None and not isinstance(self.turn_guard, TurnGuard):
            raise ValueError(f"LabelConfig.turn_guard: expected a TurnGuard or None, got {self.turn_guard!r}")
        if self.hand_refit is not None and not isinstance(self.hand_refit, HandRefit):
            raise ValueError(f"LabelConfig.hand_refit: expected a HandRefit or None, got {self.hand_refit!r}")
        if self.hand_adaptation is not None and not isinstance(self.hand_adaptation, HandAdaptation):
            raise ValueError(f"LabelConfig.hand_adaptation: expected a HandAdaptation or None, got {self.hand_adaptation!r}")

    def network_stages(self) -> tuple:
        """The values of every field but those only the labeling stage reads
        (LABEL_STAGE_FIELDS, pipeline.label_batches): configurations equal here give the same
        confidences and features (networks.network_batches). A new field counts as a network
        one unless listed there, so at worst it costs a network pass, never a wrong reuse."""
        return tuple(getattr(self, f.name) for f in fields(self) if f.name not in LABEL_STAGE_FIELDS)


LABEL_STAGE_FIELDS = frozenset({"use_tracklets", "use_features", "resolve_sides", "dustbin_weight", "tracklets", "rigid",
                                "continuity"})
