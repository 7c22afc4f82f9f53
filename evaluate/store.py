"""Crash-safe files: append-only JSON lines (one record per finished episode) and atomic JSON.

A kill can cut the last line of a JSON-lines file short; reading keeps the complete lines and
cuts the file back to them, so the next append starts on a clean line.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from contract import atomic
from evaluate.errors import EvaluateError


def write_json_atomic(path: Path, data: Any) -> None:
    """Write `data` as indented JSON under a temporary name, fsync, then rename into place."""
    atomic.write_text(path, json.dumps(data, indent=1, sort_keys=True) + "\n")


def read_json(path: Path) -> Any:
    """A JSON file written by `write_json_atomic` (never torn, so no repair is needed)."""
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as error:
        raise EvaluateError(f"{path}: unreadable JSON: {error}") from error


def read_json_lines(path: Path) -> list[dict[str, Any]]:
    """The complete records of `path` ([] when absent); a torn tail is cut off the file."""
    if not path.exists():
        return []
    data = path.read_bytes()
    records: list[dict[str, Any]] = []
    good = 0
    for line in data.splitlines(keepends=True):
        if not line.endswith(b"\n"):
            break
        try:
            record = json.loads(line)
        except ValueError:
            break
        if not isinstance(record, dict):
            break
        records.append(record)
        good += len(line)
    if good != len(data):
        with open(path, "r+b") as handle:
            handle.truncate(good)
            os.fsync(handle.fileno())
    return records


def append_json_line(path: Path, record: dict[str, Any]) -> None:
    """Append one record and fsync: once this returns, the record survives a kill."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "ab") as handle:
        handle.write((json.dumps(record, sort_keys=True) + "\n").encode("utf-8"))
        handle.flush()
        os.fsync(handle.fileno())
