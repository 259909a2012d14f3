"""Files written whole or not at all: into a temporary file beside the target, then
renamed over it, so that a reader never sees half a file and a failed write leaves the
target as it was."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator


@contextlib.contextmanager
def written_whole(path: str | os.PathLike, extension: str = "") -> Iterator[str]:
    """Yields the temporary path to write to; renames it over `path` once the block ends.

    extension: what the temporary name must end with for the writer (".npz" for numpy's
        savez, which would append it otherwise; ".c3d" for ezc3d).

    The temporary file lies in the target's folder (a rename within one file system is
    atomic) and holds the process id, so that two processes writing the same target do
    not share it. If the block raises, or leaves no file behind (ezc3d's write returns
    without a word when it cannot open the file), the temporary file is removed and the
    target is left as it was. A missing folder raises FileNotFoundError naming the folder,
    before anything is written.
    """
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise FileNotFoundError(f"{path}: its folder {folder} does not exist")
    if os.path.isdir(path):
        raise IsADirectoryError(f"{path}: is a folder, expected a file path")
    tmp = f"{path}.{os.getpid()}.tmp{extension}"
    try:
        yield tmp
        if not os.path.isfile(tmp):
            raise OSError(f"{path}: nothing was written (could not write {tmp})")
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.remove(tmp)
        raise
