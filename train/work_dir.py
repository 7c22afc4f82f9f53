"""A run trained in a work folder named by its inputs, then moved to its final place.

DVC deletes a stage's outputs before it runs the stage again, so a training run killed halfway
(a crash, the end of a working session) would start from scratch under `dvc repro`. With
`sce-train --work-dir W`, the run lives in `W/<out name>-<fingerprint>/` until it is finished and
is then moved into `--out`; an interrupted invocation with the same inputs (config, shards,
stages) finds its folder and continues from the last checkpoint, and different inputs get a
different folder, so a changed parameter never resumes an old run.
"""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path

from contract.manifest import MANIFEST
from contract.run_dir import RunDir
from contract.work_dir import KEY_LENGTH, move_replacing, prune_stale
from train.config import TrainConfig, dump_config
from train.errors import TrainError


def fingerprint(
    config: TrainConfig,
    shards: Path,
    stage_tasks: list[str] | None = None,
    stages_file: Path | None = None,
    pretrain_shards: Path | None = None,
    pretrain_tasks: list[str] | None = None,
) -> str:
    """16 hex digits naming everything that decides a run's result."""
    digest = hashlib.sha256(dump_config(config).encode())
    digest.update(repr(stage_tasks).encode())
    if pretrain_tasks:  # only when given, so the keys of runs without it stay what they were
        digest.update(repr(pretrain_tasks).encode())
    for path in (shards / MANIFEST, stages_file, pretrain_shards):
        if path is not None and path.is_dir():
            path = path / MANIFEST
        digest.update(path.read_bytes() if path is not None and path.is_file() else b"-")
    return digest.hexdigest()[:KEY_LENGTH]


def work_folder(work_dir: Path, out: Path, key: str) -> tuple[Path, bool]:
    """The folder to train in and whether it holds a run to resume. Folders of the same
    `--out` made for other inputs are stale and removed."""
    work = work_dir / f"{out.name}-{key}"
    prune_stale(work_dir, out.name, work)
    resume = RunDir(work).plan.is_file()
    if work.exists() and not resume:  # killed before its plan was written: nothing to keep
        shutil.rmtree(work)
    return work, resume


def publish(work: Path, out: Path) -> None:
    """Move a finished run's files into `out`, replacing what they replace and leaving the rest
    (another stage's outputs, e.g. `eval/`), then remove the work folder."""
    plan = RunDir(work).plan
    if not plan.is_file():
        raise TrainError(f"{work}: no finished run to move to {out}")
    out.mkdir(parents=True, exist_ok=True)
    # The plan goes last: a reader that finds stages.json in `out` finds the whole run.
    entries = sorted(work.iterdir(), key=lambda p: p == plan)
    for entry in entries:
        move_replacing(entry, out / entry.name)
    work.rmdir()
