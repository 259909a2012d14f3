"""`romo demo`: the kernels on synthetic data, with what each one measured.

It grows with the pipeline; for now it runs the compiled core end to end on
a made-up take: Sinkhorn confidences for noisy scores, tracklets and pooled
labels over a raw point cloud with ghosts and gaps, and FK / IK round trips.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from romo import kernels
from romo.synth.rotations import axis_angle_to_matrix


@dataclass(frozen=True)
class DemoConfig:
    """Size of the demo take: frames, markers, ghosts per frame, share of markers dropped, seed."""

    frames: int = 600
    markers: int = 73
    ghosts: int = 4
    drop_rate: float = 0.02
    seed: int = 0


def spread_points(n: int, rng: np.random.Generator, min_gap: float = 0.12) -> np.ndarray:
    """n points in a body-sized box (0.6 x 0.4 x 1.8 m) at least `min_gap` metres apart, like a suit's markers."""
    pts: list[np.ndarray] = []
    while len(pts) < n:
        p = rng.uniform([-0.3, -0.2, 0.0], [0.3, 0.2, 1.8])
        if all(np.linalg.norm(p - q) >= min_gap for q in pts):
            pts.append(p)
    return np.array(pts)


def synthetic_cloud(cfg: DemoConfig, rng: np.random.Generator):
    """Markers drifting about a body-sized volume (metres), shuffled per frame.

    Returns points (P, 3) float32, offsets (T + 1,), truth (P,) marker id or -1 (ghost).
    """
    rest = spread_points(cfg.markers, rng)
    t = np.arange(cfg.frames)[:, None, None] / 30.0
    phase = rng.uniform(0, 2 * np.pi, (1, cfg.markers, 3))
    pos = rest[None] + 0.05 * np.sin(2 * np.pi * 0.5 * t + phase) + np.array([0.3, 0, 0]) * t  # walks at 0.3 m/s
    points, truth, offsets = [], [], [0]
    for f in range(cfg.frames):
        seen = np.nonzero(rng.random(cfg.markers) >= cfg.drop_rate)[0]
        ghosts = pos[f, rng.integers(0, cfg.markers, cfg.ghosts)] + rng.normal(0, 0.05, (cfg.ghosts, 3))
        cloud = np.concatenate([pos[f, seen], ghosts])
        labels = np.concatenate([seen, np.full(cfg.ghosts, -1)])
        order = rng.permutation(len(cloud))
        points.append(cloud[order])
        truth.append(labels[order])
        offsets.append(offsets[-1] + len(cloud))
    return np.concatenate(points).astype(np.float32), np.array(offsets), np.concatenate(truth)


def noisy_confidences(truth: np.ndarray, n_labels: int, rng: np.random.Generator, offsets: np.ndarray):
    """Per-frame Sinkhorn confidences (P, L + 1) from scores that favour the true label."""
    padded_truth, counts = kernels.pad_ragged(truth, offsets, fill=-1)
    B, n = padded_truth.shape
    scores = rng.normal(0, 1.0, (B, n, n_labels)).astype(np.float32)
    b, i = np.nonzero((padded_truth >= 0) & (np.arange(n)[None] < counts[:, None]))
    scores[b, i, padded_truth[b, i]] += 6.0
    log_p = kernels.sinkhorn_log(scores, -1.0, 50, counts)
    rows = np.concatenate([log_p[t, : counts[t]] for t in range(B)])
    cols = np.r_[np.arange(n_labels), log_p.shape[2] - 1]
    return np.exp(rows[:, cols])


def run_demo(cfg: DemoConfig = DemoConfig()) -> dict[str, float]:
    """Runs the demo and returns its figures (also printed)."""
    rng = np.random.default_rng(cfg.seed)
    out: dict[str, float] = {}
    points, offsets, truth = synthetic_cloud(cfg, rng)
    print(f"take: {cfg.frames} frames, {len(points)} points ({cfg.ghosts} ghosts per frame, "
          f"{100 * cfg.drop_rate:.0f}% markers dropped)")

    t0 = time.perf_counter()
    conf = noisy_confidences(truth, cfg.markers, rng, offsets)
    out["sinkhorn_s"] = time.perf_counter() - t0
    per_point = np.where(conf.argmax(1) == cfg.markers, -1, conf.argmax(1))
    out["per_frame_accuracy"] = float((per_point == truth).mean())

    t0 = time.perf_counter()
    ids = kernels.build_tracklets(points, offsets, window=4, th_pos=0.06)
    labels, _ = kernels.tracklet_labels(ids, offsets, conf.astype(np.float32), q=1.0)
    out["tracklets_s"] = time.perf_counter() - t0
    out["tracklets"] = float(ids.max() + 1)
    out["tracklet_accuracy"] = float((labels == truth).mean())
    print(f"sinkhorn: per-frame label accuracy {100 * out['per_frame_accuracy']:.2f}% ({out['sinkhorn_s']:.3f} s)")
    print(f"tracklets: {int(out['tracklets'])} tracklets, pooled label accuracy "
          f"{100 * out['tracklet_accuracy']:.2f}% ({out['tracklets_s']:.3f} s)")

    K = 52
    parents = np.array([-1] + [int(rng.integers(0, k)) for k in range(1, K)])
    offs = rng.normal(0, 0.1, (K, 3)).astype(np.float32)
    rot = axis_angle_to_matrix(rng.normal(0, 0.5, (cfg.frames, K, 3))).astype(np.float32)
    trans = rng.normal(0, 1, (cfg.frames, 3)).astype(np.float32)
    _, joints = kernels.forward_kinematics(rot, trans, offs, parents)
    twist = np.tile(np.array([1.0, 0.0], np.float32), (cfg.frames, K, 1))
    t0 = time.perf_counter()
    rot_ik, trans_ik = kernels.inverse_kinematics(joints, twist, offs, parents)
    out["ik_s"] = time.perf_counter() - t0
    _, joints_back = kernels.forward_kinematics(rot_ik, trans_ik, offs, parents)
    out["fk_ik_max_error_m"] = float(np.abs(joints_back - joints).max())
    print(f"hybrid IK: {cfg.frames} frames x {K} joints in {out['ik_s']:.3f} s, "
          f"FK(IK(J)) max error {out['fk_ik_max_error_m']:.2e} m")
    return out
