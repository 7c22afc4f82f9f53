"""`sce-eval --work-dir`: a killed evaluation continues after DVC deleted RUN_DIR/eval."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from evaluate.cli import eval_app
from evaluate.errors import EvaluateError
from evaluate.stage_eval import EvalSettings, evaluate_stage
from evaluate.work_dir import publish, work_folder
from tests.evaluate.helpers import SMALL_EXPERT, kill_after_episodes, make_run

REPO = Path(__file__).resolve().parents[2]
SCE_EVAL = str(Path(sys.executable).with_name("sce-eval"))
EPISODES = 4


def _episodes(folder: Path, task: str) -> list[dict[str, object]]:
    records = [json.loads(line) for line in (folder / f"{task}.jsonl").read_text().splitlines()]
    for record in records:
        record.pop("seconds")
    return sorted(records, key=lambda r: int(r["episode"]))  # type: ignore[call-overload]


def _sce_eval(run: Path, work: Path) -> list[str]:
    return [SCE_EVAL, str(run), "--episodes", str(EPISODES), "--policy-loader", SMALL_EXPERT,
            "--no-plots", "--work-dir", str(work)]


def test_a_killed_evaluation_continues_after_run_dir_eval_was_deleted(tmp_path: Path) -> None:
    reference = make_run(tmp_path / "reference", [["lift"]])
    evaluate_stage(reference, 0, EvalSettings(episodes=EPISODES, loader=SMALL_EXPERT))

    run, work = make_run(tmp_path / "run", [["lift"]]), tmp_path / "work"
    env = dict(os.environ, PYTHONPATH=str(REPO))
    process = subprocess.Popen(_sce_eval(run, work), cwd=REPO, env=env,
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    stored = kill_after_episodes(
        process, lambda: next(iter(sorted(work.glob("*/stage_00/lift.jsonl"))), None))
    assert stored.parents[1].name.startswith("run-eval-")
    done_before = len(stored.read_text().splitlines())
    assert 2 <= done_before < EPISODES
    assert not (run / "eval").exists()  # nothing half-finished in the run directory
    # What `dvc repro` does before it runs the stage again: the stage's outputs go.
    (run / "metrics.json").unlink(missing_ok=True)
    shutil.rmtree(run / "eval", ignore_errors=True)

    resumed = subprocess.run(_sce_eval(run, work), cwd=REPO, env=env, capture_output=True,
                             text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    ran = [line for line in resumed.stdout.splitlines() if line.startswith("stage 0 lift episode")]
    assert len(ran) == EPISODES - done_before  # only the missing episodes ran
    assert list(work.iterdir()) == []  # the work folder became RUN_DIR/eval
    assert _episodes(run / "eval" / "stage_00", "lift") == _episodes(
        reference / "eval" / "stage_00", "lift")
    assert json.loads((run / "metrics.json").read_text())["complete"]


def test_episodes_already_in_run_dir_are_continued_not_run_again(tmp_path: Path) -> None:
    run, work = make_run(tmp_path / "run", [["lift"], ["stack"]]), tmp_path / "work"
    evaluate_stage(run, 0, EvalSettings(episodes=2, loader=SMALL_EXPERT))
    before = _episodes(run / "eval" / "stage_00", "lift")
    result = CliRunner().invoke(eval_app, [str(run), "--episodes", "2", "--policy-loader",
                                           SMALL_EXPERT, "--no-plots", "--work-dir", str(work)])
    assert result.exit_code == 0, result.output
    assert "stage 0:" not in result.output  # stage 0 had its episodes
    assert "stage 1: 4 episodes to run" in result.output  # lift and stack at stage 1
    assert _episodes(run / "eval" / "stage_00", "lift") == before
    assert (run / "eval" / "stage_01" / "summary.json").is_file() and list(work.iterdir()) == []


def test_the_folder_is_named_by_the_run_directory(tmp_path: Path) -> None:
    a = make_run(tmp_path / "a" / "er-s0", [["lift"]])
    b = make_run(tmp_path / "b" / "er-s0", [["lift"]])
    work = tmp_path / "work"
    assert work_folder(work, a) == work_folder(work, a) != work_folder(work, b)
    assert work_folder(work, a).name.startswith("er-s0-eval-")


def test_a_wrong_run_dir_fails_before_anything_is_made(tmp_path: Path) -> None:
    work = tmp_path / "work"
    result = CliRunner().invoke(eval_app, [str(tmp_path / "missing"), "--work-dir", str(work)])
    assert result.exit_code == 1 and "stages.json" in result.output
    assert not work.exists()


def test_publish_needs_the_work_folder(tmp_path: Path) -> None:
    run = make_run(tmp_path / "run", [["lift"]])
    with pytest.raises(EvaluateError, match="no evaluation to move"):
        publish(tmp_path / "work" / "run-eval-0", run)
