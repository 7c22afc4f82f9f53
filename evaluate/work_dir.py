"""An evaluation stored in a work folder while it runs, then moved into RUN_DIR/eval.

DVC deletes a stage's outputs before it runs the stage again, so an evaluation killed halfway
(the full profile evaluates for ~18 min per run) would start from nothing under `dvc repro`,
although `sce-eval` itself resumes RUN_DIR/eval. With `sce-eval RUN_DIR --work-dir W` the
episodes are stored in `W/<run name>-eval-<key>/`, where an interrupted invocation for the same
run directory finds them, and the folder becomes RUN_DIR/eval once every stage is evaluated.

The key names the run directory's path, not its content: what decides an episode is checked
stage by stage where the episodes are read back (the checkpoint's sha256 and the settings, see
`evaluate.stage_eval`), so a run trained again reuses nothing of the old one.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from contract.run_dir import EVAL
from contract.work_dir import key_of, move_replacing
from evaluate.errors import EvaluateError


def work_folder(work_dir: Path, run_dir: Path) -> Path:
    """The folder `run_dir`'s episodes are stored in while it is evaluated. Episodes already
    in RUN_DIR/eval (an evaluation without --work-dir) are moved there to be continued."""
    key = key_of(str(run_dir.resolve()).encode())
    work = work_dir / f"{run_dir.name}-eval-{key}"
    done = run_dir / EVAL
    if not work.exists() and done.is_dir():
        work.parent.mkdir(parents=True, exist_ok=True)
        shutil.move(str(done), str(work))
    work.mkdir(parents=True, exist_ok=True)
    return work


def publish(work: Path, run_dir: Path) -> Path:
    """Make the finished evaluation in `work` RUN_DIR/eval (a rename on one filesystem)."""
    if not work.is_dir():
        raise EvaluateError(f"{work}: no evaluation to move to {run_dir / EVAL}")
    out = run_dir / EVAL
    move_replacing(work, out)
    return out
