"""A recording made in a work folder named by its settings, then moved to its final place.

DVC deletes a stage's outputs before it runs the stage again, so a recording killed halfway (the
full profile records for ~28 min) would start from nothing under `dvc repro`, although the
recorder itself resumes a folder. With `sce-sim record --work-dir W` the demos are recorded into
`W/<out name>-<fingerprint>/`, where an interrupted invocation with the same settings finds
them, and the folder is moved into `--out` once every demo is there.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path
from typing import Any

from sim.errors import SimError

KEY_LENGTH = 16
_HEX = set("0123456789abcdef")


def fingerprint(settings: dict[str, Any]) -> str:
    """16 hex digits naming everything that decides a recording's content."""
    text = json.dumps(settings, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:KEY_LENGTH]


def work_folder(work_dir: Path, out: Path, settings: dict[str, Any]) -> Path:
    """The folder to record into. Folders of the same `out` made with other settings are stale
    (their demos would not be these) and removed; other outputs' folders are left alone."""
    key = fingerprint(settings)
    work = work_dir / f"{out.name}-{key}"
    if work_dir.is_dir():
        for stale in work_dir.glob(f"{out.name}-*"):
            base, _, other = stale.name.rpartition("-")
            # `demos` must not take `demos-libero-<key>` for its own.
            mine = base == out.name and len(other) == KEY_LENGTH and set(other) <= _HEX
            if mine and stale != work and stale.is_dir():
                shutil.rmtree(stale)
    return work


def publish(work: Path, out: Path) -> None:
    """Replace `out` by the finished recording in `work` (a rename on one filesystem)."""
    if not work.is_dir():
        raise SimError(f"{work}: no recording to move to {out}")
    if out.is_dir() and not out.is_symlink():
        shutil.rmtree(out)
    elif out.exists() or out.is_symlink():
        out.unlink()
    out.parent.mkdir(parents=True, exist_ok=True)
    shutil.move(str(work), str(out))
