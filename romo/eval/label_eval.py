"""`romo eval label`: label accuracy on held-out synthetic takes, with ablations; `romo eval
select`: the full configuration on the training-split sets that releases are chosen on.

The networks run once per take and network configuration (LabelConfig.network_stages);
the ablations of the stages after them (thumb-side test, tracklets and how they
follow the parts, labels) work on
the same confidences and features (labels_from_confidences), so those rows differ
by those stages alone. The rows without steady rotations, without the turn guard, with
every routed point in the hand nets, without the wrist routing and without the refitted
hand frames change network stages, so each costs one more pass (the wrist routing's is
the full model's again unless the hand net has wrist labels). With the hand net's adaptation
to the take (LabelConfig.hand_adaptation, the default), a network configuration's
confidences are those of the last pass, whose hand net is adapted on the labels of
the first pass under the labeling stage of the first row with that configuration (the
full row's, for every row in ABLATIONS), and again on those of each pass after it
(HandAdaptation.rounds): the rows that change the labeling stage alone
share those confidences, so that they differ from the full row by their stage in the
final pass alone, and the row without the adaptation is that first pass. The
adaptation's steps draw their clouds at random, and adaptation_seed_scores gives the full
row under several draws (`romo eval label --adaptation-seeds`). The SOMA-like
baseline (one net over whole, unaligned clouds, single frame) is a separate model,
evaluated on the same takes.
"""
from __future__ import annotations

import dataclasses
import functools
import pathlib

import numpy as np

from romo.eval.metrics import label_scores
from romo.labeling.adaptation import HandClouds, adapted_model
from romo.labeling.networks import BodyStages
from romo.labeling.pipeline import LabelConfig, labels_from_confidences, network_confidences
from romo.takes import RawTake
from romo.train.split import TRAINING_GRASPS

_FULL = LabelConfig()
ABLATIONS = {
    "full (tracklets, features, q=0)": _FULL,
    "without tracklets (single frame)": dataclasses.replace(_FULL, use_tracklets=False),
    "without the feature term (lambda=0)": dataclasses.replace(_FULL, use_features=False),
    "q=1": dataclasses.replace(_FULL, tracklets=dataclasses.replace(_FULL.tracklets, q=1.0)),
    "q=2": dataclasses.replace(_FULL, tracklets=dataclasses.replace(_FULL.tracklets, q=2.0)),
    "tracked in world positions (6 cm, 3 mm, one window)": dataclasses.replace(_FULL, tracklets=dataclasses.replace(
        _FULL.tracklets, follow_body=False, follow_hands=False, th_pos=0.06, th_pos_hand=0.003, window_growth=0.0,
        hand_window_s=None)),
    "fingers tracked in the body's window (1/60 s, 12 mm)": dataclasses.replace(_FULL, tracklets=dataclasses.replace(
        _FULL.tracklets, hand_window_s=None, th_pos_hand=0.012)),
    "fingers' ambiguous links kept (no split)": dataclasses.replace(_FULL, tracklets=dataclasses.replace(
        _FULL.tracklets, hand_split_ratio=None)),
    "parts not kept along chains (each point's own)": dataclasses.replace(_FULL, tracklets=dataclasses.replace(
        _FULL.tracklets, part_keep_speed=None)),
    "hands followed by their labels alone (no matching)": dataclasses.replace(_FULL, tracklets=dataclasses.replace(
        _FULL.tracklets, hand_match_radius=0.0)),
    "one threshold over the edge window (no growth)": dataclasses.replace(_FULL, tracklets=dataclasses.replace(
        _FULL.tracklets, window_growth=0.0)),
    "without the rigid check": dataclasses.replace(_FULL, rigid=None),
    "rigid check without votes (all frames, every pair)": dataclasses.replace(
        _FULL, rigid=dataclasses.replace(_FULL.rigid, use_votes=False)),
    "rigid check fills from unlabeled points only": dataclasses.replace(
        _FULL, rigid=dataclasses.replace(_FULL.rigid, fill_from_unchecked=False)),
    "rigid check fills as before (3 partners, no misfits)": dataclasses.replace(
        _FULL, rigid=dataclasses.replace(_FULL.rigid, fill_partners=3, fill_from_misfits=False)),
    "rigid check: no finger-labeled point to a body label": dataclasses.replace(
        _FULL, rigid=dataclasses.replace(_FULL.rigid, relabel_within=0.0)),
    "rigid check: strict fits take missing labels only": dataclasses.replace(
        _FULL, rigid=dataclasses.replace(_FULL.rigid, relabel_held=False)),
    "rigid check: strict fits move finger labels only": dataclasses.replace(
        _FULL, rigid=dataclasses.replace(_FULL.rigid, relabel_body=False)),
    "rigid check as in the twenty-second release": dataclasses.replace(
        _FULL, rigid=dataclasses.replace(_FULL.rigid, relabel_held=False, relabel_body=False, sure_pairs=0.0)),
    "rigid check: sure-vote pairs below 4 partners": dataclasses.replace(
        _FULL, rigid=dataclasses.replace(_FULL.rigid, sure_partners=4)),
    "rigid check: no pairs learned from sure votes": dataclasses.replace(
        _FULL, rigid=dataclasses.replace(_FULL.rigid, sure_pairs=0.0)),
    "rigid check without the side check": dataclasses.replace(
        _FULL, rigid=dataclasses.replace(_FULL.rigid, side_check=False)),
    "without the continuity check": dataclasses.replace(_FULL, continuity=None),
    "continuity check after the rigid check only": dataclasses.replace(
        _FULL, continuity=dataclasses.replace(_FULL.continuity, before_rigid=False)),
    "continuity check: unpredicted labels kept": dataclasses.replace(
        _FULL, continuity=dataclasses.replace(_FULL.continuity, take_unpredicted=False)),
    "tracklets ranked by votes, not share (RoMo's order)": dataclasses.replace(
        _FULL, tracklets=dataclasses.replace(_FULL.tracklets, share_prior_s=None)),
    "conflicts per whole tracklet (not split)": dataclasses.replace(
        _FULL, tracklets=dataclasses.replace(_FULL.tracklets, split_conflicts=False)),
    "with the thumb-side test (wrist pairs)": dataclasses.replace(_FULL, resolve_sides=True),
    "without steady rotations (aligners)": dataclasses.replace(_FULL, hand_steady_s=0.0, body_steady_s=0.0),
    "without the turn guard (body aligner)": dataclasses.replace(_FULL, turn_guard=None),
    "hand nets see every routed point": dataclasses.replace(_FULL, hand_drop_sure_other=False),
    "hand nets see no unrouted wrist marker": dataclasses.replace(_FULL, hand_wrist_weight=0.0),
    "hand frames not refitted (the hand aligner's)": dataclasses.replace(_FULL, hand_refit=None),
    "hand net not adapted to the take (one pass)": dataclasses.replace(_FULL, hand_adaptation=None),
}
BASELINE = {"SOMA-like: one net, no align/segment, single frame": dataclasses.replace(_FULL, use_tracklets=False)}


def evaluate(model, takes, parts: np.ndarray, configs=ABLATIONS, per_take: bool = False) -> dict[str, dict]:
    """{config name: {'body'|'hands'|'all': label_scores}} over the points of all takes
    (SynthTake with true labels); parts: (N,) part id of each label (0 body, 1/2 hands).
    per_take: also {config name: {'takes': [{'body'|'hands': label_scores} per take]}}, to
    show how much the takes differ (a few hard takes move the pooled figures)."""
    body = np.nonzero(parts == 0)[0]
    hands = np.nonzero(parts > 0)[0]
    pred = {name: [] for name in configs}
    true = []
    for take in takes:
        for name, labels in take_labels(model, take, parts, configs).items():
            pred[name].append(labels)
        true.append(take.labels)
    t = np.concatenate(true)
    out = {}
    for name in configs:
        p = np.concatenate(pred[name])
        out[name] = _part_scores(p, t, body, hands)
        if per_take:
            out[name]["takes"] = [{"body": label_scores(pi, ti, body), "hands": label_scores(pi, ti, hands)}
                                  for pi, ti in zip(pred[name], true)]
    return out


def _part_scores(pred: np.ndarray, true: np.ndarray, body: np.ndarray, hands: np.ndarray) -> dict:
    return {"body": label_scores(pred, true, body), "hands": label_scores(pred, true, hands),
            "all": label_scores(pred, true)}


def adaptation_seed_scores(model, takes, parts: np.ndarray, seeds, config: LabelConfig = _FULL) -> dict[int, dict]:
    """{seed: {'body'|'hands'|'all': label_scores}} of config's labels over the points of all
    takes (SynthTake with true labels), the hand net adapted to each take with its steps'
    clouds drawn by that seed (HandAdaptation.seed; config's own seed gives evaluate's
    figures for config). The draws alone move a hard take's hand F1 by a few points (the
    model card), so a margin smaller than their spread says little. Each take's first
    pass runs once; each seed costs the adaptation's rounds and their passes. parts: (N,) part id
    of each label (0 body, 1/2 hands)."""
    seeds = list(seeds)
    adaptation = config.hand_adaptation if model.staged else None
    if adaptation is None or not seeds:
        raise ValueError("adaptation seeds: expected a staged model, a config with hand_adaptation and at least "
                         f"one seed, got staged={model.staged}, hand_adaptation={config.hand_adaptation}, seeds={seeds}")
    draws = {s: dataclasses.replace(adaptation, seed=s) for s in seeds}  # HandAdaptation checks each seed
    names = tuple(model.marker_names)
    pred = {s: [] for s in draws}
    for take in takes:
        raw = RawTake(take.points, take.offsets, take.rate)
        first = _first_pass(model, raw, config, parts)
        for s, draw in draws.items():
            c, f = _adapted_passes(model, raw, config, parts, first, draw)
            pred[s].append(labels_from_confidences(raw, c, f, names, config, parts).point_labels)
    t = np.concatenate([take.labels for take in takes])
    body, hands = np.nonzero(parts == 0)[0], np.nonzero(parts > 0)[0]
    return {s: _part_scores(np.concatenate(pred[s]), t, body, hands) for s in draws}


def format_seed_scores(results: dict[int, dict]) -> str:
    """One line per part: F1 (x100) under each adaptation seed (adaptation_seed_scores) and their mean."""
    seeds = " ".join(str(s) for s in results)
    lines = []
    for part, key in (("body", "body"), ("hand", "hands")):
        f1 = [100 * r[key]["f1"] for r in results.values()]
        lines.append(f"full row over adaptation seeds {seeds}, {part} F1: " + " ".join(f"{v:.2f}" for v in f1)
                     + f" (mean {np.mean(f1):.2f})")
    return "\n".join(lines)


def take_labels(model, take, parts: np.ndarray, configs=ABLATIONS) -> dict[str, np.ndarray]:
    """{config name: (P,) predicted point labels of one SynthTake}; the networks run once per
    network configuration (LabelConfig.network_stages); parts: (N,) part id of each label."""
    raw = RawTake(take.points, take.offsets, take.rate)
    names = tuple(model.marker_names)
    runs, out = {}, {}
    for name, cfg in configs.items():
        key = cfg.network_stages()
        if key not in runs:
            runs[key] = _network_run(model, raw, cfg, parts, runs)
        conf, feats = runs[key]
        out[name] = labels_from_confidences(raw, conf, feats, names, cfg, parts).point_labels
    return out


def _network_run(model, raw: RawTake, cfg: LabelConfig, parts: np.ndarray, runs: dict):
    """(confidences, features) of a take under cfg's network stages, as label_take's last
    pass gives them: with cfg.hand_adaptation (and a staged model), the last pass, with
    the hand net adapted on the labels cfg gives on the first (and on each later pass's,
    _adapted_passes); that first pass is also
    kept in runs under its own network stages (the row without adaptation)."""
    adaptation = cfg.hand_adaptation if model.staged else None
    if adaptation is None:
        return network_confidences(model, raw, cfg)
    first = _first_pass(model, raw, cfg, parts)
    runs.setdefault(dataclasses.replace(cfg, hand_adaptation=None).network_stages(), first[:2])
    return _adapted_passes(model, raw, cfg, parts, first, adaptation)


def _first_pass(model, raw: RawTake, cfg: LabelConfig, parts: np.ndarray):
    """(confidences, features, hand clouds, point labels under cfg, body stages) of the pass
    without the adaptation, as label_take's first pass gives them (cfg.hand_adaptation set)."""
    clouds = HandClouds(raw.n_frames, cfg.hand_adaptation.max_frames)
    stages = BodyStages(cfg.hand_adaptation.reuse_frames)
    conf, feats = network_confidences(model, raw, dataclasses.replace(cfg, hand_adaptation=None), clouds, stages)
    labels = labels_from_confidences(raw, conf, feats, tuple(model.marker_names), cfg, parts).point_labels
    return conf, feats, clouds, labels, stages


def _adapted_passes(model, raw: RawTake, cfg: LabelConfig, parts: np.ndarray, first, adaptation):
    """(confidences, features) of the last pass with the hand net adapted (adaptation, its
    rounds) on a _first_pass's clouds and labels, reusing its body stages as label_take
    does; the first pass's own when nothing was adapted. parts: (N,) part id of each label."""
    conf, feats, clouds, labels, stages = first
    for round_ in range(adaptation.rounds):
        adapted = adapted_model(model, clouds, labels, adaptation)
        if adapted is model:
            break
        model = adapted
        conf, feats = network_confidences(model, raw, cfg, None, stages)
        if round_ < adaptation.rounds - 1:
            labels = labels_from_confidences(raw, conf, feats, tuple(model.marker_names), cfg, parts).point_labels
    return conf, feats


def format_table(results) -> str:
    """The results as a text table (x100), body and hands apart."""
    head = f"{'configuration':52s} {'body F1':>8s} {'body acc':>9s} {'hand F1':>8s} {'hand acc':>9s} {'macro F1':>9s}"
    lines = [head, "-" * len(head)]
    for name, r in results.items():
        lines.append(f"{name:52s} {100 * r['body']['f1']:8.2f} {100 * r['body']['accuracy']:9.2f} "
                     f"{100 * r['hands']['f1']:8.2f} {100 * r['hands']['accuracy']:9.2f} {100 * r['all']['macro_f1']:9.2f}")
    return "\n".join(lines)


def format_per_take(results, name: str) -> str:
    """One line per part: the F1 (x100) of each take under configuration `name`
    (evaluate with per_take=True)."""
    takes = results[name]["takes"]
    return "\n".join(f"per take, {name}, {part} F1: " + " ".join(f"{100 * r[key]['f1']:.2f}" for r in takes)
                     for part, key in (("body", "body"), ("hand", "hands")))


def held_out_takes(data_dir: pathlib.Path, profiles, n_takes: int, frames: int, seed: int = 12345,
                   procedural_fingers: float = 0.0):
    """(template, {profile: takes}): synthetic takes from the held-out motions only (one
    heading per take), the motions read once for all profiles. procedural_fingers: the
    probability that a take's hand moves procedurally (romo.synth.motion.procedural_fingers:
    open, fist, point and pinch poses) instead of by a held-out ManipNet take (grasps)."""
    from romo.train.loop import TakeSource

    source = TakeSource(data_dir, held_out=True, procedural_fingers=procedural_fingers)
    return source.template, {p: [source.take(seed + i, p, frames) for i in range(n_takes)] for p in profiles}


# The training-split sets every release since the eleventh was chosen on (docs/model_history.md):
# takes seed + i, production and grab alternating, fingers from the first four ManipNet
# grasps per side or procedural (the procedural sets drawn with all six grasp takes per
# side, as when they were first made: the count changes the random draws).
SELECTION_SEEDS = (424242, 616161)
SELECTION_FINGERS = {"grasps": 0.0, "procedural": 1.0}  # probability of procedural fingers
SELECTION_GRASPS = (0, 4)


def check_grasps(grasps) -> None:
    """ValueError unless grasps is (a, b) with 0 <= a < b <= TRAINING_GRASPS."""
    if not (len(grasps) == 2 and 0 <= grasps[0] < grasps[1] <= TRAINING_GRASPS):
        raise ValueError(f"grasps: expected (a, b) with 0 <= a < b <= {TRAINING_GRASPS}, got {tuple(grasps)}")


def selection_takes(data_dir: pathlib.Path, fingers: str, seed: int, n_takes: int, frames: int = 600,
                    grasps: tuple[int, int] = SELECTION_GRASPS):
    """(template, takes): the training-split selection set `fingers` ('grasps' or
    'procedural') of seed: takes seed + i, i < n_takes, profile production for even i and
    grab for odd, at most `frames` frames each. grasps (a, b), for 'grasps' only: the
    fingers move by the training split's ManipNet takes a..b-1 per side, in name order
    (the default (0, 4) is what `--hand-takes 4` trains on; (4, 6) are the two such a run
    never saw)."""
    if fingers not in SELECTION_FINGERS:
        raise ValueError(f"selection_takes: fingers expected one of {sorted(SELECTION_FINGERS)}, got {fingers!r}")
    if n_takes < 1 or frames < 1:
        raise ValueError(f"selection_takes: expected n_takes >= 1 and frames >= 1, got {n_takes} and {frames}")
    check_grasps(grasps)
    source = _selection_source(pathlib.Path(data_dir).resolve(), fingers, tuple(grasps))
    return source.template, [source.take(seed + i, ("production", "grab")[i % 2], frames) for i in range(n_takes)]


@functools.lru_cache(maxsize=2)
def _selection_source(data_dir: pathlib.Path, fingers: str, grasps: tuple[int, int]):
    """The TakeSource of a selection set, kept for the next seed (reading and retargeting
    the motions takes seconds; TakeSource.take is a pure function of its seed)."""
    from romo.train.loop import TakeSource

    # the procedural sets keep all six grasps: their draws are as they were made
    return TakeSource(data_dir, held_out=False, hand_takes=grasps if fingers == "grasps" else TRAINING_GRASPS,
                      procedural_fingers=SELECTION_FINGERS[fingers])


def full_labels(model, takes, parts: np.ndarray) -> list[np.ndarray]:
    """Each take's predicted point labels (P,) under the full configuration (LabelConfig()),
    as evaluate gives them; parts: (N,) part id of each label."""
    return [take_labels(model, take, parts, {"full": _FULL})["full"] for take in takes]


def pooled_f1(pred: list[np.ndarray], true: list[np.ndarray], parts: np.ndarray) -> tuple[float, float]:
    """(body F1, hand F1), fractions in [0, 1], over the points of all the takes together;
    pred, true: per take (P_i,) int point labels, -1 for a ghost; parts: (N,) part id of
    each label (0 body, 1/2 hands)."""
    p, t = np.concatenate(pred), np.concatenate(true)
    return (label_scores(p, t, np.nonzero(parts == 0)[0])["f1"], label_scores(p, t, np.nonzero(parts > 0)[0])["f1"])
