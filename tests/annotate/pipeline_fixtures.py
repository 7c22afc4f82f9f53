"""Helpers of the `sce-annotate` run tests: recorded demo sets, CLI runs, shard folder checks.

Run as a module it is `sce-annotate` with an optional crash point: SCE_TEST_CRASH=<point>:<n>
SIGKILLs the process at the n-th time the run reaches <point>, which times a kill -9 exactly
where an outside `kill` can hardly land (inside a part write, between the skill base commit and
the manifest). The points (see `_install`):

    write_part_before   before the n-th part is written (nothing of that flush on disk)
    write_table         after the n-th row group went into a part's temporary file
    write_part_after    after the n-th part was renamed into place (not yet committed)
    commit              after the n-th skill base commit (the manifest does not know it yet)
    manifest_replace    after the n-th manifest's temporary file is written, before its rename

    SCE_TEST_CRASH=commit:2 python -m tests.annotate.pipeline_fixtures DEMOS --out SHARDS ...
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[2]
CRASH_ENV = "SCE_TEST_CRASH"
SCE_ANNOTATE = str(Path(sys.executable).with_name("sce-annotate"))
CRASH_DRIVER = [sys.executable, "-m", "tests.annotate.pipeline_fixtures"]
EPOCH = "1700000000"  # SOURCE_DATE_EPOCH of the reproducible runs


def record(root: Path, plan: Sequence[tuple[str, str]], demos: int, image_size: int = 32
           ) -> dict[str, list[Path]]:
    """Record `demos` demos of each (task, format) under `root`; task -> its demo paths."""
    from sim.recording import RecordConfig, record_demos

    out: dict[str, list[Path]] = {}
    for task, fmt in plan:
        folder = root / f"{task}-{fmt}"
        record_demos(RecordConfig(tasks=(task,), demos_per_task=demos, fmt=fmt, out=folder,
                                  image_size=image_size))
        out[task] = sorted(p for p in (folder / task).iterdir()
                           if not p.name.endswith(".phases.json"))
    return out


def gather(dest: Path, demos: Iterable[Path]) -> Path:
    """A demo folder `dest/<task>/<demo>` holding copies of `demos` (files or bag folders)."""
    for demo in demos:
        target = dest / demo.parent.name / demo.name
        target.parent.mkdir(parents=True, exist_ok=True)
        if demo.is_dir():
            shutil.copytree(demo, target)
        else:
            shutil.copy2(demo, target)
    return dest


def parquet_files(out: Path) -> dict[str, bytes]:
    """Every part of a shards folder: path relative to `out` -> bytes."""
    return {str(p.relative_to(out)): p.read_bytes() for p in sorted(out.glob("data/**/*"))
            if p.is_file()}


def manifest(out: Path) -> dict[str, Any]:
    return json.loads((out / "manifest.json").read_text(encoding="utf-8"))


def assert_consistent(out: Path) -> dict[str, Any] | None:
    """The invariants a shards folder keeps after any kill: a valid manifest (or none yet)
    whose parts exist with their recorded sha256 and whose episodes point into those parts."""
    if not (out / "manifest.json").exists():
        return None
    data = manifest(out)
    for name, part in data["parts"].items():
        assert hashlib.sha256((out / name).read_bytes()).hexdigest() == part["sha256"], name
    for episode in data["episodes"]:
        assert episode["file"] in data["parts"]
    ids = [e["episode_id"] for e in data["episodes"]]
    assert len(ids) == len(set(ids))
    assert [e["episode_index"] for e in data["episodes"]] == list(range(len(ids)))
    if data["skillbase"]:
        # The copy is written before the manifest: after a kill it may be one version ahead.
        copy = (out / "skillbase.json").read_bytes()
        version = json.loads(copy)["version"]
        assert version >= data["skillbase"]["version"]
        if version == data["skillbase"]["version"]:
            assert hashlib.sha256(copy).hexdigest() == data["skillbase"]["sha256"]
    return data


def cli_env(**extra: str) -> dict[str, str]:
    env = dict(os.environ, SOURCE_DATE_EPOCH=EPOCH, PYTHONPATH=str(REPO),
               no_proxy="127.0.0.1,localhost", NO_PROXY="127.0.0.1,localhost")
    env.pop(CRASH_ENV, None)
    env.update(extra)
    return env


def run_cli(args: Sequence[str], *, crash: str | None = None, timeout: float = 120.0,
            ) -> subprocess.CompletedProcess[str]:
    """`sce-annotate ARGS` in a fresh process (through the crash driver when `crash`)."""
    command = [*CRASH_DRIVER, *args] if crash else [SCE_ANNOTATE, *args]
    env = cli_env(**({CRASH_ENV: crash} if crash else {}))
    return subprocess.run(command, cwd=REPO, env=env, capture_output=True, text=True,
                          timeout=timeout, check=False)


# --- the crash driver ----------------------------------------------------------------------


def _die() -> None:
    os.kill(os.getpid(), signal.SIGKILL)


def _before(fn: Callable[..., Any], nth: int) -> Callable[..., Any]:
    calls = [0]

    def wrapper(*args: Any, **kwargs: Any) -> Any:
        calls[0] += 1
        if calls[0] == nth:
            _die()
        return fn(*args, **kwargs)

    return wrapper


def _after(fn: Callable[..., Any], nth: int) -> Callable[..., Any]:
    calls = [0]

    def wrapper(*args: Any, **kwargs: Any) -> Any:
        result = fn(*args, **kwargs)
        calls[0] += 1
        if calls[0] == nth:
            _die()
        return result

    return wrapper


class _OsWithReplace:
    """`os` for one module, with its own `replace` (the real module stays untouched)."""

    def __init__(self, replace: Callable[..., Any]) -> None:
        self.replace = replace

    def __getattr__(self, name: str) -> Any:
        return getattr(os, name)


def _install(point: str, nth: int) -> None:
    import pyarrow.parquet as pq

    import annotate.pipeline
    import contract.atomic
    import skillbase.store

    if point == "write_part_before":
        annotate.pipeline.write_part = _before(annotate.pipeline.write_part, nth)
    elif point == "write_table":
        pq.ParquetWriter.write_table = _after(pq.ParquetWriter.write_table, nth)  # type: ignore[method-assign]
    elif point == "write_part_after":
        annotate.pipeline.write_part = _after(annotate.pipeline.write_part, nth)
    elif point == "commit":
        store = skillbase.store.LockedSession
        store.commit = _after(store.commit, nth)  # type: ignore[method-assign]
    elif point == "manifest_replace":
        # contract.atomic renames the parts too: only the manifest's renames count.
        manifest_replace = _before(os.replace, nth)

        def replace(src: Any, dst: Any, *args: Any, **kwargs: Any) -> Any:
            rename = manifest_replace if Path(dst).name == "manifest.json" else os.replace
            return rename(src, dst, *args, **kwargs)

        contract.atomic.os = _OsWithReplace(replace)  # type: ignore[assignment]
    else:
        raise SystemExit(f"unknown crash point {point!r}")


def main(argv: Sequence[str]) -> None:
    point, _, nth = os.environ.get(CRASH_ENV, "").partition(":")
    if point:
        _install(point, int(nth))
    from annotate.cli import app

    app(list(argv), prog_name="sce-annotate")


if __name__ == "__main__":
    main(sys.argv[1:])
