"""`manifest.json`: the commit point of a shards folder.

It lists the parts and episodes that are complete, the layout every row follows, the skill base
the rows' ids refer to, and one entry per run (its inputs, config, what it added). A part that
the manifest does not list is an interrupted run's leftover and is removed on `--resume`.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from annotate.errors import AnnotateError
from annotate.shards import SCHEMA_VERSION, Layout

MANIFEST = "manifest.json"
TOOL_VERSION = "0.1.0"


@dataclass(frozen=True)
class EpisodeEntry:
    """Where one committed episode's rows are: row group at `row_start` of part `file`."""

    episode_id: str
    task: str
    file: str  # relative to the shards folder
    row_start: int
    frames: int


@dataclass
class Manifest:
    """The mutable in-memory manifest of one shards folder (written with `save`)."""

    layout: Layout | None = None
    tasks: list[str] = field(default_factory=list)
    episodes: list[dict[str, Any]] = field(default_factory=list)
    parts: dict[str, dict[str, Any]] = field(default_factory=dict)
    runs: list[dict[str, Any]] = field(default_factory=list)
    skillbase: dict[str, Any] = field(default_factory=dict)

    def episode_ids(self) -> frozenset[str]:
        return frozenset(e["episode_id"] for e in self.episodes)

    def entries(self) -> list[EpisodeEntry]:
        """The committed episodes in episode_index order; KeyError/TypeError when damaged."""
        return [
            EpisodeEntry(
                episode_id=str(e["episode_id"]),
                task=str(e["task"]),
                file=str(e["file"]),
                row_start=int(e["rows"][0]),
                frames=int(e["frames"]),
            )
            for e in self.episodes
        ]

    def task_index(self, task: str) -> int:
        """Index of `task` in the task order (first seen first), adding it if new."""
        if task not in self.tasks:
            self.tasks.append(task)
        return self.tasks.index(task)

    def next_part(self, task: str) -> int:
        prefix = f"data/task={task}/part-"
        numbers = [
            int(p[len(prefix) : -len(".parquet")]) for p in self.parts if p.startswith(prefix)
        ]
        return max(numbers, default=-1) + 1

    def interrupted_run(self) -> dict[str, Any] | None:
        return self.runs[-1] if self.runs and self.runs[-1].get("finished") is None else None

    def to_json(self) -> dict[str, Any]:
        return {
            "schema_version": SCHEMA_VERSION,
            "tool_version": TOOL_VERSION,
            "layout": self.layout.to_json() if self.layout else None,
            "skillbase": self.skillbase,
            "task_order": self.tasks,
            "episodes": self.episodes,
            "parts": self.parts,
            "runs": self.runs,
        }


def load_manifest(out: Path) -> Manifest:
    """The manifest of `out`, or an empty one for a new folder."""
    path = out / MANIFEST
    if not path.exists():
        return Manifest()
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        return Manifest(
            layout=Layout.from_json(data["layout"]) if data.get("layout") else None,
            tasks=list(data["task_order"]),
            episodes=list(data["episodes"]),
            parts=dict(data["parts"]),
            runs=list(data["runs"]),
            skillbase=dict(data.get("skillbase") or {}),
        )
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise AnnotateError(f"{path}: damaged manifest ({err})") from err


def save_manifest(manifest: Manifest, out: Path) -> None:
    """Write atomically (temp file, fsync, rename): a reader sees the old or the new one."""
    path = out / MANIFEST
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    with open(tmp, "w", encoding="utf-8") as handle:
        json.dump(manifest.to_json(), handle, indent=1, sort_keys=True)
        handle.write("\n")
        handle.flush()
        os.fsync(handle.fileno())
    os.replace(tmp, path)
