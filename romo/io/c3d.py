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


class LikeFileError(ValueError):
    """write_c3d(..., like=) cannot keep the rest of that file: missing, unreadable or not
    writable back by ezc3d, or not the capture of these frames. Its message starts "like:"."""


def _unit(units) -> str:
    """A POINT:UNITS value as a key of UNIT_SCALE ('mm' when empty, the C3D default).

    Raises:
        ValueError: a unit UNIT_SCALE does not know.
    """
    unit = str(units).strip().lower()
    if unit and unit not in UNIT_SCALE:
        raise ValueError(f"unknown POINT:UNITS {units!r}; expected one of {sorted(UNIT_SCALE)}")
    return unit or "mm"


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

    def _columns(self, include_labeled: bool) -> np.ndarray:
        """(T, U (+ N), 3) the trajectories the raw cloud is made of: the unlabeled ones, then the labeled."""
        return np.concatenate([self.unlabeled] + ([self.markers] if include_labeled else []), axis=1)

    def raw_cloud(self, include_labeled: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """All points seen in each frame as a raw cloud: points (P, 3) float32, offsets (T + 1,);
        in each frame, the unlabeled trajectories' points first, then the labeled ones', in file order."""
        columns = self._columns(include_labeled)
        seen = np.isfinite(columns).all(-1)
        offsets = np.r_[0, np.cumsum(seen.sum(1))].astype(np.int64)
        return columns[seen].astype(np.float32), offsets

    def unlabeled_points(self, point_labels: np.ndarray, include_labeled: bool = True) -> np.ndarray:
        """(T, K, 3) float32 metres, NaN elsewhere: the points of raw_cloud(include_labeled)
        whose label in point_labels (P,) is -1 (a ghost, or a marker of another suit), each
        kept in the file's trajectory it came from; the K trajectories that keep any point,
        in raw_cloud's order. write_c3d(..., unlabeled=) writes them beside the labels."""
        columns = self._columns(include_labeled)
        seen = np.isfinite(columns).all(-1)
        point_labels = np.asarray(point_labels)
        if point_labels.shape != (int(seen.sum()),):
            raise ValueError(f"point_labels: expected ({int(seen.sum())},), one per point of the raw cloud, "
                             f"got {point_labels.shape}")
        left = np.zeros(seen.shape, bool)
        left[seen] = point_labels < 0
        out = np.where(left[..., None], columns, np.nan).astype(np.float32)
        return out[:, left.any(0)]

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
    pts = np.asarray(c["data"]["points"][:3], np.float64).transpose(2, 1, 0)  # (T, M, 3), NaN = invalid
    return _point_strings(P, "LABELS"), pts, _point_units(P), _point_rate(P), _model_output_labels(P)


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
    try:
        pts = pts * UNIT_SCALE[_unit(units)]
    except ValueError as e:
        raise ValueError(f"{path}: {e}") from None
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
              residuals: np.ndarray | None = None, *, unlabeled: np.ndarray | None = None,
              like: str | os.PathLike | None = None) -> None:
    """Writes labeled markers (T, N, 3) in metres (NaN: not seen) to a C3D file.

    NaN gaps become invalid points (residual -1); `residuals` (T, N) in metres, else 0 for
    seen points. unlabeled: (T, U, 3) metres, more trajectories written after the markers
    as ``*0`` .. ``*U-1`` (the points no label took: C3dCapture.unlabeled_points).

    like: a C3D file (only read; ezc3d must read it) whose frames these are. The file
    written is that capture with its point trajectories replaced: it keeps the analog
    channels, events, force platforms and every other parameter group, the first frame,
    the points that are model outputs (POINT:ANGLES, FORCES, MOMENTS, POWERS, SCALARS,
    REACTIONS; after the trajectories, as they were) and POINT:UNITS (the markers are
    written in them; none: mm). Without it: a file of the markers alone, in mm.

    Written whole: a temporary file, then renamed.

    Raises:
        ValueError: shapes that do not match or a rate not > 0.
        LikeFileError (a ValueError, its message starting "like:"): ezc3d cannot read
            the `like` file or write its content back, or it has another point frame
            count or rate.
    """
    ezc3d = _need("ezc3d")
    markers = np.asarray(markers, np.float64)
    names = [str(n) for n in marker_names]
    if markers.ndim != 3 or markers.shape[1:] != (len(names), 3):
        raise ValueError(f"markers: expected (T, {len(names)}, 3), got {markers.shape}")
    if not rate > 0:
        raise ValueError(f"rate: expected > 0, got {rate}")
    T, N, _ = markers.shape
    if residuals is not None and np.shape(residuals) != (T, N):
        raise ValueError(f"residuals: expected ({T}, {N}), got {np.shape(residuals)}")
    if unlabeled is not None:
        unlabeled = np.asarray(unlabeled, np.float64)
        if unlabeled.ndim != 3 or unlabeled.shape[0] != T or unlabeled.shape[2] != 3:
            raise ValueError(f"unlabeled: expected ({T}, U, 3), got {unlabeled.shape}")
        names = names + [f"*{u}" for u in range(unlabeled.shape[1])]
        markers = np.concatenate([markers, unlabeled], 1)
        if residuals is not None:
            residuals = np.concatenate([np.asarray(residuals, np.float64), np.zeros(unlabeled.shape[:2])], 1)
    c, unit = (ezc3d.c3d(), "mm") if like is None else _like(ezc3d, like, T, rate)
    P = c["parameters"]["POINT"]
    data, res, masks = _point_arrays(markers, residuals, 1.0 / UNIT_SCALE[unit])
    descriptions = [""] * len(names)
    if like is not None:  # the model outputs follow, as the file holds them
        more = _model_outputs(c)
        names, descriptions = names + more[0], descriptions + more[1]
        data, res, masks = (np.concatenate([a, b], 1) for a, b in zip((data, res, masks), more[2:]))
        for extra in ("LABELS2", "LABELS3", "LABELS4", "DESCRIPTIONS2", "DESCRIPTIONS3", "DESCRIPTIONS4"):
            P.pop(extra, None)  # ezc3d writes the labels past 255 into LABELS2 itself
    for key, value in (("UNITS", [unit]), ("RATE", [float(rate)]), ("LABELS", names), ("DESCRIPTIONS", descriptions)):
        if key in P:
            P[key]["value"] = value
        else:
            c.add_parameter("POINT", key, value)
    c["data"]["points"] = data
    c["data"]["meta_points"] = {"residuals": res, "camera_masks": masks}
    with written_whole(path, ".c3d") as tmp:
        try:
            c.write(tmp)
        except Exception as e:  # ezc3d's checks of the rest of a file it read (ValueError, RuntimeError, ...)
            if like is None:
                raise
            raise LikeFileError(f"like: ezc3d cannot write the rest of {os.fspath(like)} back ({e})") from None


def _point_arrays(markers: np.ndarray, residuals: np.ndarray | None, scale: float):
    """ezc3d's points (4, M, T), residuals (1, M, T) and camera masks (7, M, T) of markers
    (T, M, 3) metres (NaN: not seen, residual -1) and residuals (T, M) metres or None (0),
    in the file's units (scale: file units per metre)."""
    T, M, _ = markers.shape
    seen = np.isfinite(markers).all(-1)
    data = np.ones((4, M, T))
    data[:3] = np.where(seen[..., None], markers * scale, 0.0).transpose(2, 1, 0)
    res = np.zeros((1, M, T)) if residuals is None else np.asarray(residuals, np.float64).T[None] * scale
    res[0][~seen.T] = -1.0
    return data, res, np.zeros((7, M, T), bool)


def _model_output_labels(P) -> set[str]:
    """The labels an ezc3d POINT group lists as model outputs (MODEL_OUTPUT_GROUPS)."""
    return {str(v).strip() for g in MODEL_OUTPUT_GROUPS if g in P for v in P[g]["value"]}


def _model_outputs(c):
    """The points of an ezc3d c3d that are model outputs, as stored: labels, descriptions,
    points (4, K, T), residuals (1, K, T) and camera masks (7, K, T)."""
    P = c["parameters"]["POINT"]
    labels, descriptions = _point_strings(P, "LABELS"), _point_strings(P, "DESCRIPTIONS")
    model = _model_output_labels(P)
    keep = [i for i, label in enumerate(labels) if label.strip() in model]
    T = np.shape(c["data"]["points"])[2]
    meta = c["data"].get("meta_points", {})
    res = np.asarray(meta["residuals"], np.float64)[:, keep] if "residuals" in meta else np.zeros((1, len(keep), T))
    masks = np.asarray(meta["camera_masks"], bool)[:, keep] if "camera_masks" in meta else np.zeros((7, len(keep), T), bool)
    return ([labels[i].strip() for i in keep], [descriptions[i] if i < len(descriptions) else "" for i in keep],
            np.asarray(c["data"]["points"], np.float64)[:, keep], res, masks)


def _point_strings(P, name: str) -> list[str]:
    """A POINT string list parameter with its continuations (NAME2, NAME3, NAME4: past 255 points)."""
    out = []
    for key in (name, name + "2", name + "3", name + "4"):
        if key in P:
            out += [str(v) for v in P[key]["value"]]
    return out


def _point_units(P) -> str:
    """POINT:UNITS of an ezc3d parameter group as written ('' when absent)."""
    return (_point_strings(P, "UNITS") or [""])[0]


def _point_rate(P) -> float:
    """POINT:RATE of an ezc3d parameter group in Hz (0 when absent)."""
    return float(P["RATE"]["value"][0]) if "RATE" in P and len(P["RATE"]["value"]) else 0.0


def _like(ezc3d, like, T: int, rate: float):
    """ezc3d's c3d of the file `like`, checked to have T point frames at `rate` Hz, and its
    unit (a key of UNIT_SCALE). Raises LikeFileError."""
    like = os.fspath(like)
    if not os.path.isfile(like):
        raise LikeFileError(f"like: {like}: no such file")
    try:
        c = ezc3d.c3d(like)
    except Exception as e:  # ezc3d raises RuntimeError or IndexError on what it cannot parse
        raise LikeFileError(f"like: ezc3d cannot read {like} ({e})") from None
    P = c["parameters"]["POINT"]
    frames = np.shape(c["data"]["points"])[2]
    like_rate = _point_rate(P)
    if frames != T or not np.isclose(like_rate, rate, rtol=1e-6):
        raise LikeFileError(f"like: {like} has {frames} point frames at {like_rate:g} Hz, the markers {T} at "
                            f"{rate:g} Hz")
    try:
        return c, _unit(_point_units(P))
    except ValueError as e:
        raise LikeFileError(f"like: {like}: {e}") from None
