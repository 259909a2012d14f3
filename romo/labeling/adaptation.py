"""The hand net adapted to one take (test-time adaptation; romo's addition, not in RoMo).

The hand net was trained on a handful of ManipNet grasps; a take's fingers may hold a
grasp it never saw, and then it errs the same way for a whole stretch of frames, which
no pooling over tracklets mends. The take itself says more: its tracklets, pooled
labels, rigid and continuity checks give labels that are right far more often than
the net's single frames (RoMo Sec. 3.1's single-frame accuracy against its tracked
figures). So after a first pass, a copy of the hand net takes a few Adam steps on the
hand clouds that pass fed it, with the labels the pass ended with as targets (RoMo
Sec. 3.1's weighted negative log-likelihood, as in training), and a second pass labels
the take with it; as shipped, the copy takes the same steps again with the second pass's
labels as targets, and a third pass labels the take (HandAdaptation.rounds). The
shipped net is never changed.

HandClouds collects the clouds during the first pass (every k-th frame, so that memory
stays bounded on long takes), hand_targets turns the pass's labels into the hand net's
columns, adapted_hand_net takes the steps, and adapted_model puts the copy in a model.
"""
from __future__ import annotations

import copy
import dataclasses
import math
import threading
from dataclasses import dataclass

import numpy as np

from romo.labeling.hands import widened


@dataclass(frozen=True)
class HandAdaptation:
    """steps: Adam steps on the take's hand clouds (0: the net as it is); lr: their
    learning rate; batch: clouds per step; max_frames: at most this many frames' clouds
    are kept from the first pass (every k-th frame, k = ceil(frames / max_frames)), which
    bounds memory and the steps' reach on long takes; null_weight: the weight of the
    dustbin's entries in the loss (LabelerTrainConfig.null_weight, as the hand net was
    trained); seed: the draw of each step's clouds (the labels do not depend on
    LabelConfig.workers); reuse_frames: the later passes take the first pass's body stage
    (networks.BodyStages: the root rotations, and the segmentation, body net and hand
    frames of the batches of at most this many frames, about 59 KB a frame at 80
    points) instead of working it out again, and runs the hand net alone there; the
    labels are the same whatever its value (0: the rotations only); rounds: how many
    times the net is adapted, each round from the last round's net on the labels of the
    pass it gave, on the first pass's clouds and body stage (1: one adaptation, a second
    pass; 2: adapted again on the second pass's labels, a third pass).

    The settings were chosen on training-split takes (seeds 777,000 + i, 600 frames;
    docs/labeling.md, stage 9): as shipped, 100 steps at 1e-4 on 32 clouds raise hand F1
    on 12 grab takes from 94.96 to 95.81 with the shipped model, and from 84.76 to 86.37
    on 12 grab takes of grasps that a hand net trained on four of the six training
    grasps never saw; 64 clouds per step gave 95.52 and 86.18 at about 1.7 times the
    steps' cost. Another seed moves a hard take's hand F1 by up to 3-4 points (the
    model card's held-out table). A second round (rounds = 2, from the twenty-seventh
    release) took grab hands on those sets, seeds 0 and 1, from 86.37 and 86.17 to 87.05
    and 86.76 on the unseen grasps and from 94.80 and 95.27 to 95.39 and 95.42 with
    procedural fingers (the seen grasps: 95.81 and 95.38 against 95.52 and 95.45), and
    `romo eval select`'s pooled hand F1 from 97.44 to 97.70 (grasps) and from 96.59 to
    96.77 (procedural fingers), for one more set of steps and one more pass."""

    steps: int = 100
    lr: float = 1e-4
    batch: int = 32
    max_frames: int = 4096
    null_weight: float = 0.1
    seed: int = 0
    reuse_frames: int = 4096
    rounds: int = 2

    def __post_init__(self):
        def whole(v, low):
            return isinstance(v, (int, np.integer)) and not isinstance(v, bool) and v >= low

        checks = {
            "steps": (self.steps, "an int >= 0", whole(self.steps, 0)),
            "lr": (self.lr, "> 0", 0 < self.lr < math.inf),
            "batch": (self.batch, "an int >= 1", whole(self.batch, 1)),
            "max_frames": (self.max_frames, "an int >= 1", whole(self.max_frames, 1)),
            "null_weight": (self.null_weight, "in (0, 1]", 0 < self.null_weight <= 1),
            "seed": (self.seed, "an int >= 0", whole(self.seed, 0)),
            "reuse_frames": (self.reuse_frames, "an int >= 0", whole(self.reuse_frames, 0)),
            "rounds": (self.rounds, "an int >= 1", whole(self.rounds, 1)),
        }
        for name, (value, expected, ok) in checks.items():
            if not ok:
                raise ValueError(f"HandAdaptation.{name}: expected {expected}, got {value!r}")


class HandClouds:
    """The hand net's input clouds of a network pass, kept for every stride-th frame of a
    take of n_frames (stride = ceil(n_frames / max_frames)). Network batches may run on
    several threads (networks.network_batches); add is safe there, and arrays gives the
    clouds in frame order whatever the order they came in."""

    def __init__(self, n_frames: int, max_frames: int):
        self.stride = max(1, math.ceil(n_frames / max_frames))
        self._parts = []
        self._lock = threading.Lock()

    def add(self, frames: np.ndarray, points: np.ndarray, mask: np.ndarray, point_ids: np.ndarray,
            side: np.ndarray) -> None:
        """One batch's clouds: their frames (C,) in the take, points (C, n, 3) metres in the
        hand frames the net saw them in, mask (C, n), point_ids (C, n) each point's index in the
        take (-1 for padding) and side (C,) 0 left, 1 right."""
        keep = (frames % self.stride == 0) & mask.any(1)
        if keep.any():
            part = (frames[keep], points[keep], mask[keep], point_ids[keep], side[keep])  # boolean indexing copies
            with self._lock:
                self._parts.append(part)

    def __len__(self) -> int:
        return sum(len(p[0]) for p in self._parts)

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """points (C, n, 3) float32, mask (C, n), point_ids (C, n) int64 and side (C,) of
        every kept cloud, ordered by frame, then side (left first), padded to one width."""
        if not self._parts:
            return (np.zeros((0, 1, 3), np.float32), np.zeros((0, 1), bool), np.full((0, 1), -1, np.int64),
                    np.zeros(0, np.int64))
        n = max(p[1].shape[1] for p in self._parts)
        frames = np.concatenate([p[0] for p in self._parts])
        side = np.concatenate([p[4] for p in self._parts]).astype(np.int64)
        points = np.concatenate([widened(p[1], n) for p in self._parts]).astype(np.float32)
        mask = np.concatenate([widened(p[2], n, False) for p in self._parts])
        ids = np.concatenate([widened(p[3], n, -1) for p in self._parts]).astype(np.int64)
        order = np.lexsort((side, frames))
        return points[order], mask[order], ids[order], side[order]


def hand_targets(labels: np.ndarray, point_ids: np.ndarray, side: np.ndarray, first_finger: tuple[int, int],
                 n_finger: int, wrist_columns: tuple | None) -> np.ndarray:
    """(C, n) int64 the hand net's target column of each cloud point from the take's
    labels (P,) (-1: ghost): finger j of the cloud's hand (label first_finger[side] + j)
    gives j, its wrist and hand-back markers (wrist_columns[side], 4 labels each, or
    None for a hand net without them) n_finger + i, and everything else (ghosts, the
    body's other markers, the other hand's fingers, padding) -1, the dustbin.
    point_ids (C, n): each point's index into labels, -1 for padding; side (C,) 0 / 1."""
    seen = point_ids >= 0
    label = np.where(seen, labels[np.maximum(point_ids, 0)], -1)
    first = np.asarray(first_finger)[side][:, None]
    target = np.where((label >= first) & (label < first + n_finger), label - first, -1)
    if wrist_columns is not None:
        for i in range(len(wrist_columns[0])):
            column = np.array([wrist_columns[0][i], wrist_columns[1][i]])[side][:, None]
            target = np.where(label == column, n_finger + i, target)
    return np.where(seen, target, -1).astype(np.int64)


def adapted_hand_net(net, points: np.ndarray, mask: np.ndarray, targets: np.ndarray, adaptation: HandAdaptation):
    """A copy of the hand net (romo.nets.labeler.LabelerNet, left as it is) after
    adaptation.steps Adam steps on the clouds points (C, n, 3), mask (C, n) with targets
    (C, n) (hand_targets), adaptation.batch clouds drawn at random per step; eval mode."""
    import torch

    from romo.nets.labeler import assignment_loss

    adapted = copy.deepcopy(net)
    if adaptation.steps == 0 or not len(points):
        return adapted.eval()
    adapted.train()
    P, M, T = torch.from_numpy(points), torch.from_numpy(mask), torch.from_numpy(targets)
    opt = torch.optim.Adam(adapted.parameters(), lr=adaptation.lr)
    draw = torch.Generator().manual_seed(adaptation.seed)
    for _ in range(adaptation.steps):
        pick = torch.randint(len(P), (min(adaptation.batch, len(P)),), generator=draw)
        width = max(1, int(M[pick].sum(1).max()))  # the clouds are packed to the front
        _, log_p = adapted(P[pick, :width], M[pick, :width])
        loss = assignment_loss(log_p, T[pick, :width], M[pick, :width], adaptation.null_weight)
        opt.zero_grad()
        loss.backward()
        opt.step()
    return adapted.eval()


def _trainable(net) -> bool:
    return any(p.requires_grad for p in getattr(net, "parameters", lambda: [])())


def adapted_model(model, clouds: HandClouds, labels: np.ndarray, adaptation: HandAdaptation):
    """The LabelingModel with its hand net adapted (adapted_hand_net) on the clouds of a
    first pass and that pass's point labels (P,); the model itself unchanged. A model
    without a staged hand net with weights to train, or a take without hand clouds, gives
    the model back."""
    if not model.staged or model.hand is None or not len(clouds) or not _trainable(model.hand):
        return model
    points, mask, ids, side = clouds.arrays()
    rig = model.rig
    n_finger = len(rig.finger_index["right"])
    first = (int(rig.finger_index["left"][0]), int(rig.finger_index["right"][0]))  # each hand's labels in a row
    wrist = (tuple(rig.wrist_index["left"]), tuple(rig.wrist_index["right"])) if model.hand_wrist_labels else None
    targets = hand_targets(np.asarray(labels), ids, side, first, n_finger, wrist)
    return dataclasses.replace(model, hand=adapted_hand_net(model.hand, points, mask, targets, adaptation))
