"""Trained labeling models: the networks of one labeler, saved and loaded as one file.

A `LabelingModel` is either RoMo's staged model (aligner, segmenter, a body net and a
hand net used for both hands) or a single whole-cloud labeling net (with or without an
aligner: the SOMA-like baseline). `romo train` writes one checkpoint per network;
`LabelingModel.from_checkpoints` bundles them and `save` writes the bundle that
`load_model` reads. The default model ships in romo/models/.
"""
from __future__ import annotations

import dataclasses
import functools
import os
import pathlib
from dataclasses import dataclass, field

import numpy as np

from romo.bodies import default_template
from romo.io.whole import written_whole
from romo.labeling.hands import HandRig

DEFAULT_MODEL = pathlib.Path(__file__).resolve().parent.parent / "models" / "labeler_default.pt"
_FORMAT = "romo.labeling_model"
# (width, depth) of each network of the default model.
DEFAULT_SIZES = {"aligner": (48, 1), "segmenter": (48, 1), "body": (64, 2), "hand": (48, 2), "hand_aligner": (48, 2),
                 "whole": (64, 2)}


def _read(path):
    import torch

    try:
        state = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as e:  # torch.load raises unpickling, zip and OS errors alike
        raise ValueError(f"{path}: cannot read a romo checkpoint ({type(e).__name__}: {e})") from None
    if not isinstance(state, dict):
        raise ValueError(f"{path}: not a romo checkpoint")
    return state


def net_checkpoint(path, name: str) -> dict:
    """A `romo train` checkpoint {"config", "model", "step", ...} as it is, or one net
    (`name`: aligner, segmenter, body, hand, hand_aligner or whole) of a labeling
    model's file (`romo bundle`'s, such as the shipped default) in that form, so that
    a release's nets can be rebundled or fine-tuned without their training folders."""
    state = _read(path)
    if state.get("format") == _FORMAT and "nets" in state:
        net = state["nets"].get(name)
        if net is None:
            raise ValueError(f"{path}: a labeling model without a {name!r} net (it has {', '.join(sorted(state['nets']))})")
        cfg = {k: v for k, v in net["config"].items() if k not in ("trained_steps", "final_metrics")}
        return {"config": cfg, "model": net["state"], "step": net["config"].get("trained_steps"),
                "metrics": net["config"].get("final_metrics")}
    return state


def _build(task: str, cfg: dict, state: dict, where: str):
    """The network `romo train` makes for a saved configuration, with its weights loaded."""
    from romo.train.loop import LabelerTrainConfig, build_model

    known = {k: v for k, v in cfg.items() if k in LabelerTrainConfig.__dataclass_fields__}
    try:
        net = build_model(LabelerTrainConfig(**{**known, "task": task}))
    except (TypeError, ValueError) as e:
        raise ValueError(f"{where}: not a network configuration of this romo ({e})") from None
    try:
        net.load_state_dict(state)
    except RuntimeError as e:
        raise ValueError(f"{where}: the weights do not fit this romo's {type(net).__name__} ({str(e).splitlines()[0]})") from None
    return net.eval()


@dataclass(eq=False)
class LabelingModel:
    """The networks of one labeler (torch modules, eval mode) and what they label.

    Staged (RoMo): aligner, segmenter, body (53 labels) and hand (10 labels, both hands)
    are set and `whole` is None; hand_aligner (the hand frames' rotation) is set when the
    hand net was trained in self-centred hand frames (hand_frame "own"). Single network:
    `whole` (73 labels) is set, with an optional aligner. configs: {name: training
    configuration dict}; info: free text metadata (commands, split, timings) carried
    into the saved file.
    """

    marker_names: tuple[str, ...]
    aligner: object = None
    segmenter: object = None
    body: object = None
    hand: object = None
    whole: object = None
    hand_aligner: object = None
    configs: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)

    NETS = ("aligner", "segmenter", "body", "hand", "hand_aligner", "whole")

    def __post_init__(self):
        staged = [self.segmenter, self.body, self.hand]
        if self.whole is None and any(n is None for n in staged):
            raise ValueError("LabelingModel: needs segmenter, body and hand nets, or one whole-cloud net")
        if self.whole is not None and any(n is not None for n in staged + [self.hand_aligner]):
            raise ValueError("LabelingModel: give either the staged nets or one whole-cloud net, not both")
        if self.whole is None and (self.hand_frame == "own") != (self.hand_aligner is not None):
            raise ValueError("LabelingModel: a hand net trained with hand_frame 'own' needs a hand aligner, and a "
                             f"hand aligner needs such a hand net (this one: hand_frame {self.hand_frame!r})")

    @property
    def hand_frame(self) -> str:
        """The frame the hand net was trained in: "wrist", "own" or "body" (LabelerTrainConfig.hand_frame)."""
        return self.configs.get("hand", {}).get("hand_frame", "wrist")

    @property
    def hand_wrist_labels(self) -> bool:
        """Whether the hand net labels its hand's wrist and hand-back markers too
        (LabelerTrainConfig.hand_wrist_labels; networks._mix_hand_part)."""
        return bool(self.configs.get("hand", {}).get("hand_wrist_labels", False))

    @property
    def body_sees_fingers(self) -> bool:
        """Whether the body net was trained on whole clouds (body_finger_share 1), fingers as
        nulls: the pipeline then gives it every point (networks._segment_and_body)."""
        return self.configs.get("body", {}).get("body_finger_share", 0.02) >= 1

    @property
    def staged(self) -> bool:
        return self.whole is None

    @functools.cached_property
    def waist_index(self) -> np.ndarray:
        """Layout indices of the waist markers (*FWT, *BWT) the root fit uses."""
        return np.array([i for i, n in enumerate(self.marker_names) if n.endswith(("FWT", "BWT"))])

    @functools.cached_property
    def waist_rest(self) -> np.ndarray:
        """(W, 3) rest positions of the waist markers (default template, metres)."""
        return default_template().layout.rest_positions[self.waist_index].astype(np.float32)

    @functools.cached_property
    def parts(self) -> np.ndarray | None:
        """(N,) the part of each label (0 body, 1 left hand, 2 right hand) when the model
        labels the default template's markers, else None."""
        layout = default_template().layout
        return np.asarray(layout.parts) if tuple(layout.names) == tuple(self.marker_names) else None

    @functools.cached_property
    def rig(self) -> HandRig:
        """The hand geometry hand frames fit to (the default template's)."""
        return HandRig.from_layout(default_template().layout)

    def save(self, path: str | os.PathLike) -> None:
        """Writes the model whole (temporary file, then renamed)."""
        import torch

        nets = {n: {"task": self.configs[n]["task"], "config": self.configs[n], "state": getattr(self, n).state_dict()}
                for n in self.NETS if getattr(self, n) is not None}
        with written_whole(path) as tmp:
            torch.save({"format": _FORMAT, "marker_names": list(self.marker_names), "nets": nets, "info": self.info}, tmp)

    @classmethod
    def untrained(cls, staged: bool = True, aligner: bool = True, sizes: dict | None = None, seed: int = 0,
                  hand_aligner: bool = False, hand_wrist_labels: bool = False) -> LabelingModel:
        """A model of freshly initialised networks (for tests and speed measurements).
        sizes: {net name: (width, depth)}, defaults as `romo train` would make them.
        hand_aligner: staged with a hand aligner (and a hand net in self-centred hand frames).
        hand_wrist_labels: a hand net that labels the wrist and hand-back markers too."""
        import torch

        from romo.train.loop import LabelerTrainConfig, build_model

        torch.manual_seed(seed)
        wanted = ["aligner"] * aligner + (["segmenter", "body", "hand"] + ["hand_aligner"] * hand_aligner if staged else ["whole"])
        sizes = {**DEFAULT_SIZES, **(sizes or {})}
        nets, configs = {}, {}
        for name in wanted:
            width, depth = sizes[name]
            own = {"hand_frame": "own"} if name == "hand" and hand_aligner else {}
            if name == "hand" and hand_wrist_labels:
                own["hand_wrist_labels"] = True
            cfg = LabelerTrainConfig(task="labeler" if name == "whole" else name, width=width, depth=depth, **own)
            nets[name] = build_model(cfg).eval()
            configs[name] = dataclasses.asdict(cfg)
        return cls(default_template().layout.names, configs=configs, **nets)

    @classmethod
    def from_checkpoints(cls, info: dict | None = None, **paths) -> LabelingModel:
        """Bundles `romo train` checkpoints: aligner=..., segmenter=..., body=..., hand=... (and
        hand_aligner=... for a hand net trained with hand_frame "own") or whole=..."""
        nets, configs = {}, {}
        for name, path in paths.items():
            if path is None:
                continue
            if name not in cls.NETS:
                raise ValueError(f"unknown network {name!r}: expected one of {cls.NETS}")
            expected = "labeler" if name == "whole" else name
            state = net_checkpoint(path, name)
            if "model" not in state or "config" not in state:
                raise ValueError(f"{path}: not a checkpoint of `romo train`")
            cfg = state["config"]
            if cfg.get("task") != expected:
                raise ValueError(f"{path}: a {cfg.get('task')!r} checkpoint where a {expected!r} one was expected")
            nets[name] = _build(cfg["task"], cfg, state["model"], str(path))
            configs[name] = dict(cfg, trained_steps=state.get("step"), final_metrics=state.get("metrics"))
        return cls(default_template().layout.names, configs=configs, info=dict(info or {}), **nets)


def load_model(path: str | os.PathLike | None = None) -> LabelingModel:
    """The labeling model saved at `path` (None: the default model shipped with romo)."""
    path = DEFAULT_MODEL if path is None else pathlib.Path(path)
    if not path.exists():
        raise ValueError(f"{path}: no such labeling model")
    state = _read(path)
    if state.get("format") != _FORMAT:
        raise ValueError(f"{path}: not a romo labeling model (bundle checkpoints with `romo bundle`)")
    nets = {name: _build(v["task"], v["config"], v["state"], f"{path} [{name}]") for name, v in state["nets"].items()}
    configs = {name: v["config"] for name, v in state["nets"].items()}
    return LabelingModel(tuple(state["marker_names"]), configs=configs, info=state.get("info", {}), **nets)

