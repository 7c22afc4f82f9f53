"""`sce-train --help` explains every flag."""

from __future__ import annotations

import re

from typer.testing import CliRunner

from train.cli import app


def test_help_documents_every_flag() -> None:
    result = CliRunner().invoke(app, ["--help"], env={"COLUMNS": "200", "NO_COLOR": "1"})
    assert result.exit_code == 0
    text = re.sub(r"\x1b\[[0-9;]*m", "", result.output)
    for flag in ("--shards", "--method", "--out", "--config", "--stages", "--steps-per-stage",
                 "--seed", "--resume", "--continue", "--pretrain-shards", "--pretrain-tasks",
                 "--work-dir", "--tasks", "--set", "--device", "--quiet"):
        assert flag in text, flag
    # closed-loop evaluation between stages is evaluate's recipe (sce-train-eval), not a flag
    assert "--eval-" not in text
    for line in text.splitlines():
        if line.strip().startswith("│ --"):
            assert len(line.split()) > 3, line  # a flag followed by its explanation
