"""A recording made in a work folder named by its settings, then moved to its final place.

DVC deletes a stage's outputs before it runs the stage again, so a recording killed halfway (the
full profile records for ~28 min) would start from nothing under `dvc repro`, although the
recorder itself resumes a folder. With `sce-sim record --work-dir W` the demos are recorded into
`W/<out name>-<fingerprint>/`, where an interrupted invocation with the same settings finds
them, and the folder is moved into `--out` once every demo is there.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from contract.work_dir import key_of, move_replacing, prune_stale
from sim.errors import SimError


def fingerprint(settings: dict[str, Any]) -> str:
    """16 hex digits naming everything that decides a recording's content."""
    text = json.dumps(settings, sort_keys=True, default=str)
    return key_of(text.encode())


def work_folder(work_dir: Path, out: Path, settings: dict[str, Any]) -> Path:
    """The folder to record into. Folders of the same `out` made with other settings are stale
    (their demos would not be these) and removed; other outputs' folders are left alone."""
    work = work_dir / f"{out.name}-{fingerprint(settings)}"
    prune_stale(work_dir, out.name, work)  # `demos` never takes `demos-libero-<key>`
    return work


def publish(work: Path, out: Path) -> None:
    """Replace `out` by the finished recording in `work` (a rename on one filesystem)."""
    if not work.is_dir():
        raise SimError(f"{work}: no recording to move to {out}")
    move_replacing(work, out)
