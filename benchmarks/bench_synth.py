"""Frames per second of corrupted 73-marker point clouds made by romo.synth.

    python benchmarks/bench_synth.py [--quick]

Retargets a Bandai walk onto the default template once, resamples it to 120 Hz
and loops it to the take length, then times make_take (actor sampling, FK,
skinning, occlusion from the real statistics, ghosts, jitter, shuffling) on
the 'production' and 'grab' profiles. Target: >= 20,000 frames/s, so that
training data made on the fly is never the bottleneck.
"""
from __future__ import annotations

import argparse
import os
import pathlib
import statistics
import time

os.environ.setdefault("OMP_NUM_THREADS", "2")

import numpy as np  # noqa: E402

from romo import kernels  # noqa: E402
from romo.bodies import default_template  # noqa: E402
from romo.io.bvh import read_bvh  # noqa: E402
from romo.synth.motion import BANDAI_TO_SMPLH, Motion, procedural_fingers, resample, retarget  # noqa: E402
from romo.synth.occlusion import OcclusionStats  # noqa: E402
from romo.synth.takes import make_take  # noqa: E402


def shared_data() -> pathlib.Path:
    env = os.environ.get("ROMO_SHARED_DATA")
    path = pathlib.Path(env) if env else pathlib.Path(__file__).resolve().parents[2] / "shared" / "data"
    if not path.is_dir():
        raise SystemExit(f"shared data not found at {path} (set ROMO_SHARED_DATA)")
    return path


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="shorter takes, fewer repeats")
    args = ap.parse_args(argv)
    kernels.set_num_threads(2)
    data = shared_data()
    template = default_template()
    body = resample(retarget(read_bvh(data / "motion/bandai1/dataset-1_walk_normal_001.bvh"), template.skeleton, BANDAI_TO_SMPLH), 120.0)
    frames = 2400 if args.quick else 24000
    loop = np.arange(frames) % body.n_frames
    rot = body.local_rot[loop].copy()
    rot[:, 22:] = procedural_fingers(template.skeleton, frames, 120.0, np.random.default_rng(0))
    motion = Motion(rot, body.root_trans[loop], 120.0)
    stats = OcclusionStats.from_npz(data / "occlusion/front_waist.npz"), OcclusionStats.from_npz(data / "occlusion/ten_finger.npz")
    print(f"# romo.synth make_take, {frames} frames x 73 markers, 2 threads", flush=True)
    for prof in ("production", "grab"):
        times = []
        for seed in range(2 if args.quick else 5):
            t0 = time.perf_counter()
            take = make_take(template, motion, prof, seed=seed, body_stats=stats[0], hand_stats=stats[1])
            times.append(time.perf_counter() - t0)
        s = statistics.median(times)
        fps = frames / s
        print(f"bench=synth profile={prof} frames={frames} points={len(take.points)} median_s={s:.4g} "
              f"frames_per_s={fps:.0f} target=20000 met={'yes' if fps >= 20000 else 'no'}", flush=True)


if __name__ == "__main__":
    main()
