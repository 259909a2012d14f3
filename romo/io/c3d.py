"""C3D captures: read (py-c3d, then ezc3d) and write labeled takes (ezc3d).

Reading tries py-c3d first and ezc3d second. Measured on the 25 files of
../shared/data/c3d: where both read a file their points, labels, rates and
model-output lists agree (to 1e-3 mm); py-c3d also reads the big-endian
SGI/MIPS files and the truncated Dance file that ezc3d refuses, and rejects
the broken files at once where ezc3d takes 8-25 s to fail; ezc3d reads the
file without labels that py-c3d refuses.

Needs the extra: ``pip install romo[c3d]``. Points are converted from
POINT:UNITS to metres (files without units are taken as millimetres, the C3D
default) and kept in the file's axes, Z up for the usual lab set-ups (pass
``up="y"`` for a Y-up file). Points that are model outputs (POINT:ANGLES,
FORCES, MOMENTS, POWERS, SCALARS) are left out; subject prefixes
(``Name:RASI``) are split off; unlabeled trajectories (``*12`` or empty
labels) become the raw point cloud.
"""
from __future__ import annotations

import os
import re
import struct
from dataclasses import dataclass

import numpy as np

from romo.io.axes import Y_UP_TO_Z_UP
from romo.io.whole import written_whole
from romo.takes import RawTake

UNIT_SCALE = {"mm": 0.001, "cm": 0.01, "m": 1.0, "dm": 0.1, "in": 0.0254}
MODEL_OUTPUT_GROUPS = ("ANGLES", "FORCES", "MOMENTS", "POWERS", "SCALARS", "REACTIONS")
_UNLABELED = re.compile(r"^\*\d+$|^$")


def _need(module: str):
    try:
        return __import__(module)
    except ImportError:
        raise ImportError(f"reading and writing C3D needs {module}: pip install 'romo[c3d]'") from None


@dataclass(frozen=True, eq=False)
class C3dCapture:
    """A C3D capture in romo's units.

    Attributes:
        marker_names: N labels of the labeled trajectories (subject prefix removed).
        subjects: N subject names ('' without a prefix).
        markers: (T, N, 3) float32 metres, NaN where a marker is not seen.
        unlabeled: (T, U, 3) float32 metres, the unlabeled trajectories, NaN where absent.
        rate: point frame rate, Hz.
        units: the file's POINT:UNITS ('' if absent).
        path: the file read.
    """

    marker_names: tuple[str, ...]
    subjects: tuple[str, ...]
    markers: np.ndarray
    unlabeled: np.ndarray
    rate: float
    units: str
    path: str

    @property
    def n_frames(self) -> int:
        return self.markers.shape[0]

    def raw_cloud(self, include_labeled: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """All points seen in each frame as a raw cloud: points (P, 3) float32, offsets (T + 1,)."""
        parts = [self.unlabeled] + ([self.markers] if include_labeled else [])
        allp = np.concatenate(parts, axis=1) if parts else np.zeros((self.n_frames, 0, 3), np.float32)
        seen = np.isfinite(allp).all(-1)
        offsets = np.r_[0, np.cumsum(seen.sum(1))].astype(np.int64)
        return allp[seen].astype(np.float32), offsets

    def raw_take(self, include_labeled: bool = True) -> RawTake:
        """raw_cloud as a RawTake (points (P, 3) float32 metres, offsets (T + 1,)) at the capture's rate.

        Raises ValueError naming the file when it gives no frame rate (a file without point
        frames may read with POINT:RATE 0: there is nothing to label in it)."""
        if not self.rate > 0:
            raise ValueError(f"{self.path}: no point frame rate (POINT:RATE {self.rate:g}, {self.n_frames} point "
                             f"frames): expected a capture with point data")
        return RawTake(*self.raw_cloud(include_labeled), self.rate)


def _ezc3d_read(path):
    ezc3d = _need("ezc3d")
    c = ezc3d.c3d(path)
    P = c["parameters"]["POINT"]
    labels = list(P["LABELS"]["value"]) if "LABELS" in P else []
    for extra in ("LABELS2", "LABELS3", "LABELS4"):
        if extra in P:
            labels += list(P[extra]["value"])
    pts = np.asarray(c["data"]["points"][:3], np.float64).transpose(2, 1, 0)  # (T, M, 3), NaN = invalid
    units = P["UNITS"]["value"][0] if "UNITS" in P and len(P["UNITS"]["value"]) else ""
    rate = float(P["RATE"]["value"][0]) if "RATE" in P and len(P["RATE"]["value"]) else 0.0
    model = set()
    for g in MODEL_OUTPUT_GROUPS:
        if g in P:
            model.update(str(v).strip() for v in P[g]["value"])
    return labels, pts, units, rate, model


def _pyc3d_read(path):
    c3d = _need("c3d")
    import warnings

    with open(path, "rb") as f, warnings.catch_warnings():
        # py-c3d warns about each oddity it reads past (inconsistent blocks, early EOF);
        # what it returns is what the file holds.
        warnings.simplefilter("ignore")
        reader = c3d.Reader(f)
        labels = [str(s).strip() for s in reader.point_labels]
        for extra in ("POINT:LABELS2", "POINT:LABELS3", "POINT:LABELS4"):  # beyond 255 points
            p = reader.get(extra)
            if p is not None:
                labels += [str(s).strip() for s in p.string_array]
        frames = [p.copy() for _, p, _ in reader.read_frames(copy=False, analog_transform=False)]
        units_param = reader.get("POINT:UNITS")
        units = units_param.string_value.strip() if units_param is not None else ""
        model = set()
        for g in MODEL_OUTPUT_GROUPS:
            p = reader.get(f"POINT:{g}")
            if p is not None:
                try:
                    model.update(s.strip() for s in p.string_array)
                except (AttributeError, ValueError, TypeError):
                    pass
        rate = float(reader.point_rate)
    pts = np.stack(frames).astype(np.float64) if frames else np.zeros((0, len(labels), 5))
    xyz = pts[..., :3].copy()
    xyz[pts[..., 3] < 0] = np.nan  # residual -1: invalid
    return labels, xyz, units, rate, model


def read_c3d(path: str | os.PathLike, up: str = "z") -> C3dCapture:
    """Reads a C3D file (the file is never modified).

    Raises:
        ValueError: an empty, truncated or broken file, saying what could not be read.
        ImportError: neither backend is installed (``pip install 'romo[c3d]'``).
    """
    path = os.fspath(path)
    if up not in ("z", "y"):
        raise ValueError(f"up: expected 'z' or 'y', got {up!r}")
    if not os.path.isfile(path):
        raise ValueError(f"{path}: no such file")
    if os.path.getsize(path) < 512:
        raise ValueError(f"{path}: not a C3D file (only {os.path.getsize(path)} bytes; a C3D header alone is 512)")
    try:
        labels, pts, units, rate, model = _pyc3d_read(path)
    except ImportError:
        raise
    except (struct.error, EOFError, ValueError) as e:
        # The bytes themselves do not parse: ezc3d fails on these too, only slower.
        raise ValueError(f"{path}: cannot read this C3D file (broken header or parameter section: {e})") from None
    except Exception as first:  # py-c3d chokes on some metadata (a missing label list...): ezc3d may not
        try:
            labels, pts, units, rate, model = _ezc3d_read(path)
        except ImportError:
            raise
        except Exception as e:
            raise ValueError(f"{path}: cannot read this C3D file (py-c3d: {first}; ezc3d: {e})") from None
    M = pts.shape[1]
    labels = (labels + [""] * M)[:M]  # POINT:USED may be below the label count, or above it
    unit = str(units).strip().lower()
    if unit and unit not in UNIT_SCALE:
        raise ValueError(f"{path}: unknown POINT:UNITS {units!r}; expected one of {sorted(UNIT_SCALE)}")
    pts = pts * UNIT_SCALE.get(unit, 0.001)
    pts[np.all(pts == 0, axis=-1)] = np.nan  # an all-zero point is the legacy 'invalid'
    if up == "y":
        pts = pts @ Y_UP_TO_Z_UP.T
    names, subjects, lab_idx, unl_idx = [], [], [], []
    for i, raw in enumerate(labels):
        label = str(raw).strip()
        if label in model:
            continue
        subject, _, bare = label.rpartition(":")
        if _UNLABELED.match(bare):
            unl_idx.append(i)
        else:
            names.append(bare)
            subjects.append(subject)
            lab_idx.append(i)
    if not rate > 0 and pts.shape[0]:
        raise ValueError(f"{path}: POINT:RATE missing or zero")
    return C3dCapture(tuple(names), tuple(subjects), pts[:, lab_idx].astype(np.float32), pts[:, unl_idx].astype(np.float32),
                      float(rate), str(units).strip(), path)


def write_c3d(path: str | os.PathLike, marker_names, markers: np.ndarray, rate: float,
              residuals: np.ndarray | None = None) -> None:
    """Writes labeled markers (T, N, 3) in metres (NaN: not seen) to a C3D file in millimetres.

    NaN gaps become invalid points (residual -1); `residuals` (T, N) in metres, else 0 for
    seen points. Written whole: a temporary file, then renamed.
    """
    ezc3d = _need("ezc3d")
    markers = np.asarray(markers, np.float64)
    names = [str(n) for n in marker_names]
    if markers.ndim != 3 or markers.shape[1:] != (len(names), 3):
        raise ValueError(f"markers: expected (T, {len(names)}, 3), got {markers.shape}")
    if not rate > 0:
        raise ValueError(f"rate: expected > 0, got {rate}")
    T, N, _ = markers.shape
    seen = np.isfinite(markers).all(-1)
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [float(rate)]
    c["parameters"]["POINT"]["LABELS"]["value"] = names
    c["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    data = np.ones((4, N, T))
    data[:3] = np.where(seen[..., None], markers * 1000.0, 0.0).transpose(2, 1, 0)
    c["data"]["points"] = data
    res = np.zeros((1, N, T)) if residuals is None else np.asarray(residuals, np.float64).T[None] * 1000.0
    res[0][~seen.T] = -1.0
    c["data"]["meta_points"] = {"residuals": res, "camera_masks": np.zeros((7, N, T), bool)}
    with written_whole(path, ".c3d") as tmp:
        c.write(tmp)
