"""The held-out split of ../shared/data/motion: whole takes no training touches.

Held out (evaluation only):
- Bandai: every take of the styles 'old' and 'proud' (two of the 15 styles, all
  contents), and every take of the content 'dance-short' (an unusual motion);
- ManipNet: the 'teapot3' and 'wineglass3' takes (both hands).
Everything else trains. The rule works on file names, so it holds for any copy
of the data.
"""
from __future__ import annotations

import pathlib
import re

HELD_OUT_BANDAI_STYLES = ("old", "proud")
HELD_OUT_BANDAI_CONTENTS = ("dance-short",)
HELD_OUT_MANIPNET_TAKES = ("teapot3", "wineglass3")
TRAINING_GRASPS = 6  # ManipNet takes per hand side left to the training split (8 in the data)

_BANDAI = re.compile(r"^dataset-1_(?P<content>.+)_(?P<style>[a-z-]+)_(?P<id>\d+)\.bvh$")
_MANIPNET = re.compile(r"^(?P<take>.+)_(?P<side>left|right)Hand\.bvh$")


def is_held_out(path: str | pathlib.Path) -> bool:
    """Whether a Bandai or ManipNet take belongs to the held-out split."""
    name = pathlib.Path(path).name
    m = _BANDAI.match(name)
    if m:
        return m["style"] in HELD_OUT_BANDAI_STYLES or m["content"] in HELD_OUT_BANDAI_CONTENTS
    m = _MANIPNET.match(name)
    if m:
        return m["take"] in HELD_OUT_MANIPNET_TAKES
    raise ValueError(f"{name}: neither a Bandai (dataset-1_<content>_<style>_<id>.bvh) nor a ManipNet (<take>_<side>Hand.bvh) take")


def split(paths) -> tuple[list[pathlib.Path], list[pathlib.Path]]:
    """(train, held_out) lists of the given take files, each sorted."""
    paths = sorted(pathlib.Path(p) for p in paths)
    held = [p for p in paths if is_held_out(p)]
    return [p for p in paths if not is_held_out(p)], held
