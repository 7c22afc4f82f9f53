"""`sce-train-eval`: the recipe that trains with sce-train and evaluates every stage in closed
loop, through the trainer's after-stage hook (the trainer itself imports no evaluator)."""

from __future__ import annotations

import json
import re
from pathlib import Path

from typer.testing import CliRunner

from evaluate.train_eval import app
from tests.train.conftest import record_and_annotate, tiny_config
from train.config import dump_config

HELP_ENV = {"COLUMNS": "200", "NO_COLOR": "1"}


def test_every_stage_is_evaluated_as_it_is_trained(tmp_path: Path) -> None:
    shards = record_and_annotate(tmp_path, ("lift", "stack"), 2, tmp_path / "shards")
    config = tmp_path / "tiny.yaml"
    config.write_text(dump_config(tiny_config("sce", steps=2)))
    run = tmp_path / "run"
    result = CliRunner().invoke(app, [
        "--eval-episodes", "1", "train", "--shards", str(shards), "--config", str(config),
        "--tasks", "lift,stack", "--quiet", "--out", str(run),
    ])
    assert result.exit_code == 0, result.output
    assert "stage 0 closed-loop success: lift" in result.output
    assert "stage 1 closed-loop success: lift" in result.output
    metrics = json.loads((run / "metrics.json").read_text())
    assert len(metrics["R"]) == 2 and metrics["complete"]
    assert [json.loads(line)["episode"] for line in
            (run / "eval" / "stage_01" / "stack.jsonl").read_text().splitlines()] == [0]


def test_help_documents_the_evaluation_and_every_sce_train_flag() -> None:
    def text(*args: str) -> str:
        result = CliRunner().invoke(app, [*args, "--help"], env=HELP_ENV)
        assert result.exit_code == 0, result.output
        return re.sub(r"\x1b\[[0-9;]*m", "", result.output)

    top = text()
    for flag in ("--eval-episodes", "--eval-workers", "--eval-exec-steps", "--eval-device"):
        assert flag in top, flag
    train = text("train")
    for flag in ("--shards", "--method", "--out", "--tasks", "--resume", "--work-dir", "--set"):
        assert flag in train, flag


def test_invalid_evaluation_settings_stop_before_training(tmp_path: Path) -> None:
    result = CliRunner().invoke(app, [
        "--eval-episodes", "0", "train", "--shards", str(tmp_path), "--out", str(tmp_path / "r"),
    ])
    assert result.exit_code == 1
    assert "episodes must be >= 1" in result.output
    assert not (tmp_path / "r").exists()
