"""Loading trained labeling networks."""
from __future__ import annotations

import os

from romo.bodies import default_template


def _read(path):
    import torch

    try:
        state = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as e:  # torch.load raises unpickling, zip and OS errors alike
        raise ValueError(f"{path}: cannot read a labeler checkpoint ({type(e).__name__}: {e})") from None
    if not isinstance(state, dict) or "model" not in state or "config" not in state:
        raise ValueError(f"{path}: not a romo labeler checkpoint")
    return state


def load_labeler(path: str | os.PathLike):
    """(LabelerNet, marker names) from a checkpoint written by `romo train labeler`."""
    from romo.nets.labeler import LabelerNet

    state = _read(path)
    cfg = state["config"]
    if cfg.get("task", "labeler") != "labeler":
        raise ValueError(f"{path}: a {cfg['task']} checkpoint, not a labeler")
    names = tuple(state.get("marker_names", default_template().layout.names))
    net = LabelerNet(len(names), cfg["width"], cfg["depth"], cfg["k"], cfg["sinkhorn_iters"])
    try:
        net.load_state_dict(state["model"])
    except RuntimeError as e:
        raise ValueError(f"{path}: the checkpoint does not fit this romo's LabelerNet ({str(e).splitlines()[0]})") from None
    net.eval()
    return net, names


def load_aligner(path: str | os.PathLike):
    """AlignmentNet from a checkpoint written by `romo train aligner`."""
    from romo.nets.align import AlignmentNet

    state = _read(path)
    cfg = state["config"]
    if cfg.get("task") != "aligner":
        raise ValueError(f"{path}: not an aligner checkpoint")
    net = AlignmentNet(cfg["width"], cfg["depth"], cfg["k"])
    net.load_state_dict(state["model"])
    return net.eval()
