"""Training loop for the labeling networks on synthetic takes made on the fly.

Every batch is a pure function of (config.seed, step): a resumed run sees the
same data as an uninterrupted one, so resuming from a checkpoint reproduces it.
Checkpoints are written whole (temporary file, then renamed).
"""
from __future__ import annotations

import dataclasses
import json
import math
import pathlib
import time
from dataclasses import dataclass

import numpy as np
import torch

from romo.bodies import default_template
from romo.io.bvh import read_bvh
from romo.io.whole import written_whole
from romo.nets.labeler import LabelerNet, assignment_loss
from romo.synth.motion import BANDAI_TO_SMPLH, manipnet_map, mirror, random_full_body_motion, retarget
from romo.synth.occlusion import OcclusionStats
from romo.synth.takes import make_take
from romo.labeling.hands import HandRig
from romo.synth.corrupt import profile as corruption_profile
from romo.train.batches import aligned_points, body_batch, hand_align_batch, hand_batch, sample_frames
from romo.train.split import TRAINING_GRASPS, split


TASKS = ("aligner", "segmenter", "body", "hand", "hand_aligner", "labeler")
# Tasks whose target is a rotation per sample (B, 3, 3) rather than a class per point.
ROTATION_TASKS = ("aligner", "hand_aligner")
# Where the validation takes come from (LabelerTrainConfig.val_split, validation_source).
VAL_SPLITS = ("train", "unused-grasps", "held-out")
N_LABELS = {"body": 53, "hand": 10, "labeler": 73}


@dataclass(frozen=True)
class LabelerTrainConfig:
    """What a training run does; saved with its checkpoints and weights.

    task: which network trains:
        "aligner": AlignmentNet on the raw centred cloud, towards the root rotation (RoMo Eq. 1,
            plus canonical_weight x the per-point root-frame coordinates, per m^2);
        "segmenter": SegmentationNet on the aligned cloud (body / left / right / ghost);
        "body": LabelerNet over the 53 body labels on the aligned body and ghost points;
        "hand": LabelerNet over the 10 finger labels on a hand cloud in its hand frame
            (romo.labeling.hands; left hands mirrored, so one net serves both);
        "hand_aligner": AlignmentNet on the points around a hand (hand_align_batch), towards
            the hand frame's rotation (the same losses as the aligner);
        "labeler": one LabelerNet over all 73 labels on the whole cloud (with align="none":
            the single-network, single-frame SOMA-like baseline).
    align: "teacher" undoes the true root rotation (with an error of std align_noise_deg)
        for the segmenter, body and labeler tasks; "none" leaves the cloud as captured.
    profile: the corruption profile of the takes; "mixed" alternates production and grab.
    rotate: the corruption's yaw placement ("frame": a new heading for every frame).
    weight_decay: AdamW's decoupled weight decay of the weight matrices (per step, lr times
        it; biases, norms and the dustbin score are left alone); 0: Adam, as every release's
        nets were trained.
    dropout: the share of each residual branch's output of the net's blocks zeroed in
        training (romo.nets.layers.PointEncoder); 0, as every release's nets were trained.
    lr decays by a cosine from lr to lr / 100 over the steps; gradients are clipped to
    a norm of grad_clip (0: no clipping).
    hand_placement: metres, the actors' hand-marker placement noise (None: the default
        template's ActorVariation.hand_placement).
    hand_frame: the hand task's frame: "wrist" (hand frames from the wrist markers),
        "own" (their rotation, each hand centred on itself: for a model with a hand
        aligner) or "body" (the aligned body frame, each hand centred on itself); see hand_batch.
    hand_noise_deg: std of the hand frame's rotation error in the hand task, degrees.
    hand_wrist_share: the hand task's probability of keeping each of the hand's wrist and
        hand-back markers in its cloud, as a null (see hand_batch's wrist_share).
    hand_wrist_labels: the hand task labels its hand's wrist and hand-back markers (IWR,
        OWR, IHAND, OHAND) as 4 more labels instead of nulls (hand_batch's wrist_labels);
        the pipeline adds the hand net's confidences for them to the body net's. A run
        with them may start from a hand checkpoint without (init_from): the first 10
        label embeddings come from it.
    hand_ghost_share: the hand task's share of the ghosts near the hand (nearest marker of
        that hand, within 4 cm) kept in its cloud (hand_batch's ghost_share). The pipeline
        routes nearly all of them to the hand net: at 0.5 the ghosts it saw cost it 2.4
        points of finger accuracy on training-split takes (92.6 % with them, 95.0 % without).
        Trained at 1.0 (hand_own7), hand F1 on 16 training-split takes rose only from
        88.26 to 88.42, and the net still lost about a point of finger accuracy to them:
        in one frame a duplicate 1-3 cm from its marker looks like it.
    body_finger_share: the share of finger points the body task's clouds keep (their
        target: the dustbin). The default leaves a few in as segmentation errors; 1.0
        gives the body net whole clouds, so that it sees the hands next to the wrist
        and hand-back markers (the pipeline then routes every point to it).
    init_from: a `romo train` checkpoint of the same task and network size whose weights
        start this run (fine-tuning), or of the same width and a smaller depth (the added
        blocks start as identities, _deeper); None: random initialisation.
    hand_takes, procedural_fingers, hand_mirror, finger_mix, finger_flex_deg: where the
        fingers' motion comes from (TakeSource); the last three widen the training takes'
        finger poses only: the validation takes keep the plain poses of their split's takes.
    val_split: where the validation takes' motions come from (validation_source); the
        validation is monitoring only (no checkpoint is chosen by it, and the weights do
        not depend on it, so a run may resume with another):
        "train": the training split's motions, in takes of their own seeds (new actors,
            corruption and windows; the fingers move as the run's own: hand_takes and
            procedural_fingers);
        "unused-grasps": the training split's bodies, every hand moved by its ManipNet
            takes beyond the first hand_takes (grasps the run never sees; needs
            hand_takes < 6);
        "held-out": the held-out split (what runs printed before this option; the split
            is for the final figures, so choosing or stopping a run on it spends it).
    """

    task: str = "labeler"
    steps: int = 20000
    batch_frames: int = 32
    lr: float = 1e-3
    weight_decay: float = 0.0
    dropout: float = 0.0
    width: int = 64
    depth: int = 2
    k: int = 16
    sinkhorn_iters: int = 20
    null_weight: float = 0.1
    grad_clip: float = 1.0
    canonical_weight: float = 10.0
    hand_placement: float | None = None
    hand_frame: str = "wrist"
    hand_noise_deg: float = 3.0
    body_finger_share: float = 0.02
    hand_wrist_share: float = 0.0
    hand_ghost_share: float = 0.5
    hand_wrist_labels: bool = False
    hand_takes: int = 4
    procedural_fingers: float = 0.0
    hand_mirror: bool = False
    finger_mix: float = 0.0
    finger_flex_deg: float = 0.0
    init_from: str | None = None
    profile: str = "production"
    frames_per_take: int = 600
    batches_per_take: int = 20
    val_every: int = 500
    val_frames: int = 256
    checkpoint_every: int = 500
    align: str = "teacher"
    align_noise_deg: float = 4.0
    rotate: str = "frame"
    val_split: str = "train"
    seed: int = 0

    def __post_init__(self):
        for name in ("steps", "batch_frames", "width", "depth", "k", "frames_per_take", "batches_per_take", "val_every", "val_frames", "checkpoint_every",
                     "hand_takes"):
            if getattr(self, name) < 1:
                raise ValueError(f"LabelerTrainConfig.{name}: expected >= 1, got {getattr(self, name)}")
        if self.task not in TASKS:
            raise ValueError(f"LabelerTrainConfig.task: expected one of {TASKS}, got {self.task!r}")
        if self.profile not in ("production", "grab", "clean", "mixed"):
            raise ValueError(f"LabelerTrainConfig.profile: expected production, grab, clean or mixed, got {self.profile!r}")
        if self.rotate not in ("take", "frame", "none"):
            raise ValueError(f"LabelerTrainConfig.rotate: expected 'take', 'frame' or 'none', got {self.rotate!r}")
        if self.hand_frame not in ("wrist", "own", "body"):
            raise ValueError(f"LabelerTrainConfig.hand_frame: expected 'wrist', 'own' or 'body', got {self.hand_frame!r}")
        if not 0 <= self.weight_decay < np.inf:
            raise ValueError(f"LabelerTrainConfig.weight_decay: expected finite >= 0, got {self.weight_decay}")
        if not 0 <= self.dropout < 1:
            raise ValueError(f"LabelerTrainConfig.dropout: expected a share in [0, 1), got {self.dropout}")
        for name in ("hand_noise_deg", "finger_flex_deg"):
            if not 0 <= getattr(self, name) < np.inf:
                raise ValueError(f"LabelerTrainConfig.{name}: expected finite degrees >= 0, got {getattr(self, name)}")
        for name in ("body_finger_share", "hand_wrist_share", "hand_ghost_share", "procedural_fingers", "finger_mix"):
            if not 0 <= getattr(self, name) <= 1:
                raise ValueError(f"LabelerTrainConfig.{name}: expected a share in [0, 1], got {getattr(self, name)}")
        if self.hand_placement is not None and not self.hand_placement >= 0:
            raise ValueError(f"LabelerTrainConfig.hand_placement: expected >= 0 metres or None, got {self.hand_placement}")
        if not self.align_noise_deg >= 0:
            raise ValueError(f"LabelerTrainConfig.align_noise_deg: expected >= 0, got {self.align_noise_deg}")
        if self.align not in ("teacher", "none"):
            raise ValueError(f"LabelerTrainConfig.align: expected 'teacher' or 'none', got {self.align!r}")
        if self.val_split not in VAL_SPLITS:
            raise ValueError(f"LabelerTrainConfig.val_split: expected one of {VAL_SPLITS}, got {self.val_split!r}")
        if self.val_split == "unused-grasps" and self.hand_takes >= TRAINING_GRASPS:
            raise ValueError(f"LabelerTrainConfig.val_split 'unused-grasps': needs hand_takes below "
                             f"{TRAINING_GRASPS} (the training split's ManipNet takes per side), got {self.hand_takes}")


class TakeSource:
    """Synthetic takes from the training (or held-out) motions of the shared data."""

    def __init__(self, data_dir: pathlib.Path, held_out: bool, max_bodies: int | None = None,
                 hand_placement: float | None = None, hand_takes: int | tuple[int, int] = 4,
                 procedural_fingers: float = 0.0, hand_mirror: bool = False, finger_mix: float = 0.0,
                 finger_flex_deg: float = 0.0):
        """hand_takes: the ManipNet takes per hand side to draw fingers from, in name order:
        n, the split's first n (at most as many as it has: the held-out split has 2, the
        training split 6), or a range (a, b), its takes a..b-1 (at least one of them there);
        procedural_fingers: the probability that a hand moves by
        romo.synth.motion.procedural_fingers instead (per take and side);
        hand_mirror: each side also draws from the other side's takes, mirrored
        (romo.synth.motion.mirror); finger_mix: the probability that a hand moved by a
        take has each finger start at a frame of its own (romo.synth.motion.mix_fingers);
        finger_flex_deg: the largest extra flexion (degrees) of each hand moved by a take
        (romo.synth.motion.flex_fingers). The last three are for training: they widen the
        finger poses seen."""
        takes = (0, hand_takes) if np.ndim(hand_takes) == 0 else tuple(hand_takes)
        if len(takes) != 2 or not 0 <= takes[0] < takes[1]:
            raise ValueError(f"TakeSource: hand_takes expected a count >= 1 or a range (a, b) with 0 <= a < b, "
                             f"got {hand_takes!r}")
        first, last = takes
        if not 0 <= procedural_fingers <= 1:
            raise ValueError(f"TakeSource: procedural_fingers expected a probability in [0, 1], got {procedural_fingers}")
        if not 0 <= finger_mix <= 1:
            raise ValueError(f"TakeSource: finger_mix expected a probability in [0, 1], got {finger_mix}")
        if not 0 <= finger_flex_deg < np.inf:
            raise ValueError(f"TakeSource: finger_flex_deg expected finite degrees >= 0, got {finger_flex_deg}")
        self.procedural_fingers = procedural_fingers
        self.finger_mix = finger_mix
        self.finger_flex_deg = finger_flex_deg
        self.template = default_template()
        if hand_placement is not None:
            var = dataclasses.replace(self.template.variation, hand_placement=hand_placement)
            self.template = dataclasses.replace(self.template, variation=var)
        self.hand_rig = HandRig.from_layout(self.template.layout)
        sk = self.template.skeleton
        bodies = sorted((data_dir / "motion" / "bandai1").glob("*.bvh"))
        hands = sorted((data_dir / "motion" / "manipnet_hands").glob("*.bvh"))
        train, held = split(bodies + hands)
        chosen = held if held_out else train
        body_files = [p for p in chosen if p.parent.name == "bandai1"][:max_bodies]
        if not body_files:
            raise ValueError(f"no body motions found under {data_dir / 'motion' / 'bandai1'}")
        self.bodies = [retarget(read_bvh(p), sk, BANDAI_TO_SMPLH) for p in body_files]
        split_hands = {side: [p for p in chosen if p.parent.name == "manipnet_hands"
                              and p.name.endswith(f"_{side}Hand.bvh")] for side in ("left", "right")}
        if first > 0 and any(len(files) <= first for files in split_hands.values()):
            raise ValueError(f"TakeSource: hand_takes {hand_takes!r} starts past the split's "
                             f"{min(len(f) for f in split_hands.values())} ManipNet takes per side")
        hand_files = {side: files[first:last] for side, files in split_hands.items()}
        # only the takes kept are read and retargeted
        self.hands = {side: [retarget(read_bvh(p, unit="m"), sk, manipnet_map(side)) for p in files]
                      for side, files in hand_files.items()}
        if hand_mirror:  # mirror() swaps the sides' joints: a right hand's take moves the left hand
            self.hands = {side: self.hands[side] + [mirror(m, sk) for m in self.hands[other]]
                          for side, other in (("left", "right"), ("right", "left"))}
        occ = data_dir / "occlusion"
        self.stats = OcclusionStats.from_npz(occ / "front_waist.npz"), OcclusionStats.from_npz(occ / "ten_finger.npz")

    def take(self, seed: int, profile, n_frames: int):
        """A SynthTake of at most n_frames from a random full-body motion, reproducible from seed."""
        rng = np.random.default_rng(seed)
        motion = random_full_body_motion(self.template.skeleton, self.bodies, self.hands, rng,
                                         procedural_share=self.procedural_fingers, finger_mix=self.finger_mix,
                                         finger_flex_deg=self.finger_flex_deg)
        if motion.n_frames > n_frames:
            start = int(rng.integers(0, motion.n_frames - n_frames + 1))
            motion = dataclasses.replace(motion, local_rot=motion.local_rot[start:start + n_frames],
                                         root_trans=motion.root_trans[start:start + n_frames])
        return make_take(self.template, motion, profile, seed=seed, body_stats=self.stats[0], hand_stats=self.stats[1])


def _batch(source: TakeSource, cfg: LabelerTrainConfig, step: int, cache: dict):
    """The batch of a step, (points, mask, target) tensors: frames of take number
    step // batches_per_take (cached), made into the task's input."""
    take_id = step // cfg.batches_per_take
    if cache.get("id") != take_id:
        name = cfg.profile if cfg.profile != "mixed" else ("production", "grab")[take_id % 2]
        prof = dataclasses.replace(corruption_profile(name), rotate=cfg.rotate)
        cache["id"], cache["take"] = take_id, source.take(cfg.seed * 1_000_003 + take_id, prof, cfg.frames_per_take)
    rng = np.random.default_rng([cfg.seed, step])
    b = sample_frames(cache["take"], source.template.layout.parts, cfg.batch_frames, rng)
    if cfg.task == "aligner":  # the aligner sees the cloud as captured
        arrays = b.points, b.mask, b.root_rot
    elif cfg.task == "body":
        arrays = body_batch(b, rng, cfg.align_noise_deg, leak=cfg.body_finger_share)
    elif cfg.task == "hand":
        arrays = hand_batch(b, source.hand_rig, rng, noise_deg=cfg.hand_noise_deg, frame=cfg.hand_frame,
                            wrist_share=cfg.hand_wrist_share, ghost_share=cfg.hand_ghost_share,
                            wrist_labels=cfg.hand_wrist_labels)
    elif cfg.task == "hand_aligner":
        arrays = hand_align_batch(b, source.hand_rig, rng)
    else:
        pts = aligned_points(b, cfg.align_noise_deg, rng) if cfg.align == "teacher" else b.points
        arrays = pts, b.mask, (b.parts if cfg.task == "segmenter" else b.labels)
    return tuple(torch.from_numpy(np.ascontiguousarray(a)) for a in arrays)


def validation_source(data_dir: pathlib.Path, cfg: LabelerTrainConfig, max_bodies: int | None = None) -> TakeSource:
    """The TakeSource of a run's validation takes (cfg.val_split). Their seeds are
    (cfg.seed + 7919) * 1,000,003 + i (_validation_batch), never a training take's
    cfg.seed * 1,000,003 + take id within a run of fewer than 7919 * 1,000,003 takes."""
    common = dict(max_bodies=max_bodies, hand_placement=cfg.hand_placement)
    if cfg.val_split == "unused-grasps":
        return TakeSource(data_dir, held_out=False, hand_takes=(cfg.hand_takes, TRAINING_GRASPS), **common)
    return TakeSource(data_dir, held_out=cfg.val_split == "held-out", hand_takes=cfg.hand_takes,
                      procedural_fingers=cfg.procedural_fingers, **common)


def _validation_batch(source: TakeSource, cfg: LabelerTrainConfig, n_takes: int = 4):
    """val_frames frames drawn from n_takes validation takes (one take alone would hold one heading)."""
    per = max(1, cfg.val_frames // n_takes)
    val_cfg = dataclasses.replace(cfg, batch_frames=per, seed=cfg.seed + 7919)
    parts = [_batch(source, val_cfg, i * cfg.batches_per_take, {}) for i in range(n_takes)]
    n = max(p[0].shape[1] for p in parts)

    def pad(t, fill):
        widths = [(0, 0)] * t.ndim
        widths[1] = (0, n - t.shape[1])
        return torch.from_numpy(np.pad(t.numpy(), widths, constant_values=fill))

    target = [p[2] if cfg.task in ROTATION_TASKS else pad(p[2], -1) for p in parts]
    return torch.cat([pad(p[0], 0) for p in parts]), torch.cat([pad(p[1], False) for p in parts]), torch.cat(target)


def label_accuracy(log_p: torch.Tensor, labels: torch.Tensor, mask: torch.Tensor) -> float:
    """Share of valid points whose arg-max column (dustbin = ghost) is their true label."""
    L = log_p.shape[2] - 1
    pred = log_p[:, :-1].argmax(-1)
    pred = torch.where(pred == L, torch.full_like(pred, -1), pred)
    return float((pred == labels)[mask].float().mean())


def save_checkpoint(path: pathlib.Path, model, opt, schedule, step: int, cfg: LabelerTrainConfig, metrics: dict) -> None:
    """Writes model, optimiser, schedule, step, configuration and metrics whole (temporary file, then renamed)."""
    with written_whole(path) as tmp:
        torch.save({"model": model.state_dict(), "optimizer": opt.state_dict(), "schedule": schedule.state_dict(),
                    "step": step, "config": dataclasses.asdict(cfg), "metrics": metrics}, tmp)


def optimizer(model, cfg: LabelerTrainConfig):
    """Adam at cfg.lr, or with cfg.weight_decay AdamW decaying the weight matrices only:
    biases, norms and the dustbin score keep their scale."""
    if cfg.weight_decay == 0:
        return torch.optim.Adam(model.parameters(), lr=cfg.lr)
    matrices = [q for q in model.parameters() if q.ndim >= 2]
    others = [q for q in model.parameters() if q.ndim < 2]
    return torch.optim.AdamW([{"params": matrices, "weight_decay": cfg.weight_decay},
                              {"params": others, "weight_decay": 0.0}], lr=cfg.lr)


def saved_config(saved: dict) -> LabelerTrainConfig:
    """The configuration a checkpoint saved, with the defaults of fields added since."""
    return LabelerTrainConfig(**{k: v for k, v in saved.items() if k in LabelerTrainConfig.__dataclass_fields__})


WRIST_LABELS = 4  # a hand's IWR, OWR, IHAND, OHAND (HandRig.wrist_index)


def n_labels(cfg: LabelerTrainConfig) -> int:
    """The labels of a labeling task's net (the hand's wrist markers too with hand_wrist_labels)."""
    return N_LABELS[cfg.task] + (WRIST_LABELS if cfg.task == "hand" and cfg.hand_wrist_labels else 0)


def build_model(cfg: LabelerTrainConfig):
    """The network a configuration trains (seeded by the caller)."""
    from romo.nets.align import AlignmentNet
    from romo.nets.segment import SegmentationNet

    if cfg.task in ROTATION_TASKS:  # a hand is flat: its frame follows its length and width (x, y)
        return AlignmentNet(cfg.width, cfg.depth, cfg.k, axes=(0, 1) if cfg.task == "hand_aligner" else (1, 2),
                            dropout=cfg.dropout)
    if cfg.task == "segmenter":
        return SegmentationNet(cfg.width, cfg.depth, cfg.k, dropout=cfg.dropout)
    return LabelerNet(n_labels(cfg), cfg.width, cfg.depth, cfg.k, cfg.sinkhorn_iters, dropout=cfg.dropout)



# The last layer of each residual branch of a PointEncoder's blocks (EdgeConv: out; a
# SelfAttentionBlock: its attention's out_proj and its feed-forward's last Linear).
_RESIDUAL_OUTPUTS = ("out.1.", "attn.out_proj.", "ff.2.")


def _deeper(weights: dict, model) -> dict:
    """A checkpoint's weights, grown to a deeper point encoder of the same width when the
    model has more encoder blocks than they do: its blocks come first, and each added
    block keeps its fresh weights except the last layer of each residual branch, zeroed,
    so that the deeper net starts as the checkpoint's (each block adds its output to its
    input) and learns what to add. Unchanged when no block is missing."""
    own = model.state_dict()
    prefix = "encoder.blocks."
    missing = [k for k in own if k.startswith(prefix) and k not in weights]
    if not missing or not any(k.startswith(prefix) for k in weights):
        return weights
    grown = dict(weights)
    for k in missing:
        rest = k[len(prefix):].split(".", 1)[1]
        grown[k] = torch.zeros_like(own[k]) if rest.startswith(_RESIDUAL_OUTPUTS) else own[k]
    return grown


def _loss(model, batch, cfg: LabelerTrainConfig) -> torch.Tensor:
    from romo.nets.align import alignment_loss, canonical_loss
    from romo.nets.segment import segmentation_loss

    pts, mask, target = batch
    if cfg.task in ROTATION_TASKS:
        M, canonical = model.predict(pts, mask)
        return alignment_loss(M, target) + cfg.canonical_weight * canonical_loss(canonical, pts, mask, target, axes=model.axes)
    if cfg.task == "segmenter":
        return segmentation_loss(model(pts, mask), target, mask)
    _, log_p = model(pts, mask)
    return assignment_loss(log_p, target, mask, cfg.null_weight)


def _validate(model, batch, cfg: LabelerTrainConfig) -> dict:
    from romo.nets.align import rotation

    pts, mask, target = batch
    with torch.no_grad():
        if cfg.task in ROTATION_TASKS:
            R = rotation(model(pts, mask))
            cos = ((torch.einsum("bij,bij->b", R, target) - 1) / 2).clamp(-1, 1)
            angle = torch.rad2deg(torch.arccos(cos))
            return {"val_angle_deg": float(angle.mean()), "val_angle_median_deg": float(angle.median())}
        if cfg.task == "segmenter":
            return {"val_accuracy": float((model(pts, mask).argmax(-1) == target)[mask].float().mean())}
        _, lp = model(pts, mask)
        return {"val_accuracy": label_accuracy(lp, target, mask)}


def train_labeler(cfg: LabelerTrainConfig, data_dir: pathlib.Path, out_dir: pathlib.Path, resume: bool = True,
                  max_bodies: int | None = None, log=print, progress_every: int = 100, stop_at: int | None = None) -> dict:
    """Trains the configured network (cfg.task) and returns the last metrics.

    Logs a progress line every progress_every steps (0: none) and the validation metrics
    (on cfg.val_split's takes, validation_source) every cfg.val_every steps.
    stop_at: stop (with a checkpoint) after that step, as an
    interruption would; a later call resumes the same run.

    out_dir gets checkpoint.pt (resumed from when present and `resume`) and config.json.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(cfg.seed)
    model = build_model(cfg)
    opt = optimizer(model, cfg)
    schedule = torch.optim.lr_scheduler.LambdaLR(opt, lambda s: 0.01 + 0.99 * 0.5 * (1 + math.cos(math.pi * min(s, cfg.steps) / cfg.steps)))
    ckpt = out_dir / "checkpoint.pt"
    step, metrics = 0, {}
    if resume and ckpt.exists():
        state = torch.load(ckpt, weights_only=False)
        # the validation does not touch the weights: a run may resume with another
        if dataclasses.replace(saved_config(state["config"]), val_split=cfg.val_split) != cfg:
            raise ValueError(f"{ckpt}: was made with another configuration; use a new output folder or --no-resume")
        model.load_state_dict(state["model"])
        opt.load_state_dict(state["optimizer"])
        schedule.load_state_dict(state["schedule"])
        step, metrics = state["step"], state["metrics"]
        log(f"resumed from step {step}")
    elif cfg.init_from:
        from romo.labeling.model import net_checkpoint

        init = net_checkpoint(cfg.init_from, "whole" if cfg.task == "labeler" else cfg.task)
        if init.get("config", {}).get("task") != cfg.task:
            raise ValueError(f"{cfg.init_from}: not a {cfg.task!r} checkpoint to start from")
        weights = dict(init["model"])
        old = weights.get("labels")
        if cfg.task == "hand" and cfg.hand_wrist_labels and old is not None and old.shape[0] == N_LABELS["hand"]:
            # A hand net without the wrist labels: its label embeddings fill the first rows.
            grown = model.labels.detach().clone()
            grown[: old.shape[0]] = old
            weights["labels"] = grown
        weights = _deeper(weights, model)
        try:
            model.load_state_dict(weights)
        except RuntimeError as e:
            raise ValueError(f"{cfg.init_from}: its weights do not fit this network ({str(e).splitlines()[0]})") from None
        log(f"initialised from {cfg.init_from} (step {init.get('step')})")
    (out_dir / "config.json").write_text(json.dumps(dataclasses.asdict(cfg), indent=1))
    source = TakeSource(data_dir, held_out=False, max_bodies=max_bodies, hand_placement=cfg.hand_placement,
                        hand_takes=cfg.hand_takes, procedural_fingers=cfg.procedural_fingers,
                        hand_mirror=cfg.hand_mirror, finger_mix=cfg.finger_mix, finger_flex_deg=cfg.finger_flex_deg)
    val_batch = _validation_batch(validation_source(data_dir, cfg, max_bodies), cfg)
    cache: dict = {}
    t0, start = time.perf_counter(), step
    last = cfg.steps if stop_at is None else min(cfg.steps, stop_at)
    while step < last:
        model.train()
        loss = _loss(model, _batch(source, cfg, step, cache), cfg)
        opt.zero_grad()
        loss.backward()
        if cfg.grad_clip > 0:
            torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
        opt.step()
        schedule.step()
        step += 1
        if progress_every and step % progress_every == 0:
            rate = (step - start) / max(time.perf_counter() - t0, 1e-9)
            log(f"[{'#' * (20 * step // cfg.steps):20s}] step {step}/{cfg.steps} loss {float(loss.detach()):.4f} "
                f"{rate:.2f} steps/s, {(cfg.steps - step) / max(rate, 1e-9) / 60:.0f} min left")
        if step % cfg.val_every == 0 or step == cfg.steps:
            model.eval()
            metrics = {"step": step, "loss": float(loss.detach()), **_validate(model, val_batch, cfg),
                       "steps_per_s": (step - start) / max(time.perf_counter() - t0, 1e-9)}
            shown = " ".join(f"{k} {v:.4g}" for k, v in metrics.items() if k.startswith("val_"))
            log(f"step {step}/{cfg.steps} loss {metrics['loss']:.4f} {cfg.val_split} {shown}")
        if step % cfg.checkpoint_every == 0 or step == last:
            save_checkpoint(ckpt, model, opt, schedule, step, cfg, metrics)
    return metrics
