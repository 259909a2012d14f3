"""`romo eval label`: label accuracy on held-out synthetic takes, with ablations."""
from __future__ import annotations

import dataclasses
import pathlib

import numpy as np

from romo.eval.metrics import label_scores
from romo.label.pipeline import LabelConfig, label_take
from romo.takes import RawTake

ABLATIONS = {
    "full (tracklets, features, q=1)": LabelConfig(),
    "without tracklets (single frame)": LabelConfig(use_tracklets=False),
    "without the feature term (lambda=0)": LabelConfig(use_features=False),
    "q=0 (voting)": dataclasses.replace(LabelConfig(), tracklets=dataclasses.replace(LabelConfig().tracklets, q=0.0)),
    "q=2": dataclasses.replace(LabelConfig(), tracklets=dataclasses.replace(LabelConfig().tracklets, q=2.0)),
}


def evaluate(net, marker_names, takes, parts: np.ndarray, configs=ABLATIONS, aligner=None) -> dict[str, dict[str, dict[str, float]]]:
    """{config name: {'body'|'hands'|'all': label_scores}} over the points of all takes."""
    body = np.nonzero(parts == 0)[0]
    hands = np.nonzero(parts > 0)[0]
    out = {}
    for name, cfg in configs.items():
        pred, true = [], []
        for take in takes:
            lt = label_take(RawTake(take.points, take.offsets, take.rate), net, marker_names, cfg, aligner)
            pred.append(lt.point_labels)
            true.append(take.labels)
        p, t = np.concatenate(pred), np.concatenate(true)
        out[name] = {"body": label_scores(p, t, body), "hands": label_scores(p, t, hands), "all": label_scores(p, t)}
    return out


def format_table(results) -> str:
    """The results as a text table (x100), body and hands apart."""
    head = f"{'configuration':40s} {'body F1':>8s} {'body acc':>9s} {'hand F1':>8s} {'hand acc':>9s} {'macro F1':>9s}"
    lines = [head, "-" * len(head)]
    for name, r in results.items():
        lines.append(f"{name:40s} {100 * r['body']['f1']:8.2f} {100 * r['body']['accuracy']:9.2f} "
                     f"{100 * r['hands']['f1']:8.2f} {100 * r['hands']['accuracy']:9.2f} {100 * r['all']['macro_f1']:9.2f}")
    return "\n".join(lines)


def held_out_takes(data_dir: pathlib.Path, profile: str, n_takes: int, frames: int, seed: int = 12345):
    """Synthetic takes from the held-out motions only."""
    from romo.train.loop import TakeSource

    source = TakeSource(data_dir, held_out=True)
    return source.template, [source.take(seed + i, profile, frames) for i in range(n_takes)]
