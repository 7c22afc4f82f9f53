"""`sce-report`: the paper's table, one row per label (name before -s<seed>, else method), means
with 95 % intervals."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from evaluate.cli import report_app
from evaluate.errors import EvaluateError
from evaluate.intervals import Interval
from evaluate.report import format_cell, report
from tests.evaluate.helpers import make_run


def _evaluated(root: Path, name: str, method: str, seed: int, metrics: dict[str, float | None],
               via_config: bool = False, matrix: list[list[float | None]] | None = None) -> Path:
    run = make_run(root / name, [["lift"], ["stack"]], method=None if via_config else method,
                   seed=seed)
    if via_config:
        (run / "config.yaml").write_text(f"method: {method}\nseed: {seed}\nlr: 0.001\n")
    document: dict[str, object] = {"metrics": metrics, "complete": True}
    if matrix is not None:  # as sce-eval writes it before per-cell counts were stored
        document.update(R=matrix, introduced=[0, 1], episodes=10)
    (run / "metrics.json").write_text(json.dumps(document))
    return run


def test_cells_are_percentages_with_one_decimal() -> None:
    assert format_cell([0.834]) == "83.4"
    assert format_cell([0.8, 0.9]) == "85.0"  # the mean over runs
    assert format_cell([0.8], Interval(0.7, 0.9)) == "80.0 [70.0, 90.0]"
    assert format_cell([-0.063]) == "-6.3"
    assert format_cell([None]) == "–" and format_cell([0.5, None]) == "–"


def test_intervals_and_significant_differences_come_from_the_episodes(tmp_path: Path) -> None:
    keep = [[1.0, None], [1.0, 1.0]]  # 10/10 everywhere: no forgetting, a point interval
    forget = [[1.0, None], [0.0, 1.0]]  # lift forgotten completely after stage 2
    runs = [
        _evaluated(tmp_path, "er", "er", 0,
                   {"fwt": 1.0, "nbt": 0.0, "auc": 1.0, "final_sr": 1.0}, matrix=keep),
        _evaluated(tmp_path, "seq", "sequential", 0,
                   {"fwt": 1.0, "nbt": 0.5, "auc": 0.75, "final_sr": 0.5}, matrix=forget),
    ]
    table = report(runs)
    assert "| er | 100.0 [100.0, 100.0] | 0.0 [0.0, 0.0] |" in table
    assert "| er − sequential | 0.0 [0.0, 0.0] | -50.0 [-50.0, -50.0] * |" in table
    assert "sequential forgets most (NBT 50.0; er 0.0 (separated))" in table
    assert "er ends highest (Final SR 100.0, separated from sequential at 50.0)" in table
    assert "10 episodes per cell" in table


def test_the_sentence_names_the_task_learned_least_on_its_own_stage(tmp_path: Path) -> None:
    def run(name: str, method: str, matrix: list[list[float | None]]) -> Path:
        path = _evaluated(tmp_path, name, method, 0,
                          {"fwt": 1.0, "nbt": 0.0, "auc": 1.0, "final_sr": 1.0}, matrix=matrix)
        document = json.loads((path / "metrics.json").read_text())
        document["tasks"] = ["lift", "stack"]
        (path / "metrics.json").write_text(json.dumps(document))
        return path

    table = report([run("er", "er", [[0.9, None], [1.0, 0.6]]),
                    run("seq", "sequential", [[0.7, None], [0.0, 1.0]])])
    assert "(95 % intervals). Right after its own stage every task reached 60.0 % or more " \
        "(lowest: er's stack, 6/10)." in table
    table = report([run("er2", "er", [[0.9, None], [1.0, 0.6]]),
                    run("seq2", "sequential", [[0.7, None], [0.0, 0.2]])])
    assert "Not every task was learned before forgetting could be read: sequential's stack, " \
        "2/10 right after its own stage." in table


def test_table_groups_runs_by_method(tmp_path: Path) -> None:
    runs = [
        _evaluated(tmp_path, "seq-0", "sequential", 0,
                   {"fwt": 0.567, "nbt": 0.5, "auc": 0.272, "final_sr": 0.067}),
        _evaluated(tmp_path, "sce-0", "sce", 0,
                   {"fwt": 0.8, "nbt": 0.0, "auc": 0.8, "final_sr": 0.8}, via_config=True),
        _evaluated(tmp_path, "sce-1", "sce", 1,
                   {"fwt": 0.9, "nbt": 0.02, "auc": 0.85, "final_sr": 0.9}),
        _evaluated(tmp_path, "multi", "multitask", 0,
                   {"fwt": None, "nbt": None, "auc": None, "final_sr": 0.7}),
    ]
    table = report(runs)
    lines = table.splitlines()
    assert lines[0] == "| Method | FWT ↑ | NBT ↓ | AUC ↑ | Final SR ↑ |"
    assert lines[1] == "| --- | ---: | ---: | ---: | ---: |"
    assert lines[2] == "| sequential | 56.7 | 50.0 | 27.2 | 6.7 |"
    assert lines[3] == "| sce | 85.0 | 1.0 | 82.5 | 85.0 |"  # no episode counts: no interval
    assert lines[4] == "| multitask | – | – | – | 70.0 |"
    assert "sce: 2 run(s) (seeds 0, 1)" in table

    out = tmp_path / "table.md"
    result = CliRunner().invoke(report_app, [*map(str, runs), "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert out.read_text() == table and result.output == table


def test_variants_are_rows_and_a_baseline_gives_their_effects(tmp_path: Path) -> None:
    keep = [[1.0, None], [1.0, 1.0]]
    forget = [[1.0, None], [0.0, 1.0]]
    scores = {"fwt": 1.0, "nbt": 0.0, "auc": 1.0, "final_sr": 1.0}
    runs = [
        _evaluated(tmp_path, "sce-s0", "sce", 0, scores, matrix=keep),
        _evaluated(tmp_path, "sce-adapters-s0", "sce", 0,
                   {"fwt": 1.0, "nbt": 0.5, "auc": 0.75, "final_sr": 0.5}, matrix=forget),
        _evaluated(tmp_path, "er-s0", "er", 0, scores, matrix=keep),
    ]
    table = report(runs, baseline="sce")
    rows = [line.split(" |")[0] for line in table.splitlines() if line.startswith("| ")]
    # one row per name before -s<seed>, though two runs share the method sce
    assert rows[2:5] == ["| sce", "| sce-adapters", "| er"]
    # only the differences against the baseline, oriented as row − baseline
    assert "| sce-adapters − sce | 0.0 [0.0, 0.0] | 50.0 [50.0, 50.0] * |" in table
    assert "| er − sce |" in table and "er − sce-adapters" not in table
    assert "sce − sce-adapters" not in table
    with pytest.raises(EvaluateError, match="baseline 'task-moe' is none of the rows"):
        report(runs, baseline="task-moe")
    result = CliRunner().invoke(report_app, [*map(str, runs), "--baseline", "sce"])
    assert result.exit_code == 0 and result.output == table


def test_a_run_without_metrics_is_an_error(tmp_path: Path) -> None:
    run = make_run(tmp_path / "run", [["lift"]])
    with pytest.raises(EvaluateError, match="sce-eval"):
        report([run])
    result = CliRunner().invoke(report_app, [str(run)])
    assert result.exit_code == 1 and "sce-report: error:" in result.output
