"""BodyTemplate: a skeleton, a marker layout on it, and how actors vary from it."""
from __future__ import annotations

import os
from dataclasses import asdict, dataclass, field

import numpy as np

from romo.bodies.layout import PARTS, MarkerLayout
from romo.bodies.skeleton import Skeleton
from romo.io.whole import written_whole

FORMAT_VERSION = 1


@dataclass(frozen=True)
class ActorVariation:
    """How sampled actors differ from the template (all standard deviations).

    height: relative, the whole body scales by 1 + height * N(0, 1).
    segment: relative, each bone (symmetric pairs alike) scales by a further 1 + segment * N(0, 1).
    placement: metres, each marker moves by this much in the plane tangent to the
        skin (its offset from its main joint keeps its length).
    hand_placement: the same for markers whose main joint is a wrist or finger joint
        (the skeleton's joints named *wrist* and their descendants): hand markers sit
        on small bony landmarks a few millimetres across, and fingers are 2 cm apart.
    """

    height: float = 0.06
    segment: float = 0.03
    placement: float = 0.015
    hand_placement: float = 0.005

    def __post_init__(self):
        for name, value in asdict(self).items():
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"ActorVariation.{name}: expected a finite value >= 0, got {value}")


@dataclass(frozen=True, eq=False)
class BodyTemplate:
    """A skeleton with a marker layout whose weights index its joints."""

    skeleton: Skeleton
    layout: MarkerLayout
    variation: ActorVariation = field(default_factory=ActorVariation)

    def __post_init__(self):
        K = self.skeleton.n_joints
        if self.layout.weights.shape[1] != K:
            raise ValueError(f"BodyTemplate: layout weights have {self.layout.weights.shape[1]} joints, the skeleton {K}")

    # ----------------------------------------------------------------- files
    def save(self, path: str | os.PathLike) -> None:
        """Writes the template to one .npz file (written whole: a temporary file, then renamed)."""
        with written_whole(path, ".npz") as tmp:
            np.savez(
                tmp,
                format_version=FORMAT_VERSION,
                joint_names=np.array(self.skeleton.names),
                parents=self.skeleton.parents,
                offsets=self.skeleton.offsets,
                marker_names=np.array(self.layout.names),
                parts=self.layout.parts,
                rest_positions=self.layout.rest_positions,
                weights=self.layout.weights,
                variation=np.array([self.variation.height, self.variation.segment, self.variation.placement,
                                    self.variation.hand_placement]),
            )

    @classmethod
    def load(cls, path: str | os.PathLike) -> BodyTemplate:
        """Reads a template saved by :meth:`save`, or a public synthetic-mocap template
        (see :meth:`from_synthetic_npz`)."""
        with np.load(path, allow_pickle=False) as f:
            if "t_pose_joint_pos" in f.files:
                return cls.from_synthetic_npz(path)
            if "format_version" not in f.files:
                raise ValueError(f"{path}: not a romo template (no format_version) nor a synthetic-mocap template")
            if int(f["format_version"]) > FORMAT_VERSION:
                raise ValueError(f"{path}: template format {int(f['format_version'])} is newer than this romo reads")
            skeleton = Skeleton(tuple(f["joint_names"]), f["parents"], f["offsets"])
            layout = MarkerLayout(tuple(f["marker_names"]), f["parts"], f["rest_positions"], f["weights"])
            # Files of the first format hold three values (no hand_placement: its default applies).
            return cls(skeleton, layout, ActorVariation(*map(float, f["variation"])))

    @classmethod
    def from_synthetic_npz(cls, path: str | os.PathLike, parts=None) -> BodyTemplate:
        """Reads the template format of public synthetic-mocap releases (.npz).

        Keys: ``t_pose_joint_pos`` (K, 3) global rest joints, ``parents`` (K,),
        ``t_pose_marker_pos`` (N, 3), ``weights`` (N, K), and optionally
        ``joint_names`` (K,), ``marker_names`` (N,) and ``marker_parts`` (N,)
        (0 body, 1 left hand, 2 right hand). Positions in metres, Z up. Without
        part names, markers are all body unless ``parts`` (N,) is given.
        """
        with np.load(path, allow_pickle=False) as f:
            missing = {"t_pose_joint_pos", "parents", "t_pose_marker_pos", "weights"} - set(f.files)
            if missing:
                raise ValueError(f"{path}: missing {sorted(missing)} for a synthetic-mocap template")
            joints, parents = f["t_pose_joint_pos"], f["parents"].astype(np.int64)
            markers, weights = f["t_pose_marker_pos"], f["weights"]
            K, N = len(joints), len(markers)
            jn = tuple(f["joint_names"]) if "joint_names" in f.files else tuple(f"joint{k}" for k in range(K))
            mn = tuple(f["marker_names"]) if "marker_names" in f.files else tuple(f"marker{i}" for i in range(N))
            if parts is None:
                parts = f["marker_parts"] if "marker_parts" in f.files else np.zeros(N, np.int8)
        parents = parents.copy()
        parents[0] = -1  # some releases store the root's parent as a large number
        weights = np.asarray(weights, np.float64)
        weights = weights / weights.sum(1, keepdims=True)
        return cls(Skeleton.from_rest_joints(jn, parents, joints), MarkerLayout(mn, parts, markers, weights))

    # ---------------------------------------------------------------- actors
    def sample_actor(self, rng: np.random.Generator) -> BodyTemplate:
        """A new actor: bones scaled (height, then per segment, left and right alike) and
        markers re-placed on the new body with placement noise (ActorVariation)."""
        sk, lay, var = self.skeleton, self.layout, self.variation
        K = sk.n_joints
        height = 1.0 + var.height * rng.standard_normal()
        pair = _mirror_pairs(sk.names)
        seg = 1.0 + var.segment * rng.standard_normal(K)
        for i, j in enumerate(pair):
            if j > i:
                seg[j] = seg[i]  # left and right alike
        scale = np.clip(height * seg, 0.5, 1.5).astype(np.float32)
        new_sk = sk.with_offsets(sk.offsets * scale[:, None])
        J, J2 = sk.rest_joints(), new_sk.rest_joints()
        # Each marker keeps its offset from its main joint, scaled like that joint's bone.
        main = lay.weights.argmax(1)
        rel = lay.rest_positions - J[main]
        rel = rel * scale[main, None]
        on_hand = _hand_joints(sk)[main]
        noise = rng.normal(0, 1, rel.shape) * np.where(on_hand, var.hand_placement, var.placement)[:, None]
        unit = rel / np.maximum(np.linalg.norm(rel, axis=1, keepdims=True), 1e-6)
        noise -= (noise * unit).sum(1, keepdims=True) * unit  # tangential: along the skin
        markers = J2[main] + rel + noise
        return BodyTemplate(new_sk, MarkerLayout(lay.names, lay.parts, markers, lay.weights), var)


def _hand_joints(skeleton) -> np.ndarray:
    """(K,) bool: the joints named *wrist* and all their descendants."""
    out = np.array(["wrist" in n.lower() for n in skeleton.names])
    for k in range(1, skeleton.n_joints):  # parents come first
        out[k] |= out[skeleton.parents[k]]
    return out


def _mirror_pairs(names) -> np.ndarray:
    """(K,) index of each joint's left/right mirror, -1 if none (names with left_/right_ or _L/_R)."""
    idx = {n: i for i, n in enumerate(names)}
    out = np.full(len(names), -1)
    swaps = [("left_", "right_"), ("right_", "left_"), ("_L", "_R"), ("_R", "_L")]
    for i, n in enumerate(names):
        for a, b in swaps:
            if a in n and n.replace(a, b) in idx:
                out[i] = idx[n.replace(a, b)]
    return out


__all__ = ["ActorVariation", "BodyTemplate", "PARTS"]
