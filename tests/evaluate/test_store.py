"""Crash-safe result files: a torn last line is dropped and cut off before the next append."""

from __future__ import annotations

import json
from pathlib import Path

from evaluate.store import append_json_line, read_json, read_json_lines, write_json_atomic


def test_torn_tail_is_cut_and_appending_continues_cleanly(tmp_path: Path) -> None:
    path = tmp_path / "lift.jsonl"
    append_json_line(path, {"episode": 0})
    append_json_line(path, {"episode": 1})
    with open(path, "ab") as handle:
        handle.write(b'{"episode": 2, "succ')  # a kill in the middle of a write
    assert read_json_lines(path) == [{"episode": 0}, {"episode": 1}]
    append_json_line(path, {"episode": 2})
    lines = path.read_text().splitlines()
    assert [json.loads(line)["episode"] for line in lines] == [0, 1, 2]


def test_missing_file_reads_empty_and_atomic_json_round_trips(tmp_path: Path) -> None:
    assert read_json_lines(tmp_path / "none.jsonl") == []
    write_json_atomic(tmp_path / "a" / "s.json", {"x": [1, None]})
    assert read_json(tmp_path / "a" / "s.json") == {"x": [1, None]}
    assert not list((tmp_path / "a").glob(".*tmp*"))
