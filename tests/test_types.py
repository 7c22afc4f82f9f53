"""The type checker passes: mypy with the project's configuration ([tool.mypy] in
pyproject.toml: strict on contract/, normal elsewhere), the check `make lint` runs too. In the
default suite because CI runs `make test` alone; about 60 s from a cold cache on 2 cores, 2 s
warm (the cache is .mypy_cache/ in the repository)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def test_mypy_finds_no_type_errors() -> None:
    result = subprocess.run([sys.executable, "-m", "mypy"], cwd=REPO, capture_output=True,
                            text=True, timeout=900)
    assert result.returncode == 0, result.stdout[-4000:] + result.stderr[-2000:]
