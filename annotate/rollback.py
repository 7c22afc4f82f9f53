"""What a failed run leaves in its shards folder: nothing that blocks the corrected rerun.

A run that stops on an error (a missing role, a damaged file, a layout that does not fit) is
closed on disk from the last committed manifest, not from the run's in-memory state:

- it committed nothing: its run entry is removed, as if it had never started; a folder that the
  run created and that holds nothing else (the manifest, its lock files) is removed;
- it committed some episodes (earlier flushes): the entry is closed as failed (`finished` set,
  `failed` says why) and those episodes stay: a rerun skips them as already annotated.

Either way no run stays "interrupted", so the corrected command, with any settings, starts a
new run without `--resume`. A run killed outright (kill -9, power loss) cannot close itself: the
next run then names `--resume` and `--abandon` (`interrupted_message`).
"""

from __future__ import annotations

import shutil
from pathlib import Path

from annotate.errors import AnnotateError
from contract import ContractError
from contract.manifest import MANIFEST, SKILLBASE_COPY, RunRecord, load_or_new, save_manifest
from contract.schema import DATA_DIR
from skillbase import utc_now

# Files a run creates in a new folder before it commits anything: the lock files of the
# manifest and of the folder's skill base copy (flock locks; released when the run ends).
_OWN_FILES = (MANIFEST, f"{MANIFEST}.lock", f"{SKILLBASE_COPY}.lock")


def close_failed_run(
    out: Path, run_id: str, reason: str, skipped: list[dict[str, str]], *, created: bool
) -> None:
    """Close run `run_id` of `out` after an error (see module docstring); the manifest lock
    must be held. created: the run made the folder `out` (then it may remove it)."""
    try:
        manifest = load_or_new(out)
    except ContractError as err:
        raise AnnotateError(str(err)) from err
    if not manifest.runs or manifest.runs[-1].run != run_id:
        return  # the run failed before its entry was written
    run = manifest.runs[-1]
    if run.episodes_added == 0:
        manifest.runs.pop()
        if not manifest.runs and created:
            remove_if_untouched(out)
            return
    else:
        run.finished = utc_now()
        run.failed = reason
        run.skipped = skipped
    if manifest.runs or (out / MANIFEST).exists():
        save_manifest(manifest, out)


def remove_if_untouched(out: Path) -> None:
    """Remove `out` when it holds only what a run writes before its first commit."""
    if not out.is_dir():
        return
    data = out / DATA_DIR
    if data.exists() and any(p.is_file() for p in data.rglob("*")):
        return  # a part file the manifest never listed: keep; the next run removes it
    if all(p.name in _OWN_FILES or p == data for p in out.iterdir()):
        shutil.rmtree(out, ignore_errors=True)


def interrupted_message(out: Path, run: RunRecord) -> str:
    """The error for a folder whose last run was killed before it could close itself."""
    return (
        f"{out}: run {run.run} (started {run.started}) was interrupted before it "
        f"finished; rerun with --resume to finish it with its settings, or with --abandon to "
        f"close it (keeping the {run.episodes_added} episodes it committed) "
        f"and start a new run with these settings"
    )
