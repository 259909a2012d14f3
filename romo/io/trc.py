"""TRC (OpenSim / Motion Analysis) marker files: write a labeled take."""
from __future__ import annotations

import os

import numpy as np

from romo.io.whole import written_whole


def write_trc(path: str | os.PathLike, marker_names, markers: np.ndarray, rate: float, units: str = "mm") -> None:
    """Writes labeled markers (T, N, 3) in metres (NaN: not seen, left blank) as TRC.

    Axes are written as they are (romo's Z up); `units` is 'mm' or 'm'. Written whole.
    """
    scale = {"mm": 1000.0, "m": 1.0}.get(units)
    if scale is None:
        raise ValueError(f"units: expected 'mm' or 'm', got {units!r}")
    markers = np.asarray(markers, np.float64)
    names = [str(n) for n in marker_names]
    if markers.ndim != 3 or markers.shape[1:] != (len(names), 3):
        raise ValueError(f"markers: expected (T, {len(names)}, 3), got {markers.shape}")
    T, N, _ = markers.shape
    name = os.path.basename(os.fspath(path))
    lines = [
        f"PathFileType\t4\t(X/Y/Z)\t{name}",
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames",
        f"{rate:g}\t{rate:g}\t{T}\t{N}\t{units}\t{rate:g}\t1\t{T}",
        "Frame#\tTime\t" + "\t\t\t".join(names),
        "\t\t" + "\t".join(f"X{i + 1}\tY{i + 1}\tZ{i + 1}" for i in range(N)),
        "",
    ]
    for t in range(T):
        vals = ["" if not np.isfinite(v) else f"{v * scale:.5f}" for v in markers[t].ravel()]
        lines.append(f"{t + 1}\t{t / rate:.6f}\t" + "\t".join(vals))
    with written_whole(path) as tmp, open(tmp, "w") as f:
        f.write("\n".join(lines) + "\n")
