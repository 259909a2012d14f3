"""Training loop for the labeling networks on synthetic takes made on the fly.

Every batch is a pure function of (config.seed, step): a resumed run sees the
same data as an uninterrupted one, so resuming from a checkpoint reproduces it.
Checkpoints are written whole (temporary file, then renamed).
"""
from __future__ import annotations

import dataclasses
import json
import os
import pathlib
import time
from dataclasses import dataclass

import numpy as np
import torch

from romo.bodies import default_template
from romo.io.bvh import read_bvh
from romo.nets.labeler import LabelerNet, assignment_loss
from romo.synth.motion import BANDAI_TO_SMPLH, manipnet_map, random_full_body_motion, retarget
from romo.synth.occlusion import OcclusionStats
from romo.synth.takes import make_take
from romo.train.batches import sample_frames
from romo.train.split import split


@dataclass(frozen=True)
class LabelerTrainConfig:
    """What a training run does; saved with its checkpoints and weights.

    task: "labeler" (LabelerNet over the 73 labels, weighted NLL through Sinkhorn) or
    "aligner" (AlignmentNet towards the root rotation, RoMo Eq. 1).
    """

    task: str = "labeler"
    steps: int = 20000
    batch_frames: int = 32
    lr: float = 1e-3
    width: int = 64
    depth: int = 2
    k: int = 16
    sinkhorn_iters: int = 20
    null_weight: float = 0.1
    profile: str = "production"
    frames_per_take: int = 600
    batches_per_take: int = 20
    val_every: int = 500
    val_frames: int = 256
    checkpoint_every: int = 500
    align: str = "teacher"  # "teacher": undo the true root rotation; "none": learn yaw invariance (SOMA-like)
    seed: int = 0

    def __post_init__(self):
        for name in ("steps", "batch_frames", "width", "depth", "k", "frames_per_take", "batches_per_take", "val_every", "val_frames", "checkpoint_every"):
            if getattr(self, name) < 1:
                raise ValueError(f"LabelerTrainConfig.{name}: expected >= 1, got {getattr(self, name)}")
        if self.task not in ("labeler", "aligner"):
            raise ValueError(f"LabelerTrainConfig.task: expected 'labeler' or 'aligner', got {self.task!r}")
        if self.align not in ("teacher", "none"):
            raise ValueError(f"LabelerTrainConfig.align: expected 'teacher' or 'none', got {self.align!r}")


class TakeSource:
    """Synthetic takes from the training (or held-out) motions of the shared data."""

    def __init__(self, data_dir: pathlib.Path, held_out: bool, max_bodies: int | None = None):
        self.template = default_template()
        sk = self.template.skeleton
        bodies = sorted((data_dir / "motion" / "bandai1").glob("*.bvh"))
        hands = sorted((data_dir / "motion" / "manipnet_hands").glob("*.bvh"))
        train, held = split(bodies + hands)
        chosen = held if held_out else train
        body_files = [p for p in chosen if p.parent.name == "bandai1"][:max_bodies]
        if not body_files:
            raise ValueError(f"no body motions found under {data_dir / 'motion' / 'bandai1'}")
        self.bodies = [retarget(read_bvh(p), sk, BANDAI_TO_SMPLH) for p in body_files]
        self.hands = {side: [retarget(read_bvh(p, unit="m"), sk, manipnet_map(side)) for p in chosen
                             if p.parent.name == "manipnet_hands" and p.name.endswith(f"_{side}Hand.bvh")][:4]
                      for side in ("left", "right")}
        occ = data_dir / "occlusion"
        self.stats = OcclusionStats.from_npz(occ / "front_waist.npz"), OcclusionStats.from_npz(occ / "ten_finger.npz")

    def take(self, seed: int, profile: str, n_frames: int):
        """A SynthTake of at most n_frames from a random full-body motion, reproducible from seed."""
        rng = np.random.default_rng(seed)
        motion = random_full_body_motion(self.template.skeleton, self.bodies, self.hands, rng)
        if motion.n_frames > n_frames:
            start = int(rng.integers(0, motion.n_frames - n_frames + 1))
            motion = dataclasses.replace(motion, local_rot=motion.local_rot[start:start + n_frames],
                                         root_trans=motion.root_trans[start:start + n_frames])
        return make_take(self.template, motion, profile, seed=seed, body_stats=self.stats[0], hand_stats=self.stats[1])


def _batch(source: TakeSource, cfg: LabelerTrainConfig, step: int, cache: dict):
    """The batch of a step: frames of take number step // batches_per_take (cached)."""
    take_id = step // cfg.batches_per_take
    if cache.get("id") != take_id:
        cache["id"], cache["take"] = take_id, source.take(cfg.seed * 1_000_003 + take_id, cfg.profile, cfg.frames_per_take)
    b = sample_frames(cache["take"], source.template.layout.parts, cfg.batch_frames, np.random.default_rng([cfg.seed, step]))
    # Teacher alignment (while no alignment net is trained) undoes the true root rotation;
    # the aligner always sees the cloud as captured.
    teacher = cfg.align == "teacher" and cfg.task == "labeler"
    pts = np.einsum("bji,bnj->bni", b.root_rot, b.points) if teacher else b.points
    return torch.from_numpy(pts), torch.from_numpy(b.mask), torch.from_numpy(b.labels), torch.from_numpy(b.root_rot)


def _validation_batch(source: TakeSource, cfg: LabelerTrainConfig, n_takes: int = 4):
    """val_frames frames drawn from n_takes held-out takes (one take alone would hold one heading)."""
    per = max(1, cfg.val_frames // n_takes)
    val_cfg = dataclasses.replace(cfg, batch_frames=per, seed=cfg.seed + 7919)
    parts = [_batch(source, val_cfg, i * cfg.batches_per_take, {}) for i in range(n_takes)]
    n = max(p[0].shape[1] for p in parts)

    def pad(t, fill):
        widths = [(0, 0)] * t.ndim
        widths[1] = (0, n - t.shape[1])
        return torch.from_numpy(np.pad(t.numpy(), widths, constant_values=fill))

    return (torch.cat([pad(p[0], 0) for p in parts]), torch.cat([pad(p[1], False) for p in parts]),
            torch.cat([pad(p[2], -1) for p in parts]), torch.cat([p[3] for p in parts]))


def label_accuracy(log_p: torch.Tensor, labels: torch.Tensor, mask: torch.Tensor) -> float:
    """Share of valid points whose arg-max column (dustbin = ghost) is their true label."""
    L = log_p.shape[2] - 1
    pred = log_p[:, :-1].argmax(-1)
    pred = torch.where(pred == L, torch.full_like(pred, -1), pred)
    return float((pred == labels)[mask].float().mean())


def save_checkpoint(path: pathlib.Path, model, opt, step: int, cfg: LabelerTrainConfig, metrics: dict) -> None:
    """Writes model, optimiser, step, configuration and metrics whole (temporary file, then renamed)."""
    tmp = path.with_suffix(".tmp")
    torch.save({"model": model.state_dict(), "optimizer": opt.state_dict(), "step": step,
                "config": dataclasses.asdict(cfg), "metrics": metrics}, tmp)
    os.replace(tmp, path)


def build_model(cfg: LabelerTrainConfig):
    """The network a configuration trains (seeded by the caller)."""
    from romo.nets.align import AlignmentNet

    if cfg.task == "aligner":
        return AlignmentNet(cfg.width, cfg.depth, cfg.k)
    return LabelerNet(73, cfg.width, cfg.depth, cfg.k, cfg.sinkhorn_iters)


def _loss(model, batch, cfg: LabelerTrainConfig) -> torch.Tensor:
    from romo.nets.align import alignment_loss

    pts, mask, labels, root = batch
    if cfg.task == "aligner":
        return alignment_loss(model(pts, mask), root)
    _, log_p = model(pts, mask)
    return assignment_loss(log_p, labels, mask, cfg.null_weight)


def _validate(model, batch, cfg: LabelerTrainConfig) -> dict:
    from romo.nets.align import rotation

    pts, mask, labels, root = batch
    with torch.no_grad():
        if cfg.task == "aligner":
            R = rotation(model(pts, mask))
            cos = ((torch.einsum("bij,bij->b", R, root) - 1) / 2).clamp(-1, 1)
            return {"val_angle_deg": float(torch.rad2deg(torch.arccos(cos)).mean())}
        _, lp = model(pts, mask)
        return {"val_accuracy": label_accuracy(lp, labels, mask)}


def train_labeler(cfg: LabelerTrainConfig, data_dir: pathlib.Path, out_dir: pathlib.Path, resume: bool = True,
                  max_bodies: int | None = None, log=print) -> dict:
    """Trains the configured network (cfg.task) and returns the last metrics.

    out_dir gets checkpoint.pt (resumed from when present and `resume`) and config.json.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(cfg.seed)
    model = build_model(cfg)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    ckpt = out_dir / "checkpoint.pt"
    step, metrics = 0, {}
    if resume and ckpt.exists():
        state = torch.load(ckpt, weights_only=False)
        if state["config"] != dataclasses.asdict(cfg):
            raise ValueError(f"{ckpt}: was made with another configuration; use a new output folder or --no-resume")
        model.load_state_dict(state["model"])
        opt.load_state_dict(state["optimizer"])
        step, metrics = state["step"], state["metrics"]
        log(f"resumed from step {step}")
    (out_dir / "config.json").write_text(json.dumps(dataclasses.asdict(cfg), indent=1))
    source = TakeSource(data_dir, held_out=False, max_bodies=max_bodies)
    val_source = TakeSource(data_dir, held_out=True, max_bodies=max_bodies)
    val_batch = _validation_batch(val_source, cfg)
    cache: dict = {}
    t0 = time.perf_counter()
    while step < cfg.steps:
        model.train()
        loss = _loss(model, _batch(source, cfg, step, cache), cfg)
        opt.zero_grad()
        loss.backward()
        opt.step()
        step += 1
        if step % cfg.val_every == 0 or step == cfg.steps:
            model.eval()
            metrics = {"step": step, "loss": float(loss.detach()), **_validate(model, val_batch, cfg),
                       "steps_per_s": step / max(time.perf_counter() - t0, 1e-9)}
            shown = " ".join(f"{k} {v:.4g}" for k, v in metrics.items() if k.startswith("val_"))
            log(f"step {step}/{cfg.steps} loss {metrics['loss']:.4f} held-out {shown}")
        if step % cfg.checkpoint_every == 0 or step == cfg.steps:
            save_checkpoint(ckpt, model, opt, step, cfg, metrics)
    return metrics
