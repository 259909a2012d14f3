"""Frames per second of the whole labeling stage (networks, Sinkhorn, tracklets, labels).

    python benchmarks/bench_label.py [--quick] [--model PATH | --untrained]

Runs the stages of romo.labeling.pipeline.label_take (label_batches over network_batches,
as label_take does) with the default model (or --model; --untrained:
freshly initialised networks of the default sizes, when no model is at hand) on a
synthetic 73-marker take with ghosts, on 2 threads, and prints the time of the
whole stage as label_take runs it by default (two network batches side by side,
LabelConfig.workers; a first pass, then HandAdaptation.rounds passes, each with the hand
net adapted to the take once more, LabelConfig.hand_adaptation; those passes reuse the
first's body stage, HandAdaptation.reuse_frames), of the same without that reuse
(reuse_frames=0: each pass runs the whole network stage again), of one round only (two
passes), of one pass without the adaptation, and, in the same run, of one pass one batch
at a time on both threads (workers=1), with the networks' share of that (their Sinkhorn
included, timed batch by batch). Target: >= 2,000 frames/s.

As a reference measured in the same run (the machines are shared and noisy), the
same take goes through the shipped SOMA-like single-network model
(romo/models/baseline_soma_like.pt: one net, single frame, no tracklets); the ratio
says what RoMo's stages cost over one network of the body net's size.
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "2")

import numpy as np  # noqa: E402
import torch  # noqa: E402

from romo import kernels  # noqa: E402
from romo.bodies import default_template  # noqa: E402
from romo.labeling.pipeline import LabelConfig, label_batches, label_take, network_batches  # noqa: E402
from romo.labeling.model import DEFAULT_MODEL, LabelingModel, load_model  # noqa: E402
from romo.synth.corrupt import CorruptionProfile  # noqa: E402
from romo.synth.motion import Motion  # noqa: E402
from romo.synth.takes import make_take  # noqa: E402
from romo.takes import RawTake  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--model", help="a labeling model (default: the one shipped with romo)")
    ap.add_argument("--untrained", action="store_true", help="untrained networks of the default sizes")
    args = ap.parse_args(argv)
    torch.set_num_threads(2)
    kernels.set_num_threads(2)
    frames = 600 if args.quick else 3000
    t = default_template()
    rng = np.random.default_rng(0)
    rot = np.tile(np.eye(3, dtype=np.float32), (frames, 52, 1, 1))
    wave = 0.3 * np.sin(np.arange(frames) / 120.0 * 2 * np.pi)[:, None]
    rot[:, 16] = np.stack([np.cos(wave), -np.sin(wave), 0 * wave, np.sin(wave), np.cos(wave), 0 * wave,
                           0 * wave, 0 * wave, 1 + 0 * wave], -1).reshape(frames, 3, 3)
    motion = Motion(rot, np.c_[np.linspace(0, 3, frames), np.zeros((frames, 2))].astype(np.float32), 120.0)
    prof = CorruptionProfile(body_occlusion=0, hand_occlusion=0, duplicate_rate=2, reflection_rate=2, static_ghosts=3)
    take = make_take(t, motion, prof, seed=0)
    raw = RawTake(take.points, take.offsets, take.rate)
    model = LabelingModel.untrained() if args.untrained else load_model(args.model)
    sizes = ",".join(f"{n}:{c['width']}x{c['depth']}" for n, c in model.configs.items())
    cfg = LabelConfig()
    label_take(RawTake(raw.points[: raw.offsets[10]], raw.offsets[:11], raw.rate), model, cfg)  # warm up
    t_net = [0.0]

    def timed(batches):
        """The network batches, with the time spent making them added to t_net."""
        while True:
            t = time.perf_counter()
            item = next(batches, None)
            t_net[0] += time.perf_counter() - t
            if item is None:
                return
            yield item

    # One pass, one batch at a time on 2 torch threads, the networks' share timed batch by batch.
    one_pass = dataclasses.replace(cfg, hand_adaptation=None)
    serial = dataclasses.replace(one_pass, workers=1)
    t0 = time.perf_counter()
    label_batches(raw, timed(network_batches(model, raw, serial)), tuple(model.marker_names), serial, model.parts)
    t_serial = time.perf_counter() - t0
    t_net = t_net[0]
    # As label_take runs by default: 2 batches side by side, single-threaded each, the adapted passes.
    t0 = time.perf_counter()
    label_take(raw, model, cfg)
    t_all = time.perf_counter() - t0
    t0 = time.perf_counter()
    label_take(raw, model, one_pass)
    t_one = time.perf_counter() - t0
    # The same passes, each after the first running the whole network stage again.
    no_reuse = dataclasses.replace(cfg, hand_adaptation=dataclasses.replace(cfg.hand_adaptation, reuse_frames=0))
    t0 = time.perf_counter()
    label_take(raw, model, no_reuse)
    t_no_reuse = time.perf_counter() - t0
    one_round = dataclasses.replace(cfg, hand_adaptation=dataclasses.replace(cfg.hand_adaptation, rounds=1))
    t0 = time.perf_counter()
    label_take(raw, model, one_round)
    t_one_round = time.perf_counter() - t0
    reference = load_model(DEFAULT_MODEL.parent / "baseline_soma_like.pt")
    single = LabelConfig(use_tracklets=False)
    label_take(RawTake(raw.points[: raw.offsets[10]], raw.offsets[:11], raw.rate), reference, single)
    t0 = time.perf_counter()
    label_take(raw, reference, single)
    t_ref = time.perf_counter() - t0
    ppf = len(raw.points) / raw.n_frames
    print(f"bench=label frames={frames} points_per_frame={ppf:.1f} nets={sizes} "
          f"one_batch_at_a_time_s={t_serial:.3f} of_which_network_and_sinkhorn_s={t_net:.3f} "
          f"whole_stage_s={t_all:.3f} frames_per_s={frames / t_all:.0f} "
          f"target=2000 met={'yes' if frames / t_all >= 2000 else 'no'} "
          f"one_pass_s={t_one:.3f} one_pass_frames_per_s={frames / t_one:.0f} "
          f"rounds={cfg.hand_adaptation.rounds} one_round_s={t_one_round:.3f} "
          f"one_round_frames_per_s={frames / t_one_round:.0f} "
          f"without_reuse_s={t_no_reuse:.3f} without_reuse_frames_per_s={frames / t_no_reuse:.0f} "
          f"reference_soma_like_frames_per_s={frames / t_ref:.0f} ratio_to_reference={t_ref / t_all:.3f}", flush=True)


if __name__ == "__main__":
    main()
