"""`sce-sim record --work-dir`: a recording killed halfway continues after its --out was
deleted (as DVC deletes a stage's outputs), and lands in --out only when complete."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from sim.errors import SimError
from sim.work_dir import fingerprint, publish, work_folder

REPO = Path(__file__).resolve().parents[2]
SETTINGS = ["--tasks", "lift", "--demos-per-task", "4", "--image-size", "32", "--cameras", ""]


def _record(out: Path, work: Path) -> subprocess.Popen[bytes]:
    code = "from sim.cli import app; app()"
    args = [sys.executable, "-c", code, "record", *SETTINGS, "--out", str(out)]
    return subprocess.Popen(
        [*args, "--work-dir", str(work)], cwd=REPO, stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL, env={**os.environ, "MUJOCO_GL": "egl"},
    )


def test_a_killed_recording_continues_in_its_work_folder(tmp_path: Path) -> None:
    out, work_dir = tmp_path / "demos", tmp_path / "work"
    process = _record(out, work_dir)
    deadline = time.monotonic() + 300
    done: list[Path] = []
    while time.monotonic() < deadline and len(done) < 2:
        done = sorted(work_dir.glob("demos-*/lift/lift_00[0-9].phases.json"))
        time.sleep(0.1)
    process.send_signal(signal.SIGKILL)
    process.wait()
    assert len(done) >= 2, "the recorder never wrote two demos"
    assert not (out / "recording.json").exists()  # nothing half-done reaches --out
    kept = {p.name: p.stat().st_mtime_ns for p in done[:2]}
    shutil.rmtree(out, ignore_errors=True)  # what DVC does before it reruns the stage
    assert _record(out, work_dir).wait(timeout=300) == 0
    demos = sorted((out / "lift").glob("*.phases.json"))
    assert [p.name for p in demos] == [f"lift_00{i}.phases.json" for i in range(4)]
    # The demos recorded before the kill were kept, not recorded again.
    assert {n: (out / "lift" / n).stat().st_mtime_ns for n in kept} == kept
    assert (out / "recording.json").is_file()
    assert list(work_dir.iterdir()) == []


def test_other_settings_get_another_folder_and_stale_ones_go(tmp_path: Path) -> None:
    settings = {"tasks": "lift", "seed": 0}
    work = work_folder(tmp_path, Path("data/demos"), settings)
    assert work.name == f"demos-{fingerprint(settings)}"
    assert work_folder(tmp_path, Path("data/demos"), dict(settings)) == work
    work.mkdir()
    neighbour = tmp_path / f"demos-libero-{fingerprint(settings)}"  # another --out's
    neighbour.mkdir()
    other = work_folder(tmp_path, Path("data/demos"), {**settings, "seed": 1})
    assert other != work and not work.exists() and neighbour.is_dir()


def test_publish_replaces_the_output(tmp_path: Path) -> None:
    work, out = tmp_path / "work" / "demos-0", tmp_path / "demos"
    (work / "lift").mkdir(parents=True)
    (work / "lift" / "new.hdf5").write_text("new")
    (out / "lift").mkdir(parents=True)
    (out / "lift" / "old.hdf5").write_text("old")
    publish(work, out)
    assert [p.name for p in (out / "lift").iterdir()] == ["new.hdf5"]
    assert not work.exists()
    with pytest.raises(SimError, match="no recording"):
        publish(work, out)
