"""bench/results.json: every benchmark merges its own key into it, keeping the others."""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

RESULTS = Path(__file__).with_name("results.json")


def update_results(change: Callable[[dict[str, Any]], None]) -> None:
    """Read results.json, let `change` edit it, write it back atomically."""
    results = json.loads(RESULTS.read_text()) if RESULTS.exists() else {}
    change(results)
    fd, tmp = tempfile.mkstemp(dir=RESULTS.parent, prefix=".results.", suffix=".tmp")
    with os.fdopen(fd, "w") as handle:
        handle.write(json.dumps(results, indent=1, sort_keys=True) + "\n")
    os.replace(tmp, RESULTS)


def merge_results(key: str, entry: Any) -> None:
    """Put `entry` under `key`, keeping every other benchmark's key."""
    update_results(lambda results: results.__setitem__(key, entry))
