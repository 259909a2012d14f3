"""Synthetic takes: a template (with a sampled actor), a motion and a corruption
profile give a reproducible take with full ground truth and its raw point cloud."""
from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from romo import kernels
from romo.bodies import BodyTemplate
from romo.io.whole import written_whole
from romo.synth.corrupt import CorruptionProfile, ghost_events, profile, slip_offsets, yaw_matrices
from romo.synth.motion import Motion
from romo.synth.occlusion import OcclusionStats, occlusion_mask


@dataclass(frozen=True, eq=False)
class SynthTake:
    """A synthetic take with its ground truth (metres, Z up, frames first).

    markers: (T, N, 3) float32 true marker positions (slips included, no jitter, no gaps).
    visible: (T, N) bool, False where a marker is occluded.
    joints: (T, K, 3) float32 joint positions; local_rot (T, K, 3, 3); root_trans (T, 3).
    bone_lengths: (K,) float32 the actor's bone lengths.
    points: (P, 3) float32 raw cloud, shuffled per frame; offsets (T + 1,) int64;
    labels: (P,) int32 true marker index of each point, -1 for a ghost.
    labeled: (T, N, 3) float32 the markers as a labeling would give them (jitter, NaN
        gaps, label swaps), for labeled-input robustness.
    """

    markers: np.ndarray
    visible: np.ndarray
    joints: np.ndarray
    local_rot: np.ndarray
    root_trans: np.ndarray
    bone_lengths: np.ndarray
    points: np.ndarray
    offsets: np.ndarray
    labels: np.ndarray
    labeled: np.ndarray
    rate: float
    marker_names: tuple[str, ...]
    joint_names: tuple[str, ...]
    parents: np.ndarray

    @property
    def n_frames(self) -> int:
        return len(self.markers)

    def ghosts_per_frame(self) -> np.ndarray:
        """(T,) number of ghost points in each frame."""
        frame = np.repeat(np.arange(self.n_frames), np.diff(self.offsets))
        return np.bincount(frame[self.labels < 0], minlength=self.n_frames)

    def save(self, path: str | os.PathLike) -> None:
        """romo's take file (.npz), written whole (temporary file, then renamed)."""
        with written_whole(path, ".npz") as tmp:
            np.savez_compressed(tmp, kind="romo.synth_take", format_version=1, rate=self.rate,
                                marker_names=np.array(self.marker_names), joint_names=np.array(self.joint_names),
                                **{k: getattr(self, k) for k in ("markers", "visible", "joints", "local_rot", "root_trans",
                                                                  "bone_lengths", "points", "offsets", "labels", "labeled",
                                                                  "parents")})

    @classmethod
    def load(cls, path: str | os.PathLike) -> SynthTake:
        """Reads a take written by save (ValueError for any other file)."""
        with np.load(path, allow_pickle=False) as f:
            if "kind" not in f.files or str(f["kind"]) != "romo.synth_take":
                raise ValueError(f"{path}: not a romo synthetic take")
            fields = {k: f[k] for k in ("markers", "visible", "joints", "local_rot", "root_trans", "bone_lengths",
                                        "points", "offsets", "labels", "labeled", "parents")}
            return cls(**fields, rate=float(f["rate"]), marker_names=tuple(f["marker_names"]), joint_names=tuple(f["joint_names"]))


def make_take(template: BodyTemplate, motion: Motion, corruption="production", seed: int = 0,
              body_stats: OcclusionStats | None = None, hand_stats: OcclusionStats | None = None,
              sample_actor: bool = True) -> SynthTake:
    """Makes a synthetic take. The same arguments and seed give the same bytes.

    Args:
        template: the body; with `sample_actor`, a new actor is drawn from its variation.
        motion: a motion of the template's skeleton (retargeted, combined...).
        corruption: a profile name ('production', 'grab', 'clean') or a CorruptionProfile.
        body_stats, hand_stats: real occlusion statistics for the body markers and the finger
            markers in layout order (front_waist / ten_finger for the default template);
            needed when the profile occludes that part.
    """
    prof: CorruptionProfile = profile(corruption)
    rng = np.random.default_rng(seed)
    actor = template.sample_actor(rng) if sample_actor else template
    sk, lay = actor.skeleton, actor.layout
    T, N = motion.n_frames, lay.n_markers
    if motion.local_rot.shape[1] != sk.n_joints:
        raise ValueError(f"motion has {motion.local_rot.shape[1]} joints, the template {sk.n_joints}")

    # Placement in the capture volume: yaw about the vertical and a floor translation.
    yaw = {"take": np.full(T, rng.uniform(-np.pi, np.pi)), "frame": rng.uniform(-np.pi, np.pi, T), "none": np.zeros(T)}[prof.rotate]
    Ryaw = yaw_matrices(yaw).astype(np.float32)
    shift = np.r_[rng.uniform(-prof.volume, prof.volume, 2), 0.0].astype(np.float32)
    # The motion's mean floor position goes to the drawn spot.
    centre = np.r_[(motion.root_trans + sk.offsets[0])[:, :2].mean(0), 0.0].astype(np.float32)
    local = motion.local_rot.copy()
    local[:, 0] = Ryaw @ local[:, 0]
    root_pos = np.einsum("tij,tj->ti", Ryaw, motion.root_trans + sk.offsets[0] - centre) + shift
    root_trans = (root_pos - sk.offsets[0]).astype(np.float32)
    G, J = sk.forward(local, root_trans)
    markers = kernels.skin_markers(G, J, sk.rest_joints(), lay.rest_positions, lay.weights)
    # On the floor: rigs differ in proportions, so retargeted feet float or sink; the
    # lowest markers (2nd percentile over frames) go to 1 cm above z = 0.
    if T:
        lift = np.float32(0.01 - np.percentile(markers[..., 2].min(1), 2))
        root_trans[:, 2] += lift
        J = J + np.array([0, 0, lift], np.float32)
        markers = markers + np.array([0, 0, lift], np.float32)
    slip = slip_offsets(T, N, prof.slip_events, rng)
    if slip.any():  # slips happen on the body, so they turn with it
        markers = markers + np.einsum("tij,tnj->tni", Ryaw, slip).astype(np.float32)

    occluded = np.zeros((T, N), bool)
    for part_ids, rate, stats, what in (((0,), prof.body_occlusion, body_stats, "body"), ((1, 2), prof.hand_occlusion, hand_stats, "hand")):
        idx = np.nonzero(np.isin(lay.parts, part_ids))[0]
        if len(idx) == 0 or rate == 0:
            continue
        if stats is None:
            raise ValueError(f"the profile occludes {what} markers: pass {what}_stats (real occlusion statistics)")
        if stats.n_markers != len(idx):
            raise ValueError(f"{what}_stats has {stats.n_markers} markers, the layout {len(idx)} {what} markers")
        occluded[:, idx] = occlusion_mask(stats, T, rate, rng)
    visible = ~occluded
    observed = markers + rng.uniform(-prof.jitter, prof.jitter, markers.shape).astype(np.float32)

    points, labels, offsets = _raw_cloud(observed, visible, J, prof, rng)
    labeled = np.where(visible[..., None], observed, np.nan).astype(np.float32)
    _swap_labels(labeled, lay.parts, prof.swap_events, rng)
    return SynthTake(markers.astype(np.float32), visible, J.astype(np.float32), local.astype(np.float32), root_trans,
                     sk.bone_lengths(), points, offsets, labels, labeled, float(motion.rate), lay.names, sk.names, sk.parents)


def _raw_cloud(observed, visible, joints, prof: CorruptionProfile, rng):
    """Visible markers plus ghosts, shuffled per frame: points (P, 3), labels (P,), offsets (T + 1,)."""
    T, N, _ = observed.shape
    extra_pts, extra_t = [], []
    # Near-duplicates ride on a visible marker 1-3 cm away; reflections sit 5-30 cm off the body.
    for rate, lo, hi, seen_only in ((prof.duplicate_rate, 0.01, 0.03, True), (prof.reflection_rate, 0.05, 0.30, False)):
        start, length = ghost_events(rate, prof.ghost_duration, T, rng)
        for s, n in zip(start, length):
            frames = np.arange(max(s, 0), min(s + n, T))
            if len(frames) == 0:
                continue
            anchor = rng.integers(N)
            off = rng.normal(size=3)
            off *= rng.uniform(lo, hi) / np.linalg.norm(off)
            if seen_only:
                # A duplicate is a second reconstruction of a marker the cameras see: none
                # while its marker is hidden (the draws above stay the same either way).
                frames = frames[visible[frames, anchor]]
            extra_pts.append(observed[frames, anchor] + off)
            extra_t.append(frames)
    lo = joints.reshape(-1, 3).min(0) - 1.0
    hi = joints.reshape(-1, 3).max(0) + 1.0
    for _ in range(prof.static_ghosts):
        p = rng.uniform(lo, hi)
        p[2] = rng.uniform(0, 2.5)
        extra_pts.append(np.broadcast_to(p, (T, 3)))
        extra_t.append(np.arange(T))
    g_pts = np.concatenate(extra_pts).astype(np.float32) if extra_pts else np.zeros((0, 3), np.float32)
    g_t = np.concatenate(extra_t) if extra_t else np.zeros(0, np.int64)

    t_idx, m_idx = np.nonzero(visible)
    frame = np.concatenate([t_idx, g_t])
    pts = np.concatenate([observed[t_idx, m_idx], g_pts])
    lab = np.concatenate([m_idx, np.full(len(g_t), -1)]).astype(np.int32)
    # Shuffle within frames: one sort by frame + a random fraction.
    order = np.argsort(frame + rng.random(len(frame)))
    counts = np.bincount(frame, minlength=T)
    offsets = np.r_[0, np.cumsum(counts)].astype(np.int64)
    return pts[order].astype(np.float32), lab[order], offsets


def _swap_labels(labeled, parts, events_per_1000, rng):
    """In place: pairs of markers of one part exchange trajectories for 0.1-1 s (at 120 Hz)."""
    T, N, _ = labeled.shape
    for _ in range(rng.poisson(events_per_1000 * T / 1000.0)):
        a = rng.integers(N)
        same = np.nonzero((parts == parts[a]) & (np.arange(N) != a))[0]
        if len(same) == 0:
            continue
        b = rng.choice(same)
        s = int(rng.integers(0, max(T, 1)))
        e = min(T, s + int(rng.integers(12, 120)))
        labeled[s:e, [a, b]] = labeled[s:e, [b, a]]
