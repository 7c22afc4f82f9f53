"""`sce-train --work-dir`: a killed run continues after DVC deleted its --out."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
import torch

from contract.run_dir import RunDir
from tests.train.conftest import (
    TASKS,
    run_kill_driver,
    stage_weights,
    tiny_cli_args,
    tiny_config,
)
from train.errors import TrainError
from train.work_dir import fingerprint, publish, work_folder


def test_a_killed_run_continues_after_its_out_was_deleted(shards: Path, tmp_path: Path) -> None:
    base = tiny_cli_args(shards, tmp_path, steps=8)
    whole = run_kill_driver(*base, "--out", tmp_path / "whole")
    assert whole.returncode == 0, whole.stderr
    work, out = tmp_path / "work", tmp_path / "run"
    killed = run_kill_driver(*base, "--out", out, "--work-dir", work, env={"SCE_TEST_KILL": "1:5"})
    assert killed.returncode == -9
    assert not (out / "stages.json").exists()  # nothing half-finished in --out
    [folder] = list(work.iterdir())
    assert folder.name.startswith("run-") and RunDir(folder).completed_stages() == [0]
    # What `dvc repro` does before it runs the stage again: --out goes, other outputs stay.
    shutil.rmtree(out, ignore_errors=True)
    (out / "eval").mkdir(parents=True)
    resumed = run_kill_driver(*base, "--out", out, "--work-dir", work)
    assert resumed.returncode == 0, resumed.stderr
    assert "continuing the interrupted run" in resumed.stderr
    assert list(work.iterdir()) == [] and (out / "eval").is_dir()
    assert RunDir(out).completed_stages() == list(range(len(TASKS)))
    for stage in range(len(TASKS)):
        a, b = stage_weights(tmp_path / "whole", stage), stage_weights(out, stage)
        for name in a:
            assert torch.equal(a[name], b[name]), (stage, name)


def test_other_inputs_get_another_folder_and_stale_ones_go(shards: Path, tmp_path: Path) -> None:
    config = tiny_config("sce", steps=8)
    key = fingerprint(config, shards, ["lift"])
    assert key == fingerprint(config, shards, ["lift"])
    assert key != fingerprint(tiny_config("sce", steps=9), shards, ["lift"])
    assert key != fingerprint(tiny_config("er", steps=8), shards, ["lift"])
    assert key != fingerprint(config, shards, ["lift", "stack"])
    work_dir = tmp_path / "work"
    old = work_dir / "run-0123456789abcdef"
    old.mkdir(parents=True)
    (old / "stages.json").write_text("{}")
    others = [work_dir / "other-0123456789abcdef", work_dir / "run-s0-0123456789abcdef"]
    for other in others:
        other.mkdir()
    folder, resume = work_folder(work_dir, tmp_path / "run", key)
    assert folder == work_dir / f"run-{key}" and not resume
    assert not old.exists()
    assert all(other.exists() for other in others)  # other runs' folders are left alone


def test_publish_needs_a_finished_plan(tmp_path: Path) -> None:
    work = tmp_path / "work" / "run-x"
    (work / "checkpoints").mkdir(parents=True)
    with pytest.raises(TrainError, match="no finished run"):
        publish(work, tmp_path / "run")
    (work / "stages.json").write_text("{}")
    (tmp_path / "run" / "checkpoints").mkdir(parents=True)
    (tmp_path / "run" / "checkpoints" / "stale.pt").write_text("old")
    publish(work, tmp_path / "run")
    assert not work.exists()
    assert sorted(p.name for p in (tmp_path / "run").iterdir()) == ["checkpoints", "stages.json"]
    assert not (tmp_path / "run" / "checkpoints" / "stale.pt").exists()
