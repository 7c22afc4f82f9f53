"""Work folders: a DVC stage's output built elsewhere, then moved into place when complete.

DVC deletes a stage's outputs before it runs the stage again, so a recording, training run or
evaluation killed halfway would start from nothing under `dvc repro`. Each tool can instead
work in `WORK_DIR/<out name>-<key>/`, where an interrupted invocation finds its folder again,
and move the result into place once it is finished. What the key names (settings, inputs, a
path) is each tool's own; the folder naming, the removal of stale folders and the final move
are the same for all and live here.
"""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path

KEY_LENGTH = 16
_HEX = frozenset("0123456789abcdef")


def key_of(data: bytes) -> str:
    """`KEY_LENGTH` hex digits of `data`'s sha256."""
    return hashlib.sha256(data).hexdigest()[:KEY_LENGTH]


def is_work_folder_of(folder: Path, out_name: str) -> bool:
    """Whether `folder` is named `<out_name>-<key>`. `er` must not take `er-s0-<key>` (another
    output's folder) for its own, so the rest of the name must be exactly a key."""
    base, _, key = folder.name.rpartition("-")
    return base == out_name and len(key) == KEY_LENGTH and set(key) <= _HEX


def prune_stale(work_dir: Path, out_name: str, keep: Path) -> None:
    """Remove the work folders of `out_name` other than `keep`: they were made for other
    inputs, so nothing in them is this invocation's; other outputs' folders are left alone."""
    if not work_dir.is_dir():
        return
    for stale in work_dir.glob(f"{out_name}-*"):
        if is_work_folder_of(stale, out_name) and stale != keep and stale.is_dir():
            shutil.rmtree(stale)


def remove(path: Path) -> None:
    """Remove `path` whatever it is: a folder (not followed if a link), a file or a link."""
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    elif path.exists() or path.is_symlink():
        path.unlink()


def move_replacing(source: Path, target: Path) -> None:
    """Move `source` to `target`, replacing what is there (a rename on one filesystem)."""
    remove(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    shutil.move(str(source), str(target))
