"""Skeleton: joint names, parents in topological order and rest offsets."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from romo import kernels


def index_of(names: tuple[str, ...], name: str, what: str) -> int:
    """Position of `name` in `names`; ValueError listing them when absent (`what`: 'joint', 'marker')."""
    try:
        return names.index(name)
    except ValueError:
        raise ValueError(f"no {what} named {name!r}; {what}s: {', '.join(names)}") from None


def _as_names(names, what: str) -> tuple[str, ...]:
    names = tuple(str(n) for n in names)
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise ValueError(f"{what}: names must be unique, repeated: {dup}")
    return names


@dataclass(frozen=True, eq=False)
class Skeleton:
    """A kinematic tree.

    Attributes:
        names: K joint names.
        parents: (K,) int64, parents[0] = -1 and 0 <= parents[k] < k.
        offsets: (K, 3) float32 rest offset of each joint from its parent, in the
            parent's frame, metres; offsets[0] is the root's rest position.
    """

    names: tuple[str, ...]
    parents: np.ndarray
    offsets: np.ndarray

    def __post_init__(self):
        names = _as_names(self.names, "Skeleton")
        parents = np.asarray(self.parents)
        offsets = np.asarray(self.offsets, np.float32)
        K = len(names)
        if parents.shape != (K,) or not np.issubdtype(parents.dtype, np.integer):
            raise ValueError(f"Skeleton: parents must be ({K},) integers, got shape {parents.shape} dtype {parents.dtype}")
        if offsets.shape != (K, 3) or not np.isfinite(offsets).all():
            raise ValueError(f"Skeleton: offsets must be finite ({K}, 3), got shape {offsets.shape}")
        if K == 0 or parents[0] != -1:
            raise ValueError("Skeleton: joint 0 must be the root (parents[0] = -1)")
        bad = [k for k in range(1, K) if not 0 <= parents[k] < k]
        if bad:
            raise ValueError(f"Skeleton: parents must come before their children; joints out of order: {[names[k] for k in bad]}")
        zero = [names[k] for k in range(1, K) if not np.linalg.norm(offsets[k]) > 0]
        if zero:
            raise ValueError(f"Skeleton: zero-length bones to {zero}")
        object.__setattr__(self, "names", names)
        object.__setattr__(self, "parents", parents.astype(np.int64))
        object.__setattr__(self, "offsets", offsets)
        self.parents.setflags(write=False)
        self.offsets.setflags(write=False)

    @classmethod
    def from_rest_joints(cls, names, parents, rest_joints) -> Skeleton:
        """Builds a skeleton from global rest joint positions (K, 3), metres (T-pose, no rotation)."""
        rest_joints = np.asarray(rest_joints, np.float64)
        parents = np.asarray(parents)
        if rest_joints.ndim != 2 or rest_joints.shape[1] != 3 or len(rest_joints) != len(parents):
            raise ValueError(f"rest_joints: expected ({len(parents)}, 3), got {rest_joints.shape}")
        offsets = rest_joints.copy()
        offsets[1:] -= rest_joints[parents[1:]]
        return cls(tuple(names), parents, offsets)

    @property
    def n_joints(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        """Index of a joint by name (ValueError listing the joints when absent)."""
        return index_of(self.names, name, "joint")

    def children(self, k: int) -> list[int]:
        """Indices of the joints whose parent is k, ascending."""
        return [int(c) for c in np.nonzero(self.parents == k)[0]]

    def rest_joints(self) -> np.ndarray:
        """(K, 3) float32 global rest positions, metres."""
        rot = np.broadcast_to(np.eye(3, dtype=np.float32), (1, self.n_joints, 3, 3)).copy()
        return kernels.forward_kinematics(rot, np.zeros((1, 3), np.float32), self.offsets, self.parents)[1][0]

    def bone_lengths(self) -> np.ndarray:
        """(K,) float32 length of the bone from each joint's parent to it (0 for the root), metres."""
        lengths = np.linalg.norm(self.offsets, axis=1)
        lengths[0] = 0
        return lengths

    def with_offsets(self, offsets) -> Skeleton:
        """The same tree with other rest offsets (K, 3), e.g. an actor's bone lengths."""
        return Skeleton(self.names, self.parents, offsets)

    def forward(self, local_rot, root_trans) -> tuple[np.ndarray, np.ndarray]:
        """Forward kinematics: (T, K, 3, 3) local rotations, (T, 3) root translation ->
        (T, K, 3, 3) global rotations and (T, K, 3) positions, metres."""
        local_rot = np.asarray(local_rot)
        dtype = local_rot.dtype if local_rot.dtype in (np.float32, np.float64) else np.float32
        return kernels.forward_kinematics(
            local_rot.astype(dtype, copy=False), np.asarray(root_trans, dtype), self.offsets.astype(dtype), self.parents
        )
