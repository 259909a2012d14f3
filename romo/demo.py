"""`romo demo`: the main job on the built-in default: a synthetic take, unlabeled, labeled
by the default model, scored against its truth.

With the shared data (ROMO_SHARED_DATA or ../shared/data) the take is a held-out motion
(no training touched it) with the production corruption profile: real occlusion
statistics, ghosts, jitter, marker slips. Without it, the take is a procedural motion
of the default template with ghosts and jitter but no occlusion (occlusion needs the
real statistics), and the demo says so.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from romo.bodies import default_template
from romo.synth.rotations import axis_angle_to_matrix


@dataclass(frozen=True)
class DemoConfig:
    """frames: length of the take (120 Hz); seed: which take; output: a labeled C3D to write (None: none)."""

    frames: int = 1200
    seed: int = 0
    output: str | None = None


def procedural_motion(n_frames: int, rate: float = 120.0, seed: int = 0):
    """A Motion of the default skeleton walking on the spot: hips, knees, shoulders and
    elbows swing (sinusoids, radians), the spine sways, the fingers move procedurally.
    The arms hang and the ankles are flexed 0.3 rad (toes 8 degrees below the heels),
    nearer the training motions' poses than the template's flat feet (arms raised over
    the head, a sign error since fixed, and flat feet had given body / hand F1 61.8 /
    18.8). The fingers blend open, fist, point and pinch poses: the tenth release's nets,
    which had seen ManipNet's grasps alone, labeled the demo's 1,200 frames at 93.6 /
    32.0; the eleventh's and later ones, trained on procedural fingers too, at the figures of
    romo/models/README.md."""
    from romo.synth.motion import Motion, finger_joint_indices, procedural_fingers

    sk = default_template().skeleton
    rng = np.random.default_rng(seed)
    t = np.arange(n_frames) / rate
    phase = 2 * np.pi * 0.9 * t
    aa = np.zeros((n_frames, sk.n_joints, 3))
    j = {n: i for i, n in enumerate(sk.names)}
    for side, s in (("left", 1.0), ("right", -1.0)):
        aa[:, j[f"{side}_hip"], 0] = 0.35 * s * np.sin(phase)  # flexion about the left (x) axis
        aa[:, j[f"{side}_knee"], 0] = -0.4 * (1 + s * np.sin(phase)) / 2
        aa[:, j[f"{side}_shoulder"], 1] = s * 1.2 + 0.1 * np.sin(phase)  # arms down from the T-pose
        aa[:, j[f"{side}_shoulder"], 0] = -0.3 * s * np.sin(phase)
        aa[:, j[f"{side}_elbow"], 2] = s * (0.4 + 0.2 * np.sin(phase + 1.0))
        aa[:, j[f"{side}_ankle"], 0] = 0.3  # toes down, heels up: the feet of the training motions
    aa[:, j["spine1"], 2] = 0.1 * np.sin(phase / 2)
    rot = axis_angle_to_matrix(aa).astype(np.float32)
    fingers = procedural_fingers(sk, n_frames, rate, rng)
    for h, side in enumerate(("left", "right")):
        rot[:, finger_joint_indices(sk, side)] = fingers[:, 15 * h:15 * h + 15]
    return Motion(rot, np.zeros((n_frames, 3), np.float32), rate)


def demo_take(cfg: DemoConfig):
    """(SynthTake, description): a held-out take with the shared data, else a procedural one."""
    from romo.data import shared_data_dir
    from romo.synth.corrupt import CorruptionProfile
    from romo.synth.takes import make_take

    data = shared_data_dir()
    if data is not None and (data / "motion" / "bandai1").is_dir():
        from romo.train.loop import TakeSource

        source = TakeSource(data, held_out=True)
        return source.take(cfg.seed, "production", cfg.frames), f"held-out motion from {data}, production corruption"
    ghosts_only = CorruptionProfile(body_occlusion=0.0, hand_occlusion=0.0)
    take = make_take(default_template(), procedural_motion(cfg.frames, seed=cfg.seed), ghosts_only, seed=cfg.seed)
    return take, "procedural motion (shared data not found: ghosts and jitter, no occlusion)"


def run_demo(cfg: DemoConfig = DemoConfig()) -> dict[str, float]:
    """Runs the demo and returns its figures (also printed)."""
    from romo.eval.metrics import label_scores
    from romo.labeling.model import load_model
    from romo.labeling.pipeline import label_take
    from romo.takes import RawTake

    if cfg.frames < 1:
        raise ValueError(f"frames: expected >= 1, got {cfg.frames}")
    take, what = demo_take(cfg)
    print(f"take: {take.n_frames} frames at {take.rate:g} Hz, {len(take.points)} points, "
          f"{take.ghosts_per_frame().mean():.1f} ghosts per frame; {what}")
    model = load_model()
    raw = RawTake(take.points, take.offsets, take.rate)
    t0 = time.perf_counter()
    labeled = label_take(raw, model)
    seconds = time.perf_counter() - t0
    parts = default_template().layout.parts
    body, hands = label_scores(labeled.point_labels, take.labels, np.nonzero(parts == 0)[0]), \
        label_scores(labeled.point_labels, take.labels, np.nonzero(parts > 0)[0])
    out = {"seconds": seconds, "frames_per_s": take.n_frames / seconds, "body_f1": body["f1"], "body_accuracy": body["accuracy"],
           "hand_f1": hands["f1"], "hand_accuracy": hands["accuracy"]}
    print(f"labeled by the default model in {seconds:.2f} s ({out['frames_per_s']:.0f} frames/s)")
    print(f"body:  F1 {100 * body['f1']:.2f}  accuracy {100 * body['accuracy']:.2f}")
    print(f"hands: F1 {100 * hands['f1']:.2f}  accuracy {100 * hands['accuracy']:.2f}")
    if cfg.output:
        from romo.io.c3d import write_c3d

        write_c3d(cfg.output, labeled.marker_names, labeled.markers, labeled.rate)
        print(f"wrote {cfg.output}")
    return out
