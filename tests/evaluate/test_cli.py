"""`sce-eval` and `sce-report` command lines."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import typer
from typer.testing import CliRunner

from evaluate.cli import eval_app, report_app
from tests.evaluate.helpers import SMALL_EXPERT, make_run

runner = CliRunner()


@pytest.mark.parametrize("app", [eval_app, report_app])
def test_every_argument_and_flag_has_help(app: typer.Typer) -> None:
    command = typer.main.get_command(app)
    for parameter in command.params:
        if parameter.name != "help":
            assert getattr(parameter, "help", None), f"{parameter.name} has no help text"
    result = runner.invoke(app, ["--help"])
    assert result.exit_code == 0


def test_sce_eval_writes_metrics_plots_and_videos(tmp_path: Path) -> None:
    run = make_run(tmp_path / "run", [["lift"]], method="expert")
    result = runner.invoke(
        eval_app,
        [str(run), "--episodes", "2", "--policy-loader", SMALL_EXPERT, "--video",
         "--video-episodes", "1"],
    )
    assert result.exit_code == 0, result.output
    assert "final_sr 100.0" in result.output and "fwt –" in result.output
    metrics = json.loads((run / "metrics.json").read_text())
    assert metrics["R"] == [[1.0]] and metrics["episodes"] == 2
    assert sorted(p.name for p in (run / "plots").iterdir()) == ["R.png", "task_success.png"]
    videos = list((run / "eval" / "stage_00" / "videos").iterdir())
    assert [v.name for v in videos] == ["lift_ep_0000.mp4"] and videos[0].stat().st_size > 0


def test_sce_eval_reports_errors_in_one_line(tmp_path: Path) -> None:
    result = runner.invoke(eval_app, [str(tmp_path)])
    assert result.exit_code == 1
    assert result.output.startswith("sce-eval: error:") and "stages.json" in result.output
    run = make_run(tmp_path / "run", [["lift"]])
    result = runner.invoke(eval_app, [str(run), "--policy-loader", "no.such.module:load"])
    assert result.exit_code == 1 and "cannot import policy loader" in result.output
