"""Labeled takes as .npz: the labeled markers together with the raw cloud they came from,
so that every input point keeps its label and confidence (metres, frames first)."""
from __future__ import annotations

import os
import zipfile

import numpy as np

from romo.io.whole import written_whole
from romo.takes import LabeledTake, RawTake

KIND, FORMAT_VERSION = "romo.labeled_take", 1  # as SynthTake.save marks its files
ARRAYS = ("markers", "marker_names", "rate", "points", "offsets", "point_labels", "point_confidence")


def write_labeled_npz(path: str | os.PathLike, raw: RawTake, labeled: LabeledTake) -> None:
    """Writes a labeled take and its raw cloud to `path` (.npz). Arrays: markers (T, N, 3)
    float32 metres (NaN: not seen), marker_names (N,), rate, points (P, 3) float32 metres,
    offsets (T + 1,), point_labels (P,) int32 (-1 ghost), point_confidence (P,) float32.
    Written whole: a temporary file, then renamed."""
    if len(labeled.point_labels) != len(raw.points) or labeled.markers.shape[0] != raw.n_frames:
        raise ValueError(f"labeled take of {labeled.markers.shape[0]} frames and {len(labeled.point_labels)} points "
                         f"for a raw take of {raw.n_frames} frames and {len(raw.points)} points: expected the same")
    path = os.fspath(path)
    if not path.endswith(".npz"):
        raise ValueError(f"{path}: expected a path ending in .npz")
    with written_whole(path, ".npz") as tmp:
        np.savez_compressed(tmp, kind=KIND, format_version=FORMAT_VERSION, markers=labeled.markers,
                            marker_names=np.array(labeled.marker_names), rate=np.float64(labeled.rate),
                            points=raw.points, offsets=raw.offsets, point_labels=labeled.point_labels,
                            point_confidence=labeled.point_confidence)


def read_labeled_npz(path: str | os.PathLike) -> tuple[RawTake, LabeledTake]:
    """(RawTake, LabeledTake) from a file of write_labeled_npz (the file is only read)."""
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise ValueError(f"{path}: no such file")
    try:
        f = np.load(path, allow_pickle=False)
        a = {}
        if isinstance(f, np.lib.npyio.NpzFile):  # a .npy holds one array, not ours
            with f:
                a = {k: f[k] for k in f.files}
    except (zipfile.BadZipFile, OSError, EOFError, ValueError) as e:  # numpy's ValueError: not an npz/npy at all
        raise ValueError(f"{path}: cannot read this .npz file ({e})") from None
    if "kind" not in a or str(a["kind"]) != KIND:
        raise ValueError(f"{path}: not a labeled take of romo (expected kind {KIND!r})")
    if int(a.get("format_version", 0)) != FORMAT_VERSION:
        raise ValueError(f"{path}: labeled take format {a.get('format_version')}, expected {FORMAT_VERSION}")
    missing = sorted(set(ARRAYS) - set(a))
    if missing:
        raise ValueError(f"{path}: a labeled take without {', '.join(missing)}")
    raw = RawTake(a["points"], a["offsets"], float(a["rate"]))
    labeled = LabeledTake(a["markers"].astype(np.float32), a["point_labels"].astype(np.int32),
                          a["point_confidence"].astype(np.float32), tuple(str(n) for n in a["marker_names"]),
                          float(a["rate"]))
    if len(labeled.point_labels) != len(raw.points) or labeled.markers.shape != (raw.n_frames, len(labeled.marker_names), 3):
        raise ValueError(f"{path}: arrays of inconsistent shapes")
    return raw, labeled
