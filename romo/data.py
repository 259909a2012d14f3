"""Where romo finds the public data it may use (never shipped with the package)."""
from __future__ import annotations

import os
import pathlib


def shared_data_dir() -> pathlib.Path | None:
    """$ROMO_SHARED_DATA, else ../shared/data from the working directory; None if neither exists."""
    env = os.environ.get("ROMO_SHARED_DATA")
    for path in ([pathlib.Path(env)] if env else []) + [pathlib.Path.cwd().parent / "shared" / "data"]:
        if path.is_dir():
            return path
    return None


def occlusion_stats_dir(explicit: str | os.PathLike | None = None) -> pathlib.Path:
    """The folder holding front_waist.npz and ten_finger.npz (real occlusion statistics)."""
    if explicit is not None:
        path = pathlib.Path(explicit)
    else:
        root = shared_data_dir()
        path = root / "occlusion" if root else None
    if path is None or not (path / "front_waist.npz").is_file() or not (path / "ten_finger.npz").is_file():
        raise ValueError(
            f"real occlusion statistics not found{f' in {path}' if path else ''}: pass a folder holding "
            "front_waist.npz and ten_finger.npz (or set ROMO_SHARED_DATA to the data folder holding occlusion/)"
        )
    return path
