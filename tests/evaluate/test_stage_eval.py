"""Stage and run evaluation: stored episodes, resume after a kill, R and metrics.json."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from evaluate.errors import EvaluateError
from evaluate.run_dir import load_run
from evaluate.seeds import eval_seed
from evaluate.stage_eval import (
    AfterStage,
    EvalSettings,
    StageResult,
    TaskResult,
    evaluate_run,
    evaluate_stage,
    metrics_document,
)
from tests.evaluate.helpers import SMALL_EXPERT, kill_after_episodes, make_run

REPO = Path(__file__).resolve().parents[2]
SCE_EVAL = str(Path(sys.executable).with_name("sce-eval"))


def _episodes(folder: Path, task: str) -> list[dict[str, object]]:
    """The stored episodes without their wall times, in episode order."""
    lines = (folder / f"{task}.jsonl").read_text().splitlines()
    records = [json.loads(line) for line in lines]
    for record in records:
        record.pop("seconds")
    return sorted(records, key=lambda r: int(r["episode"]))  # type: ignore[call-overload]


def test_killed_evaluation_resumes_to_the_uninterrupted_result(tmp_path: Path) -> None:
    episodes = 5
    reference = make_run(tmp_path / "reference", [["lift"]])
    evaluate_stage(reference, 0, EvalSettings(episodes=episodes, loader=SMALL_EXPERT))

    killed = make_run(tmp_path / "killed", [["lift"]])
    args = [SCE_EVAL, str(killed), "--episodes", str(episodes), "--policy-loader",
            SMALL_EXPERT, "--no-plots"]
    env = dict(os.environ, PYTHONPATH=str(REPO))
    process = subprocess.Popen(args, cwd=REPO, env=env, stdout=subprocess.DEVNULL,
                               stderr=subprocess.PIPE)
    stored = kill_after_episodes(process, lambda: killed / "eval" / "stage_00" / "lift.jsonl")
    done_before = len(stored.read_text().splitlines())
    assert 2 <= done_before < episodes
    assert not (killed / "eval" / "stage_00" / "summary.json").exists()

    messages: list[str] = []
    result = evaluate_stage(
        killed, 0, EvalSettings(episodes=episodes, loader=SMALL_EXPERT), progress=messages.append
    )
    ran = [m for m in messages if "episode" in m and ":" in m and "to run" not in m]
    assert len(ran) == episodes - done_before  # only the missing episodes ran again
    assert _episodes(killed / "eval" / "stage_00", "lift") == _episodes(
        reference / "eval" / "stage_00", "lift"
    )
    summary = json.loads((killed / "eval" / "stage_00" / "summary.json").read_text())
    expected = json.loads((reference / "eval" / "stage_00" / "summary.json").read_text())
    assert summary["tasks"] == expected["tasks"]
    assert result.rate("lift") == expected["tasks"]["lift"]["success_rate"]
    assert summary["tasks"]["lift"]["seeds"] == [eval_seed("lift", e) for e in range(episodes)]


def test_two_stage_run_writes_r_and_metrics(tmp_path: Path) -> None:
    run = make_run(tmp_path / "run", [["lift"], ["stack"]], method="expert", seed=3)
    document = evaluate_run(run, EvalSettings(episodes=2, loader=SMALL_EXPERT))
    assert document == json.loads((run / "metrics.json").read_text())
    assert document["tasks"] == ["lift", "stack"] and document["introduced"] == [0, 1]
    r = document["R"]
    assert r[0][1] is None and all(v is not None for v in (r[0][0], r[1][0], r[1][1]))
    matrix = np.array([[r[0][0], np.nan], r[1]], dtype=float)
    expected_fwt = (matrix[0, 0] + matrix[1, 1]) / 2
    assert document["metrics"]["fwt"] == pytest.approx(expected_fwt)
    assert document["metrics"]["nbt"] == pytest.approx((matrix[0, 0] - matrix[1, 0]) / 2)
    assert document["per_task"]["stack"]["nbt"] is None
    assert document["method"] == "expert" and document["seed"] == 3 and document["complete"]
    assert document["seeds"]["stack"] == [eval_seed("stack", 0), eval_seed("stack", 1)]
    # Nothing left to run: a second call only reads the stored episodes back.
    messages: list[str] = []
    evaluate_run(run, EvalSettings(episodes=2, loader=SMALL_EXPERT), progress=messages.append)
    assert messages == []


def test_other_settings_need_a_restart(tmp_path: Path) -> None:
    run = make_run(tmp_path / "run", [["lift"]])
    evaluate_stage(run, 0, EvalSettings(episodes=1, loader=SMALL_EXPERT))
    with pytest.raises(EvaluateError, match="restart"):
        evaluate_stage(run, 0, EvalSettings(episodes=1, exec_steps=1, loader=SMALL_EXPERT))
    evaluate_stage(run, 0, EvalSettings(episodes=1, exec_steps=1, loader=SMALL_EXPERT),
                   restart=True)
    assert json.loads((run / "eval" / "stage_00" / "settings.json").read_text())["exec_steps"] == 1


def test_episodes_of_an_older_checkpoint_are_run_again(tmp_path: Path) -> None:
    run = make_run(tmp_path / "run", [["lift"]])
    settings = EvalSettings(episodes=2, loader=SMALL_EXPERT)
    evaluate_stage(run, 0, settings)
    folder = run / "eval" / "stage_00"
    first = (folder / "checkpoint.sha256").read_text().strip()
    messages: list[str] = []
    evaluate_stage(run, 0, settings, progress=messages.append)
    assert messages == []  # same checkpoint: every episode is reused
    (run / "checkpoints" / "stage_00.pt").write_bytes(b"trained again")
    evaluate_stage(run, 0, settings, progress=messages.append)
    assert any("checkpoint changed" in m for m in messages)
    assert "stage 0: 2 episodes to run over 1 task(s)" in messages
    assert len((folder / "lift.jsonl").read_text().splitlines()) == 2  # not 4: old ones gone
    second = (folder / "checkpoint.sha256").read_text().strip()
    assert second != first
    assert json.loads((folder / "summary.json").read_text())["checkpoint_sha256"] == second


def test_a_run_still_training_gives_its_prefix_and_no_checkpoint_is_an_error(
    tmp_path: Path,
) -> None:
    run = make_run(tmp_path / "run", [["lift"], ["stack"]], checkpoints=1)
    document = evaluate_run(run, EvalSettings(episodes=1, loader=SMALL_EXPERT))
    assert not document["complete"] and document["tasks"] == ["lift"]
    empty = make_run(tmp_path / "empty", [["lift"]], checkpoints=0)
    with pytest.raises(EvaluateError, match="no checkpoint"):
        evaluate_run(empty, EvalSettings(episodes=1, loader=SMALL_EXPERT))


def test_multitask_run_gives_a_single_row_with_only_final_sr(tmp_path: Path) -> None:
    run = load_run(make_run(tmp_path / "run", [["lift", "stack", "door"]]))
    results = [
        StageResult(0, (TaskResult("lift", 3, 4, (1, 2, 3, 4), 30.0),
                        TaskResult("stack", 1, 4, (5, 6, 7, 8), 90.0),
                        TaskResult("door", 2, 4, (9, 10, 11, 12), 80.0)))
    ]
    document = metrics_document(run, results, EvalSettings(episodes=4))
    assert document["R"] == [[0.75, 0.25, 0.5]]
    assert document["metrics"] == {"fwt": None, "nbt": None, "auc": None, "final_sr": 0.5}


def test_run_directory_errors(tmp_path: Path) -> None:
    with pytest.raises(EvaluateError, match="not found"):
        load_run(tmp_path)
    (tmp_path / "stages.json").write_text(json.dumps({"stages": [{"index": 1, "tasks": ["a"]}]}))
    with pytest.raises(EvaluateError, match="numbered"):
        load_run(tmp_path)
    run = make_run(tmp_path / "bad", [["no-such-task"]])
    with pytest.raises(EvaluateError, match="unknown task"):
        evaluate_stage(run, 0, EvalSettings(episodes=1, loader=SMALL_EXPERT))


def test_after_stage_hook_evaluates_the_new_stage_and_refreshes_metrics(tmp_path: Path) -> None:
    class TrainerRunDir:  # what the trainer hands its hook: an object with a `root`
        def __init__(self, root: Path) -> None:
            self.root = root

    run = make_run(tmp_path / "run", [["lift"], ["door"]], checkpoints=1)
    lines: list[str] = []
    hook = AfterStage(EvalSettings(episodes=1, loader=SMALL_EXPERT), report=lines.append)
    hook(TrainerRunDir(run), 0)
    metrics = json.loads((run / "metrics.json").read_text())
    assert metrics["R"] == [[1.0]] and not metrics["complete"]
    assert lines == ["stage 0 closed-loop success: lift 100 %"]
