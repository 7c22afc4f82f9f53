"""Atomic writes: a failed write leaves the old file and no temporary file."""

from __future__ import annotations

from pathlib import Path

import pytest

from contract import atomic, work_dir


def test_a_failed_write_leaves_the_old_file(tmp_path: Path) -> None:
    path = tmp_path / "sub" / "file.json"
    atomic.write_text(path, "old\n")
    with pytest.raises(RuntimeError), atomic.atomic_path(path) as tmp:
        tmp.write_text("half")
        raise RuntimeError("killed")
    assert path.read_text() == "old\n"
    assert sorted(p.name for p in path.parent.iterdir()) == ["file.json"]


def test_stale_work_folders_of_an_output_go_and_others_stay(tmp_path: Path) -> None:
    keep, stale = tmp_path / f"er-{'a' * 16}", tmp_path / f"er-{'b' * 16}"
    other = tmp_path / f"er-s0-{'c' * 16}"
    for folder in (keep, stale, other):
        folder.mkdir()
    work_dir.prune_stale(tmp_path, "er", keep)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([keep.name, other.name])
    (keep / "x").write_text("1")
    work_dir.move_replacing(keep, tmp_path / "out" / "er")
    assert (tmp_path / "out" / "er" / "x").read_text() == "1"
