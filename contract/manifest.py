"""`manifest.json`: the commit point of a shards folder, as typed records.

It lists the parts and episodes that are complete, the layout every row follows, the skill base
the rows' ids refer to, and one entry per annotation run (its inputs, config, what it added). A
part that the manifest does not list is an interrupted run's leftover. Only `annotate/` writes
it; every package reads it through `read_manifest`, which checks the schema version.

Optional fields are None when a manifest does not hold them and are then left out when it is
written again, so a manifest read and saved keeps its keys; keys this code does not know are
kept in `extra` for the same reason.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, fields
from importlib import metadata
from pathlib import Path
from typing import Any

from contract import atomic
from contract.errors import ContractError, NoManifestError
from contract.layout import Layout
from contract.schema import READABLE_VERSIONS, SCHEMA_VERSION, part_prefix

MANIFEST = "manifest.json"
SKILLBASE_COPY = "skillbase.json"


def _tool_version() -> str:
    try:
        return metadata.version("sce-toolkit")
    except metadata.PackageNotFoundError:  # run from a checkout that was never installed
        return "0+unknown"


TOOL_VERSION = _tool_version()


def _json_fields(record: Any, always: tuple[str, ...] = ()) -> dict[str, Any]:
    """A record's fields as JSON, None ones left out (unless named in `always`), `extra` merged
    in underneath."""
    out: dict[str, Any] = dict(getattr(record, "extra", {}))
    for f in fields(record):
        value = getattr(record, f.name)
        if f.name == "extra" or (value is None and f.name not in always):
            continue
        out[f.name] = value.to_json() if hasattr(value, "to_json") else value
    return out


def _extra(data: dict[str, Any], cls: type) -> dict[str, Any]:
    known = {f.name for f in fields(cls)}
    return {k: v for k, v in data.items() if k not in known}


@dataclass(frozen=True)
class SourceRecord:
    """The recording an episode came from: file, format, content hash, episode key in it."""

    path: str
    format: str
    sha256: str
    key: str

    def to_json(self) -> dict[str, Any]:
        return {"path": self.path, "format": self.format, "sha256": self.sha256, "key": self.key}

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> SourceRecord:
        return cls(
            path=str(data.get("path", "")),
            format=str(data.get("format", "")),
            sha256=str(data.get("sha256", "")),
            key=str(data.get("key", "")),
        )


@dataclass(frozen=True)
class EpisodeRecord:
    """One committed episode: its rows are the row group starting at `rows[0]` of part `file`
    (relative to the shards folder), `frames` rows long."""

    episode_id: str
    task: str
    frames: int
    file: str
    rows: tuple[int, int]
    episode_index: int | None = None
    task_index: int | None = None
    instruction: str | None = None
    segments: int | None = None  # in the shards, after merging adjacent segments of one skill
    phase1_segments: int | None = None  # as Phase 1 cut them
    skills: tuple[int, ...] | None = None  # skill id of each segment
    gripper_source: str | None = None
    action: str | None = None  # "recorded" or "derived"
    source: SourceRecord | None = None
    dropped_frames: dict[str, int] | None = None
    sync_warnings: tuple[str, ...] | None = None
    run: str | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def row_start(self) -> int:
        return self.rows[0]

    @property
    def skill_ids(self) -> tuple[int, ...]:
        return self.skills or ()

    @property
    def source_name(self) -> str:
        """The recording's file name and key: a stable order for held-out and replay choices
        (ids hash the file, and recorders embed machine-specific paths in it)."""
        source = self.source or SourceRecord("", "", "", "")
        return f"{Path(source.path).name}#{source.key}"

    def to_json(self) -> dict[str, Any]:
        out = _json_fields(self)
        out["rows"] = list(self.rows)
        for name in ("skills", "sync_warnings"):
            if name in out:
                out[name] = list(out[name])
        return out

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> EpisodeRecord:
        def opt(key: str, kind: Any) -> Any:
            value = data.get(key)
            return None if value is None else kind(value)

        source = data.get("source")
        return cls(
            episode_id=str(data["episode_id"]),
            task=str(data["task"]),
            frames=int(data["frames"]),
            file=str(data["file"]),
            rows=(int(data["rows"][0]), int(data["rows"][1])),
            episode_index=opt("episode_index", int),
            task_index=opt("task_index", int),
            instruction=opt("instruction", str),
            segments=opt("segments", int),
            phase1_segments=opt("phase1_segments", int),
            skills=opt("skills", lambda v: tuple(int(s) for s in v)),
            gripper_source=opt("gripper_source", str),
            action=opt("action", str),
            source=SourceRecord.from_json(source) if isinstance(source, dict) else None,
            dropped_frames=opt("dropped_frames", lambda v: {str(k): int(n) for k, n in v.items()}),
            sync_warnings=opt("sync_warnings", lambda v: tuple(str(w) for w in v)),
            run=opt("run", str),
            extra=_extra(data, cls),
        )


@dataclass(frozen=True)
class PartRecord:
    """One complete part file: its row count, episodes, content hash and the run that wrote it."""

    rows: int
    episodes: int | None = None
    sha256: str | None = None
    run: str | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return _json_fields(self)

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> PartRecord:
        return cls(
            rows=int(data["rows"]),
            episodes=None if data.get("episodes") is None else int(data["episodes"]),
            sha256=None if data.get("sha256") is None else str(data["sha256"]),
            run=None if data.get("run") is None else str(data["run"]),
            extra=_extra(data, cls),
        )


@dataclass(frozen=True)
class SkillBaseRecord:
    """The skill base the rows' skill ids refer to (its copy is `skillbase.json` beside)."""

    version: int
    sha256: str | None = None
    skills: int | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return _json_fields(self)

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> SkillBaseRecord:
        return cls(
            version=int(data.get("version", 0)),
            sha256=None if data.get("sha256") is None else str(data["sha256"]),
            skills=None if data.get("skills") is None else int(data["skills"]),
            extra=_extra(data, cls),
        )


@dataclass
class RunRecord:
    """One annotation run. Mutable: the running `sce-annotate` updates its own entry (what it
    added, when it finished) at every commit. `finished` is None while it runs (and is written
    as null: an unfinished run is one a kill interrupted)."""

    run: str
    inputs: str = ""
    config: dict[str, Any] = field(default_factory=dict)
    skillbase_path: str | None = None
    started: str | None = None
    finished: str | None = None
    episodes_added: int = 0
    skipped: list[dict[str, str]] | None = None
    skillbase_version: int | None = None
    abandoned: bool | None = None
    failed: str | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return _json_fields(self, always=("finished",))

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> RunRecord:
        return cls(
            run=str(data["run"]),
            inputs=str(data.get("inputs", "")),
            config=dict(data.get("config") or {}),
            skillbase_path=data.get("skillbase_path"),
            started=data.get("started"),
            finished=data.get("finished"),
            episodes_added=int(data.get("episodes_added", 0)),
            skipped=data.get("skipped"),
            skillbase_version=data.get("skillbase_version"),
            abandoned=data.get("abandoned"),
            failed=data.get("failed"),
            extra=_extra(data, cls),
        )


@dataclass
class Manifest:
    """The manifest of one shards folder. `annotate/` changes it in memory and commits it with
    `save_manifest`; readers only read it."""

    layout: Layout | None = None
    tasks: list[str] = field(default_factory=list)
    episodes: list[EpisodeRecord] = field(default_factory=list)
    parts: dict[str, PartRecord] = field(default_factory=dict)
    runs: list[RunRecord] = field(default_factory=list)
    skillbase: SkillBaseRecord | None = None
    schema_version: int = SCHEMA_VERSION

    def episode_ids(self) -> frozenset[str]:
        return frozenset(e.episode_id for e in self.episodes)

    def by_task(self, task: str) -> list[EpisodeRecord]:
        return [e for e in self.episodes if e.task == task]

    def by_id(self) -> dict[str, EpisodeRecord]:
        return {e.episode_id: e for e in self.episodes}

    def task_index(self, task: str) -> int:
        """Index of `task` in the task order (first seen first), adding it if new."""
        if task not in self.tasks:
            self.tasks.append(task)
        return self.tasks.index(task)

    def next_part(self, task: str) -> int:
        """The number of `task`'s next part file (one more than the highest listed)."""
        prefix = part_prefix(task)
        numbers = [
            int(p[len(prefix) : -len(".parquet")]) for p in self.parts if p.startswith(prefix)
        ]
        return max(numbers, default=-1) + 1

    def interrupted_run(self) -> RunRecord | None:
        return self.runs[-1] if self.runs and self.runs[-1].finished is None else None

    def to_json(self) -> dict[str, Any]:
        # Written with the version this code writes: an appended folder is a folder of it.
        return {
            "schema_version": SCHEMA_VERSION,
            "tool_version": TOOL_VERSION,
            "layout": self.layout.to_json() if self.layout else None,
            "skillbase": self.skillbase.to_json() if self.skillbase else {},
            "task_order": self.tasks,
            "episodes": [e.to_json() for e in self.episodes],
            "parts": {name: p.to_json() for name, p in self.parts.items()},
            "runs": [r.to_json() for r in self.runs],
        }

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> Manifest:
        """KeyError / TypeError / ValueError / IndexError when `data` is not a manifest."""
        skillbase = data.get("skillbase")
        return cls(
            layout=Layout.from_json(data["layout"]) if data.get("layout") else None,
            tasks=[str(t) for t in data["task_order"]],
            episodes=[EpisodeRecord.from_json(e) for e in data["episodes"]],
            parts={str(k): PartRecord.from_json(v) for k, v in dict(data["parts"]).items()},
            runs=[RunRecord.from_json(r) for r in data.get("runs", [])],
            skillbase=SkillBaseRecord.from_json(skillbase) if skillbase else None,
            schema_version=int(data["schema_version"]),
        )


def read_manifest(root: Path) -> Manifest:
    """The manifest of shards folder `root`. Raises `NoManifestError` when there is none and
    `ContractError` when it is unreadable, damaged or of a schema version this code cannot read."""
    path = root / MANIFEST
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError as err:
        raise NoManifestError(
            f"{path}: no manifest (is {root} a folder written by sce-annotate?)"
        ) from err
    except (OSError, ValueError) as err:
        raise ContractError(f"{path}: unreadable manifest ({err})") from err
    if not isinstance(data, dict):
        raise ContractError(f"{path}: damaged manifest (not a JSON object)")
    version = data.get("schema_version")
    if version not in READABLE_VERSIONS:
        raise ContractError(
            f"{path}: schema version {version!r}; this sce-toolkit reads versions "
            f"{', '.join(map(str, READABLE_VERSIONS))} (written by a newer sce-annotate?)"
        )
    try:
        return Manifest.from_json(data)
    except (KeyError, TypeError, ValueError, IndexError, AttributeError) as err:
        raise ContractError(f"{path}: damaged manifest ({type(err).__name__}: {err})") from err


def load_or_new(root: Path) -> Manifest:
    """The manifest of `root`, or an empty one for a folder without one (a new shards folder)."""
    try:
        return read_manifest(root)
    except NoManifestError:
        return Manifest()


def save_manifest(manifest: Manifest, root: Path) -> None:
    """Write atomically (temp file, fsync, rename): a reader sees the old or the new one."""
    text = json.dumps(manifest.to_json(), indent=1, sort_keys=True) + "\n"
    atomic.write_text(root / MANIFEST, text)
