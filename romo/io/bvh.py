"""BVH motion files: read any rig, write a solved skeleton motion.

Reading keeps every joint's channels (3 or 6, any order), converts offsets and
translations to metres (``unit``) and, by default, the Y-up file frame to
romo's Z up. BVH rotation channels compose in the order they are listed,
applied to column vectors: ``Zrotation Xrotation Yrotation`` is
``R = Rz @ Rx @ Ry``.
"""
from __future__ import annotations

import os
import re
from dataclasses import dataclass

import numpy as np

from romo.bodies.skeleton import index_of
from romo.io.axes import Y_UP_TO_Z_UP
from romo.io.whole import written_whole

UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": 0.0254}
_AXES = {"X": 0, "Y": 1, "Z": 2}


@dataclass(frozen=True, eq=False)
class BvhMotion:
    """A BVH take, in metres and (by default) Z up.

    Attributes:
        names: K joint names (End Sites are dropped).
        parents: (K,) int64, topological.
        offsets: (K, 3) float64 rest offsets from the file, metres.
        local_rot: (T, K, 3, 3) float64 local rotations.
        local_trans: (T, K, 3) float64 local translations: the position channels where a
            joint has them, else its offset (the root's includes the file's root offset).
        rate: frames per second.
        channels: per joint, the channel names as in the file.
    """

    names: tuple[str, ...]
    parents: np.ndarray
    offsets: np.ndarray
    local_rot: np.ndarray
    local_trans: np.ndarray
    rate: float
    channels: tuple[tuple[str, ...], ...]

    @property
    def n_frames(self) -> int:
        return self.local_rot.shape[0]

    def global_transforms(self) -> tuple[np.ndarray, np.ndarray]:
        """(T, K, 3, 3) global rotations and (T, K, 3) joint positions, metres."""
        T, K = self.local_rot.shape[:2]
        G = np.empty_like(self.local_rot)
        X = np.empty((T, K, 3))
        for k in range(K):
            p = self.parents[k]
            if p < 0:
                G[:, k] = self.local_rot[:, k]
                X[:, k] = self.local_trans[:, k]
            else:
                G[:, k] = G[:, p] @ self.local_rot[:, k]
                X[:, k] = X[:, p] + np.einsum("tij,tj->ti", G[:, p], self.local_trans[:, k])
        return G, X

    def index(self, name: str) -> int:
        """Index of a joint of the file by name (ValueError listing them when absent)."""
        return index_of(self.names, name, "joint")


def euler_to_matrix(angles_deg: np.ndarray, order: str) -> np.ndarray:
    """(T, 3) angles in degrees, applied as R = R_order[0] @ R_order[1] @ R_order[2] -> (T, 3, 3)."""
    out = np.broadcast_to(np.eye(3), angles_deg.shape[:-1] + (3, 3)).copy()
    for i, axis in enumerate(order):
        a = np.deg2rad(angles_deg[..., i])
        c, s = np.cos(a), np.sin(a)
        R = np.zeros(a.shape + (3, 3))
        u, v = [(1, 2), (2, 0), (0, 1)][_AXES[axis]]
        R[..., _AXES[axis], _AXES[axis]] = 1
        R[..., u, u], R[..., u, v], R[..., v, u], R[..., v, v] = c, -s, s, c
        out = out @ R
    return out


def matrix_to_euler(R: np.ndarray, order: str) -> np.ndarray:
    """Inverse of euler_to_matrix for Tait-Bryan orders (three distinct axes): (..., 3, 3) -> (..., 3) degrees."""
    i, j, k = (_AXES[a] for a in order)
    sign = 1.0 if (i, j, k) in ((0, 1, 2), (1, 2, 0), (2, 0, 1)) else -1.0
    # R = R_i(a) R_j(b) R_k(c): R[i, k] = sign * sin(b).
    b = np.arcsin(np.clip(sign * R[..., i, k], -1, 1))
    a = np.arctan2(-sign * R[..., j, k], R[..., k, k])
    c = np.arctan2(-sign * R[..., i, j], R[..., i, i])
    return np.rad2deg(np.stack([a, b, c], -1))


def read_bvh(path: str | os.PathLike, unit: str = "cm", y_up: bool = True) -> BvhMotion:
    """Reads a BVH file.

    Args:
        path: the file.
        unit: the unit of its offsets and positions ('m', 'cm', 'mm', 'in').
        y_up: the file is Y up (as BVH usually is): convert to Z up.

    Raises:
        ValueError: a malformed file, with the line that is wrong.
    """
    if unit not in UNITS:
        raise ValueError(f"unit: expected one of {sorted(UNITS)}, got {unit!r}")
    with open(path) as f:
        text = f.read()
    tokens = re.findall(r"\S+", text.split("MOTION")[0]) if "MOTION" in text else None
    if tokens is None or not tokens or tokens[0] != "HIERARCHY":
        raise ValueError(f"{path}: not a BVH file (expected HIERARCHY ... MOTION)")
    names, parents, offsets, channels = [], [], [], []
    stack: list[int] = []
    pos = 1
    in_end_site = False
    while pos < len(tokens):
        tok = tokens[pos]
        if tok in ("ROOT", "JOINT"):
            names.append(tokens[pos + 1])
            parents.append(stack[-1] if stack else -1)
            pos += 2
        elif tok == "End":
            in_end_site = True
            pos += 2
        elif tok == "{":
            stack.append(-2 if in_end_site else len(names) - 1)
            pos += 1
        elif tok == "}":
            if not stack:
                raise ValueError(f"{path}: unbalanced braces in HIERARCHY")
            if stack.pop() == -2:
                in_end_site = False
            pos += 1
        elif tok == "OFFSET":
            vals = [float(v) for v in tokens[pos + 1 : pos + 4]]
            if not in_end_site:
                offsets.append(vals)
            pos += 4
        elif tok == "CHANNELS":
            n = int(tokens[pos + 1])
            channels.append(tuple(tokens[pos + 2 : pos + 2 + n]))
            pos += 2 + n
        else:
            raise ValueError(f"{path}: unexpected token {tok!r} in HIERARCHY")
    if len(offsets) != len(names) or len(channels) != len(names):
        raise ValueError(f"{path}: every joint needs one OFFSET and one CHANNELS line")
    motion = text.split("MOTION", 1)[1].strip().splitlines()
    try:
        n_frames = int(motion[0].split(":")[1])
        frame_time = float(motion[1].split(":")[1])
        data = np.array([[float(v) for v in line.split()] for line in motion[2 : 2 + n_frames]], np.float64)
    except (IndexError, ValueError) as e:
        raise ValueError(f"{path}: malformed MOTION section ({e})") from None
    n_ch = sum(len(c) for c in channels)
    if data.shape != (n_frames, n_ch):
        raise ValueError(f"{path}: MOTION holds {data.shape} values, expected {n_frames} frames x {n_ch} channels")
    if not frame_time > 0:
        raise ValueError(f"{path}: Frame Time must be > 0, got {frame_time}")
    # Parent indices from the brace stack refer to joints (End Site braces never parent a joint).
    scale = UNITS[unit]
    offsets = np.array(offsets) * scale
    K = len(names)
    local_rot = np.empty((n_frames, K, 3, 3))
    local_trans = np.broadcast_to(offsets, (n_frames, K, 3)).copy()
    col = 0
    for k, ch in enumerate(channels):
        block = data[:, col : col + len(ch)]
        col += len(ch)
        rot_axes = "".join(c[0].upper() for c in ch if c.lower().endswith("rotation"))
        rot_cols = [i for i, c in enumerate(ch) if c.lower().endswith("rotation")]
        pos_cols = {c[0].upper(): i for i, c in enumerate(ch) if c.lower().endswith("position")}
        if len(rot_axes) not in (0, 3) or len(ch) - len(rot_cols) not in (0, 3) or set(pos_cols) - {"X", "Y", "Z"}:
            raise ValueError(f"{path}: joint {names[k]} has unsupported channels {ch}")
        local_rot[:, k] = euler_to_matrix(block[:, rot_cols], rot_axes) if rot_axes else np.eye(3)
        if pos_cols:
            local_trans[:, k] = block[:, [pos_cols[a] for a in "XYZ"]] * scale
            if k == 0:
                local_trans[:, k] += offsets[0]
    if y_up:
        C = Y_UP_TO_Z_UP
        offsets = offsets @ C.T
        local_trans = local_trans @ C.T
        local_rot = C @ local_rot @ C.T
    rate = 1.0 / frame_time
    if abs(rate - round(rate)) < 1e-3 * rate:  # "0.0333333" means 30 Hz
        rate = float(round(rate))
    return BvhMotion(tuple(names), np.array(parents, np.int64), offsets, local_rot, local_trans, rate, tuple(channels))


def write_bvh(path: str | os.PathLike, names, parents, offsets, local_rot, root_trans, rate: float, order: str = "ZXY") -> None:
    """Writes a skeleton motion (romo conventions: metres, Z up) as a Y-up BVH in centimetres.

    Args:
        names, parents: the K joints (parents topological).
        offsets: (K, 3) rest offsets, metres (offsets[0]: the root's rest position).
        local_rot: (T, K, 3, 3) local rotations.
        root_trans: (T, 3) root translation, metres (root position = root_trans + offsets[0]).
        rate: frames per second.
        order: Euler channel order for every joint.
    The file is written whole (a temporary file, then renamed).
    """
    parents = np.asarray(parents)
    C = Y_UP_TO_Z_UP
    off = np.asarray(offsets, np.float64) @ C  # Z up -> Y up is C^T applied: p @ C == (C^T p)^T
    R = C.T @ np.asarray(local_rot, np.float64) @ C
    root = (np.asarray(root_trans, np.float64) + np.asarray(offsets, np.float64)[0]) @ C
    K = len(names)
    children = [[c for c in range(K) if parents[c] == k] for k in range(K)]
    lines = ["HIERARCHY"]
    chans = f"{' '.join(a + 'rotation' for a in order)}"

    def emit(k, depth):
        pad = "  " * depth
        lines.append(f"{pad}{'ROOT' if k == 0 else 'JOINT'} {names[k]}")
        lines.append(pad + "{")
        o = off[k] * 100 if k else np.zeros(3)
        lines.append(f"{pad}  OFFSET {o[0]:.6f} {o[1]:.6f} {o[2]:.6f}")
        lines.append(f"{pad}  CHANNELS {6 if k == 0 else 3} " + ("Xposition Yposition Zposition " if k == 0 else "") + chans)
        for c in children[k]:
            emit(c, depth + 1)
        if not children[k]:
            lines.extend([f"{pad}  End Site", pad + "  {", f"{pad}    OFFSET 0.000000 0.000000 0.000000", pad + "  }"])
        lines.append(pad + "}")

    emit(0, 0)
    T = R.shape[0]
    order_of_k = []
    stack = [0]
    while stack:  # the depth-first order in which emit() listed the joints
        k = stack.pop()
        order_of_k.append(k)
        stack.extend(reversed(children[k]))
    euler = matrix_to_euler(R, order)  # (T, K, 3)
    lines += ["MOTION", f"Frames: {T}", f"Frame Time: {1.0 / rate:.8f}"]
    for t in range(T):
        vals = list(root[t] * 100)
        for k in order_of_k:
            vals += list(euler[t, k])
        lines.append(" ".join(f"{v:.6f}" for v in vals))
    with written_whole(path) as tmp, open(tmp, "w") as f:
        f.write("\n".join(lines) + "\n")
