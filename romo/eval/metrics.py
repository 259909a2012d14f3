"""Label and tracklet metrics.

Definitions (every point of every frame counts once; -1 is ghost / no label):
- accuracy: share of points whose predicted label equals the true one (a ghost
  predicted as ghost is correct).
- F1 (RoMo / SOMA style, micro over points): TP = points with a real true
  label predicted exactly; FP = points given a real label that is wrong (ghosts
  given a real label included); FN = points with a real true label predicted
  otherwise (ghost included). precision = TP / (TP + FP), recall = TP / (TP +
  FN), F1 = 2PR / (P + R).
- macro F1 (SOMA's variant): the same F1 per label (TP, FP, FN of that label),
  averaged over the labels present in the truth.
- per part (body, hands): points count in a part by their true label, and a
  point predicted into a part's label counts against that part's precision;
  ghosts (true -1) count for every part's precision only when predicted into it.
All figures are fractions in [0, 1]; the reports print them x100.
"""
from __future__ import annotations

import numpy as np


def _f1(tp: float, fp: float, fn: float) -> float:
    p = tp / (tp + fp) if tp + fp else 1.0
    r = tp / (tp + fn) if tp + fn else 1.0
    return 2 * p * r / (p + r) if p + r else 0.0


def label_scores(pred: np.ndarray, true: np.ndarray, labels_in_part: np.ndarray | None = None) -> dict[str, float]:
    """Accuracy, micro F1, precision, recall and macro F1 of predicted point labels.

    Args:
        pred, true: (P,) int labels, -1 for ghost.
        labels_in_part: the label ids of one part (e.g. the hand markers), or None for all.
    """
    pred, true = np.asarray(pred), np.asarray(true)
    if pred.shape != true.shape:
        raise ValueError(f"pred {pred.shape} and true {true.shape} must have the same shape")
    if labels_in_part is None:
        in_true = true >= 0
        in_pred = pred >= 0
        scope = np.ones_like(true, bool)
    else:
        part = np.asarray(labels_in_part)
        in_true, in_pred = np.isin(true, part), np.isin(pred, part)
        scope = in_true | in_pred
    tp = float((in_true & (pred == true)).sum())
    fp = float((in_pred & (pred != true)).sum())
    fn = float((in_true & (pred != true)).sum())
    labels = np.unique(true[in_true])
    macro = [
        _f1(float(((true == l) & (pred == l)).sum()), float(((pred == l) & (true != l)).sum()), float(((true == l) & (pred != l)).sum()))
        for l in labels
    ]
    p = tp / (tp + fp) if tp + fp else 1.0
    r = tp / (tp + fn) if tp + fn else 1.0
    return {
        "accuracy": float((pred == true)[scope].mean()) if scope.any() else 1.0,
        "f1": _f1(tp, fp, fn),
        "precision": p,
        "recall": r,
        "macro_f1": float(np.mean(macro)) if macro else 1.0,
        "points": int(scope.sum()),
    }


def tracklet_purity(ids: np.ndarray, true: np.ndarray) -> dict[str, float]:
    """Purity (share of points whose tracklet's majority label is their own label) and the
    mean tracklet length in points (= frames: one point per frame). ids, true: (P,), ids -1 skipped."""
    ids, true = np.asarray(ids), np.asarray(true)
    keep = ids >= 0
    ids, true = ids[keep], true[keep]
    if len(ids) == 0:
        return {"purity": 1.0, "mean_length": 0.0, "tracklets": 0}
    order = np.lexsort((true, ids))
    ids, true = ids[order], true[order]
    # Runs of equal (tracklet, label): the majority per tracklet is its longest run.
    new_pair = np.r_[True, (ids[1:] != ids[:-1]) | (true[1:] != true[:-1])]
    starts = np.flatnonzero(new_pair)
    run_len = np.diff(np.r_[starts, len(ids)])
    run_tracklet = ids[starts]
    best = np.zeros(run_tracklet.max() + 1, np.int64)
    np.maximum.at(best, run_tracklet, run_len)
    sizes = np.bincount(ids)
    present = sizes > 0
    return {"purity": float(best[present].sum() / len(ids)), "mean_length": float(sizes[present].mean()),
            "tracklets": int(present.sum())}


def shuffled_cloud(markers: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Labeled markers (T, N, 3) (NaN: not seen) as a raw cloud shuffled per frame: points (P, 3),
    offsets (T + 1,), true label (P,)."""
    seen = np.isfinite(markers).all(-1)
    t_idx, m_idx = np.nonzero(seen)
    order = np.argsort(t_idx + rng.random(len(t_idx)))
    offsets = np.r_[0, np.cumsum(seen.sum(1))].astype(np.int64)
    return markers[t_idx[order], m_idx[order]].astype(np.float32), offsets, m_idx[order].astype(np.int64)
