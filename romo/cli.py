"""The `romo` command line: thin argparse over library calls."""
from __future__ import annotations

import argparse
import sys


def _demo(args: argparse.Namespace) -> int:
    from romo.demo import DemoConfig, run_demo

    run_demo(DemoConfig(frames=args.frames, seed=args.seed, output=args.output))
    return 0


def _synth(args: argparse.Namespace) -> int:
    import numpy as np

    from romo.bodies import BodyTemplate, default_template
    from romo.data import occlusion_stats_dir
    from romo.io.bvh import read_bvh
    from romo.synth import OcclusionStats, make_take
    from romo.synth.motion import BANDAI_TO_SMPLH, Motion, combine, manipnet_map, procedural_fingers, resample, retarget

    template = BodyTemplate.load(args.template) if args.template else default_template()
    sk = template.skeleton
    if args.body.endswith(".npz"):
        from romo.io.amass import read_amass

        body = read_amass(args.body, sk)
    else:
        body = retarget(read_bvh(args.body, unit=args.body_unit), sk, BANDAI_TO_SMPLH)
    body = resample(body, args.rate, args.speed)
    if args.frames:
        loop = np.arange(args.frames) % body.n_frames
        body = Motion(body.local_rot[loop], body.root_trans[loop], body.rate)
    rng = np.random.default_rng(args.seed)
    hands = {}
    for side in ("left", "right"):
        path = getattr(args, f"{side}_hand")
        if path:
            hands[side] = retarget(read_bvh(path, unit="m"), sk, manipnet_map(side))
    if hands:
        body = combine(body, sk, hands.get("left"), hands.get("right"), rng)
    else:
        rot = body.local_rot.copy()
        rot[:, 22:] = procedural_fingers(sk, body.n_frames, body.rate, rng)
        body = Motion(rot, body.root_trans, body.rate)
    stats = (None, None)
    if args.profile != "clean":
        occ = occlusion_stats_dir(args.occlusion)
        stats = OcclusionStats.from_npz(occ / "front_waist.npz"), OcclusionStats.from_npz(occ / "ten_finger.npz")
    take = make_take(template, body, args.profile, seed=args.seed, body_stats=stats[0], hand_stats=stats[1])
    take.save(args.output)
    print(f"{args.output}: {take.n_frames} frames at {take.rate:g} Hz, {len(take.points)} points, "
          f"{100 * (1 - take.visible.mean()):.2f}% markers missing, {take.ghosts_per_frame().mean():.2f} ghosts per frame")
    return 0


def _train(args: argparse.Namespace) -> int:
    import pathlib

    from romo.data import shared_data_dir
    from romo.train.loop import LabelerTrainConfig, train_labeler

    data = pathlib.Path(args.data) if args.data else shared_data_dir()
    if data is None:
        raise ValueError("training data not found: pass --data or set ROMO_SHARED_DATA")
    if args.threads:
        import torch

        torch.set_num_threads(args.threads)
    cfg = LabelerTrainConfig(task=args.what, steps=args.steps, batch_frames=args.batch_frames, width=args.width,
                             depth=args.depth, lr=args.lr, weight_decay=args.weight_decay, dropout=args.dropout,
                             profile=args.profile, align=args.align, seed=args.seed, grad_clip=args.grad_clip,
                             hand_placement=args.hand_placement, hand_frame=args.hand_frame,
                             hand_noise_deg=args.hand_noise_deg, init_from=args.init_from,
                             body_finger_share=args.body_finger_share, hand_wrist_share=args.hand_wrist_share,
                             hand_ghost_share=args.hand_ghost_share, hand_wrist_labels=args.hand_wrist_labels,
                             hand_takes=args.hand_takes, procedural_fingers=args.procedural_fingers,
                             hand_mirror=args.hand_mirror, finger_mix=args.finger_mix,
                             finger_flex_deg=args.finger_flex_deg, val_split=args.val_split)
    metrics = train_labeler(cfg, data, pathlib.Path(args.out), resume=not args.no_resume)
    print(f"done: {metrics}")
    return 0


def _eval_tracklets(args: argparse.Namespace) -> int:
    import numpy as np

    from romo.eval.metrics import shuffled_cloud, tracklet_purity
    from romo.io.c3d import read_c3d
    from romo.labeling.tracklets import TrackletConfig, tracklets_of

    # One threshold over the window (no growth): the setting its 6 cm was chosen with.
    cfg = TrackletConfig(window_s=args.window_s, th_pos=args.th_pos, window_growth=0.0)
    print(f"# tracklets from positions only: window {cfg.window_s:.4g} s, th_pos {cfg.th_pos:g} m")
    for path in args.files:
        cap = read_c3d(path)
        if not cap.marker_names:
            print(f"{path}: no labeled markers, skipped")
            continue
        points, offsets, truth = shuffled_cloud(cap.markers, np.random.default_rng(args.seed))
        r = tracklet_purity(tracklets_of(points, offsets, cap.rate, cfg), truth)
        print(f"{path}: {cap.n_frames} frames at {cap.rate:g} Hz (W = {cfg.window(cap.rate)} frames), {len(points)} points: "
              f"purity {100 * r['purity']:.2f}%, mean tracklet length {r['mean_length']:.1f} frames, {r['tracklets']} tracklets")
    return 0


def _label_config(args: argparse.Namespace):
    """The LabelConfig of `romo label`'s options (the ablations of `romo eval label`)."""
    import dataclasses

    from romo.labeling.pipeline import LabelConfig

    config = LabelConfig()
    tracklets = dataclasses.replace(config.tracklets, q=args.q) if args.q is not None else config.tracklets
    if args.no_follow:
        tracklets = dataclasses.replace(tracklets, follow_body=False, follow_hands=False)
    return dataclasses.replace(config, use_tracklets=not args.single_frame, use_features=not args.no_features,
                               batch_frames=args.batch_frames, tracklets=tracklets,
                               rigid=None if args.no_rigid else config.rigid, workers=args.workers,
                               turn_guard=None if args.no_turn_guard else config.turn_guard,
                               hand_adaptation=_hand_adaptation(args, config.hand_adaptation))


def _hand_adaptation(args: argparse.Namespace, shipped):
    """The HandAdaptation of `romo label --no-hand-adaptation / --adaptation-rounds N`."""
    import dataclasses

    if args.no_hand_adaptation:
        if args.adaptation_rounds is not None:
            raise ValueError("--no-hand-adaptation and --adaptation-rounds exclude each other: one pass, or N rounds")
        return None
    return shipped if args.adaptation_rounds is None else dataclasses.replace(shipped, rounds=args.adaptation_rounds)


LABEL_FORMATS = ("c3d", "trc", "npz")


def _label_outputs(inputs: list[str], output: str, fmt: str | None) -> list[str]:
    """The output path of each input: `output` itself for one input (a .c3d, .trc or .npz
    file in a folder that exists), else `output` is a folder (made if missing) holding
    <input stem>.<fmt>. No output may be an input or be written twice."""
    import os

    if fmt is not None and fmt not in LABEL_FORMATS:
        raise ValueError(f"--format: expected one of {', '.join(LABEL_FORMATS)}, got {fmt!r}")
    if len(inputs) == 1 and not os.path.isdir(output):
        ext = os.path.splitext(output)[1].lower().lstrip(".")
        if ext not in LABEL_FORMATS:
            raise ValueError(f"{output}: expected an output ending in .c3d, .trc or .npz, or a folder")
        if fmt is not None and fmt != ext:
            raise ValueError(f"--format {fmt} but the output {output} ends in .{ext}")
        folder = os.path.dirname(os.path.abspath(output))
        if not os.path.isdir(folder):  # said before the labeling, not after it
            raise ValueError(f"{output}: its folder {folder} does not exist")
        paths = [output]
    else:
        if os.path.exists(output) and not os.path.isdir(output):
            raise ValueError(f"{output}: several inputs need an output folder, and this is a file")
        paths = [os.path.join(output, os.path.splitext(os.path.basename(i))[0] + "." + (fmt or "c3d")) for i in inputs]
    sources = {os.path.abspath(i) for i in inputs}
    taken = {}
    for i, o in zip(inputs, paths):
        where = os.path.abspath(o)
        if where in sources:
            raise ValueError(f"{o}: the output must not overwrite an input file")
        if where in taken:
            raise ValueError(f"{i} and {taken[where]} would both be written to {o}")
        taken[where] = i
    return paths


def _write_labeled_c3d(out: str, path: str, cap, labeled) -> None:
    """The capture `path` (read as cap) with its trajectories replaced by the labeled
    markers and, as *0, *1, ..., the points no label took, in the trajectories they came
    from; all else of the file kept (write_c3d's like=). Where ezc3d cannot copy the file
    (py-c3d alone reads it), the markers and those points alone, and a note on stderr."""
    from romo.io.c3d import LikeFileError, write_c3d

    unlabeled = cap.unlabeled_points(labeled.point_labels)
    try:
        write_c3d(out, labeled.marker_names, labeled.markers, cap.rate, unlabeled=unlabeled, like=path)
    except LikeFileError as e:
        write_c3d(out, labeled.marker_names, labeled.markers, cap.rate, unlabeled=unlabeled)
        reason = str(e).removeprefix("like: ")
        print(f"romo label: note: {out} holds the labeled markers and unlabeled points alone, not the rest of "
              f"{path}: {reason}", file=sys.stderr)


def _label(args: argparse.Namespace) -> int:
    import math
    import os

    from romo.io.c3d import read_c3d, write_c3d
    from romo.io.labeled_npz import write_labeled_npz
    from romo.io.trc import write_trc
    from romo.labeling.model import load_model
    from romo.labeling.pipeline import label_take, labeling_doubt

    outputs = _label_outputs(args.input, args.output, args.format)
    config = _label_config(args)
    model = load_model(args.model)
    if len(outputs) > 1:
        os.makedirs(args.output, exist_ok=True)
    failed = 0
    for path, out in zip(args.input, outputs):
        try:
            cap = read_c3d(path)
            raw = cap.raw_take()
            labeled = label_take(raw, model, config)
            ext = os.path.splitext(out)[1].lower()
            if ext == ".npz":
                write_labeled_npz(out, raw, labeled)
            elif ext == ".trc":
                write_trc(out, model.marker_names, labeled.markers, cap.rate)
            elif args.markers_only:
                write_c3d(out, model.marker_names, labeled.markers, cap.rate)
            else:
                _write_labeled_c3d(out, path, cap, labeled)
        except (ValueError, OSError) as e:
            if len(outputs) == 1:
                raise
            print(f"romo label: {path}: {e} (nothing written)", file=sys.stderr)
            failed += 1
            continue
        seen = (labeled.point_labels >= 0).mean() if len(labeled.point_labels) else 0.0
        mean = labeled.mean_confidence
        confidence = "" if math.isnan(mean) else f", mean confidence {mean:.2f}"
        print(f"{out}: {cap.n_frames} frames, {len(raw.points)} points, {100 * seen:.1f}% labeled{confidence}")
        doubt = labeling_doubt(labeled)
        if doubt:
            print(f"romo label: warning: {path}: {doubt}", file=sys.stderr)
    if failed:
        print(f"romo label: {failed} of {len(outputs)} inputs failed", file=sys.stderr)
    return 1 if failed else 0


def _eval_label(args: argparse.Namespace) -> int:
    import pathlib

    from romo.data import shared_data_dir
    from romo.eval.label_eval import (ABLATIONS, BASELINE, adaptation_seed_scores, evaluate, format_per_take,
                                      format_seed_scores, format_table, held_out_takes)
    from romo.labeling.model import load_model

    data = pathlib.Path(args.data) if args.data else shared_data_dir()
    if data is None:
        raise ValueError("data not found: pass --data or set ROMO_SHARED_DATA")
    model = load_model(args.model)
    baseline = load_model(args.baseline) if args.baseline else None
    template, by_profile = held_out_takes(data, args.profiles, args.takes, args.frames,
                                          procedural_fingers=args.procedural_fingers)
    fingers = "" if args.procedural_fingers == 0 else f", procedural fingers with probability {args.procedural_fingers:g}"
    for profile, takes in by_profile.items():
        print(f"# held-out split, profile {profile}: {len(takes)} takes x {args.frames} frames "
              f"({sum(len(t.points) for t in takes)} points){fingers}")
        results = evaluate(model, takes, template.layout.parts, ABLATIONS, per_take=True)
        if baseline is not None:
            results.update(evaluate(baseline, takes, template.layout.parts, BASELINE))
        print(format_table(results))
        print(format_per_take(results, next(iter(ABLATIONS))), flush=True)
        if args.adaptation_seeds:
            seeds = adaptation_seed_scores(model, takes, template.layout.parts, args.adaptation_seeds)
            print(format_seed_scores(seeds), flush=True)
    return 0


def _eval_select(args: argparse.Namespace) -> int:
    import pathlib

    from romo.data import shared_data_dir
    from romo.eval.label_eval import check_grasps, full_labels, pooled_f1, selection_takes
    from romo.labeling.model import load_model

    data = pathlib.Path(args.data) if args.data else shared_data_dir()
    if data is None:
        raise ValueError("data not found: pass --data or set ROMO_SHARED_DATA")
    if args.takes < 1 or args.frames < 1:
        raise ValueError(f"--takes and --frames: expected >= 1, got {args.takes} and {args.frames}")
    first = ([16] if args.takes > 16 else []) if args.first is None else args.first
    if not all(0 < n <= args.takes for n in first):
        raise ValueError(f"--first: expected counts in 1..{args.takes} (--takes), got {first}")
    try:
        grasps = tuple(int(x) for x in args.grasp_takes.split(":"))
    except ValueError:
        grasps = ()
    if len(grasps) != 2:
        raise ValueError(f"--grasp-takes: expected A:B (two integers), got {args.grasp_takes!r}")
    check_grasps(grasps)
    model = load_model(args.model)
    print(f"# training-split selection sets, full configuration: {args.takes} takes x {args.frames} frames each, "
          f"production and grab alternating, grasps from ManipNet takes {grasps[0]}..{grasps[1] - 1} per side "
          "(procedural fingers: as drawn with all six); body / hand F1 (x100)")
    for fingers in args.fingers:
        pred, true = [], []
        for seed in args.seeds:
            template, takes = selection_takes(data, fingers, seed, args.takes, args.frames, grasps)
            labels = full_labels(model, takes, template.layout.parts)
            for n in sorted(set(first) | {args.takes}):
                body, hand = pooled_f1(labels[:n], [t.labels for t in takes[:n]], template.layout.parts)
                print(f"{fingers}, seeds {seed} + i, {n} takes: {100 * body:.2f} / {100 * hand:.2f}", flush=True)
            pred += labels
            true += [t.labels for t in takes]
        body, hand = pooled_f1(pred, true, template.layout.parts)
        print(f"{fingers}, pooled over {len(pred)} takes: {100 * body:.3f} / {100 * hand:.3f}", flush=True)
    return 0


def _bundle(args: argparse.Namespace) -> int:
    import json

    from romo.labeling.model import LabelingModel

    info = json.loads(args.info) if args.info else {}
    model = LabelingModel.from_checkpoints(info, aligner=args.aligner, segmenter=args.segmenter, body=args.body,
                                           hand=args.hand, hand_aligner=args.hand_aligner, whole=args.whole)
    model.save(args.output)
    print(f"{args.output}: {', '.join(n for n in model.NETS if getattr(model, n) is not None)}")
    return 0


def _info(args: argparse.Namespace) -> int:
    from romo.info import summarise

    for path in args.files:
        print(summarise(path))
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The `romo` argument parser: demo, synth, train, eval, label, info."""
    parser = argparse.ArgumentParser(prog="romo", description="Label and solve raw optical motion capture.")
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="label a synthetic take with the default model and score it against its truth")
    demo.add_argument("--frames", type=int, default=1200, help="frames in the synthetic take, 120 Hz (default 1200)")
    demo.add_argument("-o", "--output", help="also write the labeled take to this C3D file")
    demo.add_argument("--seed", type=int, default=0)
    demo.set_defaults(func=_demo)

    synth = sub.add_parser("synth", help="make a synthetic take (ground truth + raw point cloud) from real motion")
    synth.add_argument("--body", required=True, help="body motion: a BVH of the Bandai rig, or an AMASS .npz")
    synth.add_argument("--body-unit", default="cm", help="unit of the body BVH (default cm)")
    synth.add_argument("--left-hand", help="ManipNet left-hand BVH (default: procedural fingers)")
    synth.add_argument("--right-hand", help="ManipNet right-hand BVH (default: procedural fingers)")
    synth.add_argument("--template", help="template .npz (default: the built-in one)")
    synth.add_argument("--profile", default="production", choices=["production", "grab", "clean"])
    synth.add_argument("--occlusion", help="folder with front_waist.npz and ten_finger.npz (default: $ROMO_SHARED_DATA/occlusion)")
    synth.add_argument("--rate", type=float, default=120.0, help="output frame rate, Hz (default 120)")
    synth.add_argument("--speed", type=float, default=1.0, help="play the motion this much faster")
    synth.add_argument("--frames", type=int, help="loop or cut the motion to this many frames")
    synth.add_argument("--seed", type=int, default=0)
    synth.add_argument("-o", "--output", required=True, help="the take to write (.npz)")
    synth.set_defaults(func=_synth)

    train = sub.add_parser("train", help="train a network on synthetic takes made on the fly")
    train.add_argument("what", choices=["aligner", "segmenter", "body", "hand", "hand_aligner", "labeler"],
                       help="which network: the staged model's aligner, segmenter, body or hand net, or labeler (one net over all 73 labels)")
    train.add_argument("--out", required=True, help="folder for checkpoint.pt and config.json (resumed when present)")
    train.add_argument("--data", help="the shared data folder (default: $ROMO_SHARED_DATA or ../shared/data)")
    train.add_argument("--steps", type=int, default=20000)
    train.add_argument("--lr", type=float, default=1e-3, help="Adam learning rate")
    train.add_argument("--weight-decay", type=float, default=0.0,
                       help="AdamW's decoupled weight decay (0, the default: Adam without it)")
    train.add_argument("--dropout", type=float, default=0.0,
                       help="share of each block's residual output zeroed in training (default 0)")
    train.add_argument("--batch-frames", type=int, default=32)
    train.add_argument("--width", type=int, default=64)
    train.add_argument("--depth", type=int, default=2)
    train.add_argument("--profile", default="production", choices=["production", "grab", "clean", "mixed"],
                       help="corruption profile of the training takes (mixed: production and grab alternate)")
    train.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    train.add_argument("--grad-clip", type=float, default=1.0, help="clip gradients to this norm (0: no clipping)")
    train.add_argument("--hand-noise-deg", type=float, default=3.0, help="hand task: std of the hand frame's rotation error, degrees")
    train.add_argument("--body-finger-share", type=float, default=0.02,
                       help="body task: share of finger points kept in its clouds, as nulls (1: whole clouds)")
    train.add_argument("--hand-wrist-share", type=float, default=0.0,
                       help="hand task: probability of keeping each of the hand's wrist and hand-back markers, as nulls")
    train.add_argument("--hand-ghost-share", type=float, default=0.5,
                       help="hand task: share of the ghosts near the hand kept in its clouds")
    train.add_argument("--hand-wrist-labels", action="store_true",
                       help="hand task: label the hand's wrist and hand-back markers too (4 more labels)")
    train.add_argument("--hand-takes", type=int, default=4,
                       help="ManipNet takes per hand side that fingers are drawn from (the training split has 6)")
    train.add_argument("--procedural-fingers", type=float, default=0.0,
                       help="probability that a take's hand moves procedurally instead (romo.synth.motion.procedural_fingers)")
    train.add_argument("--hand-mirror", action="store_true",
                       help="fingers also move by the other side's ManipNet takes, mirrored")
    train.add_argument("--finger-mix", type=float, default=0.0,
                       help="probability that a hand moved by a take has each finger start at a frame of its own")
    train.add_argument("--finger-flex-deg", type=float, default=0.0,
                       help="largest extra flexion, degrees, of the fingers of a hand moved by a take "
                       "(romo.synth.motion.flex_fingers: a grip offset for the hand plus half that per joint)")
    train.add_argument("--init-from", help="start from this checkpoint's weights (same task and size), or from the "
                       "task's net of a labeling model such as romo/models/labeler_default.pt: fine-tuning")
    train.add_argument("--hand-frame", default="wrist", choices=["wrist", "own", "body"],
                       help="hand net: hand frames from the wrist markers, their rotation with each hand centred on itself (own: for a hand aligner), or the aligned body frame (see docs/labeling.md)")
    train.add_argument("--hand-placement", type=float, help="actors' hand-marker placement noise, metres (default: the template's)")
    train.add_argument("--align", default="teacher", choices=["teacher", "none"],
                       help="undo the true root rotation (teacher) or learn yaw invariance (none)")
    train.add_argument("--val-split", default="train", choices=["train", "unused-grasps", "held-out"],
                       help="motions of the validation takes: the training split's (in takes of their own seeds), its "
                            "ManipNet grasps beyond --hand-takes, or the held-out split (monitoring only either way)")
    train.add_argument("--seed", type=int, default=0)
    train.add_argument("--no-resume", action="store_true", help="start afresh even if a checkpoint exists")
    train.set_defaults(func=_train)

    ev = sub.add_parser("eval", help="measure romo on data")
    ev_sub = ev.add_subparsers(dest="what", required=True)
    evt = ev_sub.add_parser("tracklets", help="tracklet purity on labeled C3D captures shuffled into raw clouds")
    evt.add_argument("files", nargs="+", help="labeled .c3d captures")
    from romo.labeling.tracklets import WORLD_TH_POS, TrackletConfig  # defaults shown as the labeler uses them

    evt.add_argument("--window-s", type=float, default=TrackletConfig.window_s, help="edge window in seconds (default 1/60)")
    evt.add_argument("--th-pos", type=float, default=WORLD_TH_POS,
                     help="position threshold in metres (default 0.06, for world positions alone; the labeler "
                          "measures its own in a frame that follows the body)")
    evt.add_argument("--seed", type=int, default=0)
    evt.set_defaults(func=_eval_tracklets)
    evl = ev_sub.add_parser("label", help="label F1 and accuracy on held-out synthetic takes, with ablations")
    evl.add_argument("--model", help="a labeling model (default: the one shipped with romo)")
    evl.add_argument("--baseline", help="a single-network labeling model to compare in the same run (SOMA-like row)")
    evl.add_argument("--data", help="the shared data folder (default: $ROMO_SHARED_DATA)")
    evl.add_argument("--profiles", nargs="+", default=["production", "grab"])
    evl.add_argument("--takes", type=int, default=4)
    evl.add_argument("--frames", type=int, default=600)
    evl.add_argument("--procedural-fingers", type=float, default=0.0,
                     help="probability that a hand moves procedurally (open, fist, point, pinch) instead of by a "
                          "held-out ManipNet grasp: labeling of finger motions beyond grasps")
    evl.add_argument("--adaptation-seeds", type=int, nargs="+", metavar="SEED",
                     help="also the full row with the hand net's adaptation drawn by each seed, and their mean "
                          "(the draws move hard takes' hand F1 by a few points; 0 is the table's)")
    evl.set_defaults(func=_eval_label)

    evs = ev_sub.add_parser("select", help="body / hand F1 on the training-split sets releases are chosen on "
                            "(never the held-out split)")
    from romo.eval.label_eval import SELECTION_FINGERS, SELECTION_SEEDS

    evs.add_argument("--model", help="a labeling model (default: the one shipped with romo)")
    evs.add_argument("--data", help="the shared data folder (default: $ROMO_SHARED_DATA)")
    evs.add_argument("--fingers", nargs="+", default=list(SELECTION_FINGERS), choices=list(SELECTION_FINGERS),
                     help="grasps: training-split ManipNet takes (--grasp-takes); procedural: open, fist, point, pinch")
    evs.add_argument("--seeds", nargs="+", type=int, default=list(SELECTION_SEEDS),
                     help="one set per seed: takes seed + i")
    evs.add_argument("--takes", type=int, default=32, help="takes per set")
    evs.add_argument("--first", nargs="*", type=int, default=None,
                     help="also score the first n takes of each set (default: 16, the 16-take sets, when --takes is more)")
    evs.add_argument("--frames", type=int, default=600)
    evs.add_argument("--grasp-takes", default="0:4",
                     help="A:B, the training split's ManipNet takes A..B-1 per side (name order) the grasp sets' fingers "
                          "move by: 0:4 (default) are those `--hand-takes 4` trains on, 4:6 the two it never sees")
    evs.set_defaults(func=_eval_select)

    lab = sub.add_parser("label", help="label raw C3D captures (writes labeled C3D, TRC or npz)")
    lab.add_argument("input", nargs="+", help="C3D files (only read)")
    lab.add_argument("-o", "--output", required=True,
                     help="for one input: a .c3d, .trc or .npz file (npz: the markers with every input point, its "
                          "label and confidence) or a folder; for several: a folder, made if missing")
    lab.add_argument("--format", help="c3d (default), trc or npz: the files written into an output folder")
    lab.add_argument("--markers-only", action="store_true",
                     help="a C3D output holds the labeled markers alone (default: the input with its trajectories "
                          "replaced by the labeled markers and the points left unlabeled; its analog channels, "
                          "events, force platforms, model outputs, first frame and other parameters kept)")
    lab.add_argument("--model", help="a labeling model (default: the one shipped with romo)")
    lab.add_argument("--single-frame", action="store_true", help="no tracklets: every point labeled alone")
    lab.add_argument("--no-features", action="store_true", help="tracklets from positions only (lambda = 0)")
    lab.add_argument("--no-rigid", action="store_true",
                     help="no rigid check (labels against the take's rigid marker distances)")
    lab.add_argument("--q", type=float, help="order of the L-q pooling over a tracklet (default 0: voting)")
    lab.add_argument("--no-follow", action="store_true",
                     help="track in world positions, not in frames that follow the body and each hand")
    lab.add_argument("--no-turn-guard", action="store_true",
                     help="keep the body aligner's rotations where they jump (no second opinion from the body net)")
    from romo.labeling.adaptation import HandAdaptation
    from romo.labeling.pipeline import LabelConfig

    lab.add_argument("--no-hand-adaptation", action="store_true",
                     help="one pass: the hand net as shipped, not adapted to each take (faster; default: a second "
                          "pass with a copy of the hand net adapted on the first pass's labels)")
    lab.add_argument("--adaptation-rounds", type=int, metavar="N",
                     help="times the hand net is adapted, each time on the labels of the pass the last round's net "
                          f"gave, each followed by a pass (default {HandAdaptation.rounds})")
    lab.add_argument("--batch-frames", type=int, default=LabelConfig.batch_frames,
                     help=f"frames per network batch (default {LabelConfig.batch_frames})")
    lab.add_argument("--workers", type=int, default=None,
                     help="network batches run side by side, single-threaded each (default: torch's thread count; "
                          "1 when several processes label at once)")
    lab.set_defaults(func=_label)

    bun = sub.add_parser("bundle", help="bundle `romo train` checkpoints into one labeling model file")
    for net in ("aligner", "segmenter", "body", "hand", "hand_aligner"):
        bun.add_argument(f"--{net.replace('_', '-')}", help=f"the {net} checkpoint")
    bun.add_argument("--whole", help="a `romo train labeler` checkpoint (single-network model instead of the staged nets)")
    bun.add_argument("--info", help="JSON object of metadata to store (commands, data split...)")
    bun.add_argument("-o", "--output", required=True)
    bun.set_defaults(func=_bundle)

    info = sub.add_parser("info", help="summarise takes and captures (.npz take, .c3d, .bvh)")
    info.add_argument("files", nargs="+")
    info.set_defaults(func=_info)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Runs `romo` with argv; returns the exit status (1 and a message on bad input, no traceback)."""
    args = build_parser().parse_args(argv)
    frames = getattr(args, "frames", None)
    if frames is not None and frames < 1:
        print("romo: --frames must be >= 1", file=sys.stderr)
        return 2
    try:
        return args.func(args)
    except (ValueError, OSError, ImportError) as e:  # bad input: say what, no traceback
        print(f"romo {args.command}: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
