"""`romo info`: one paragraph about a take or capture file."""
from __future__ import annotations

import os

import numpy as np


def summarise(path: str | os.PathLike) -> str:
    """A short human summary of a synthetic take (.npz), a C3D capture or a BVH motion."""
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if ext == ".npz":
        from romo.synth.takes import SynthTake

        t = SynthTake.load(path)
        g = t.ghosts_per_frame()
        return (f"{path}: romo synthetic take, {t.n_frames} frames at {t.rate:g} Hz ({t.n_frames / t.rate:.1f} s), "
                f"{len(t.marker_names)} markers, {len(t.joint_names)} joints; {100 * (1 - t.visible.mean()):.2f}% markers missing; "
                f"{len(t.points)} raw points, ghosts per frame mean {g.mean():.2f} max {g.max(initial=0)}")
    if ext == ".c3d":
        from romo.io.c3d import read_c3d

        c = read_c3d(path)
        seen = np.isfinite(c.markers).all(-1)
        unl = np.isfinite(c.unlabeled).all(-1).sum(1)
        missing = f"{100 * (1 - seen.mean()):.2f}% of labeled samples missing" if seen.size else "no labeled markers"
        return (f"{path}: C3D, {c.n_frames} frames at {c.rate:g} Hz, {len(c.marker_names)} labeled markers "
                f"({missing}), {c.unlabeled.shape[1]} unlabeled trajectories "
                f"({unl.mean() if len(unl) else 0:.1f} unlabeled points per frame), units {c.units or 'mm (assumed)'}")
    if ext == ".bvh":
        from romo.io.bvh import read_bvh

        b = read_bvh(path)
        return f"{path}: BVH, {len(b.names)} joints (root {b.names[0]}), {b.n_frames} frames at {b.rate:g} Hz"
    raise ValueError(f"{path}: unknown file type {ext!r} (expected .npz, .c3d or .bvh)")
