"""The labeling pipeline: frames in batches through the network, Sinkhorn confidences
(C++), tracklets over the whole take (C++), L-q pooled labels with per-frame conflicts
resolved (C++), labeled markers out."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from romo import kernels
from romo.label.tracklets import TrackletConfig
from romo.takes import LabeledTake, RawTake


@dataclass(frozen=True)
class LabelConfig:
    """batch_frames: frames per network batch (memory stays bounded on long takes).
    use_tracklets: pool labels over tracklets (False: every point alone, per-frame conflicts only).
    use_features: tracklet edges use the network's point features (lambda term) besides positions.
    sinkhorn_iters: iterations of the inference Sinkhorn.
    """

    batch_frames: int = 256
    use_tracklets: bool = True
    use_features: bool = True
    sinkhorn_iters: int = 20
    tracklets: TrackletConfig = field(default_factory=TrackletConfig)


def network_confidences(net, raw: RawTake, config: LabelConfig, aligner=None) -> tuple[np.ndarray, np.ndarray]:
    """Per-point confidences (P, L + 1) (last column: dustbin) and features (P, d), frame batch by frame batch.

    With an aligner (AlignmentNet), each centred frame is turned by the inverse of its
    predicted root rotation before labeling (RoMo Sec. 3.1)."""
    import torch

    from romo.nets.align import rotation

    T, P = raw.n_frames, len(raw.points)
    conf, feats = None, None
    net.eval()
    for t0 in range(0, T, config.batch_frames):
        t1 = min(T, t0 + config.batch_frames)
        a, b = raw.offsets[t0], raw.offsets[t1]
        pts, counts = kernels.pad_ragged(raw.points[a:b], raw.offsets[t0:t1 + 1] - a)
        mask = np.arange(pts.shape[1])[None] < counts[:, None]
        centre = np.where(mask[..., None], pts, 0).sum(1) / np.maximum(counts, 1)[:, None]
        pts = np.where(mask[..., None], pts - centre[:, None], 0).astype(np.float32)
        with torch.no_grad():
            x, m = torch.from_numpy(pts), torch.from_numpy(mask)
            if aligner is not None:
                x = torch.einsum("bji,bnj->bni", rotation(aligner(x, m)), x) * m[..., None]
            f, scores = net.scores(x, m)
        log_p = kernels.sinkhorn_log(np.ascontiguousarray(scores.numpy()), float(net.dustbin.detach()), config.sinkhorn_iters, counts)
        L1 = log_p.shape[2]
        if conf is None:
            conf = np.empty((P, L1), np.float32)
            feats = np.empty((P, f.shape[-1]), np.float32)
        rows = np.concatenate([np.exp(log_p[i, :c]) for i, c in enumerate(counts)]) if len(counts) else np.zeros((0, L1))
        conf[a:b] = rows
        feats[a:b] = f.numpy()[mask]
    if conf is None:
        conf, feats = np.zeros((0, 1), np.float32), np.zeros((0, 1), np.float32)
    return conf, feats


def label_take(raw: RawTake, net, marker_names, config: LabelConfig = LabelConfig(), aligner=None) -> LabeledTake:
    """Labels a raw take with a trained LabelerNet over `marker_names` (its L labels),
    aligning each frame first when an AlignmentNet is given."""
    names = tuple(marker_names)
    if aligner is not None:
        aligner.eval()
    conf, feats = network_confidences(net, raw, config, aligner)
    if conf.shape[1] != len(names) + 1:
        raise ValueError(f"the network scores {conf.shape[1] - 1} labels, marker_names has {len(names)}")
    if config.use_tracklets:
        tc = config.tracklets
        ids = kernels.build_tracklets(raw.points, raw.offsets, feats if config.use_features else None,
                                      window=tc.window(raw.rate), th_pos=tc.th_pos, th_fet=tc.th_fet, lam=tc.lam)
    else:
        ids = np.arange(len(raw.points), dtype=np.int64)
    labels, _ = kernels.tracklet_labels(ids, raw.offsets, conf, config.tracklets.q)
    T, N = raw.n_frames, len(names)
    markers = np.full((T, N, 3), np.nan, np.float32)
    frame = np.repeat(np.arange(T), np.diff(raw.offsets))
    real = labels >= 0
    markers[frame[real], labels[real]] = raw.points[real]
    confidence = conf[np.arange(len(labels)), np.where(real, labels, N)] if len(labels) else np.zeros(0, np.float32)
    return LabeledTake(markers, labels, confidence.astype(np.float32), names, raw.rate)
