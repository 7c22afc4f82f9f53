"""Read skill-annotated shards (DESIGN.md "Shards") with pyarrow only.

The trainer must not import `annotate/`: the shards folder is the whole interface. An episode is
read from its own row group (one per episode), so a stage touches the files of its own tasks and
replay episodes only, never a later stage's rows.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq

from train.errors import TrainError

IMAGE_PREFIX = "observation.images."
_COLUMNS = ("observation.state", "action", "skill_id", "skill", "segment_index", "segment_start")


@dataclass(frozen=True)
class EpisodeRef:
    """A manifest entry: where one episode's rows are."""

    episode_id: str
    task: str
    frames: int
    file: str
    row_start: int
    skill_ids: tuple[int, ...]
    # The recording's file name and key: a stable order for held-out and replay choices (ids
    # hash the file, and recorders embed machine-specific paths in it).
    source_name: str = ""


@dataclass(frozen=True)
class ShardIndex:
    """What `manifest.json` says: layout, task order, episodes, skill base."""

    root: Path
    task_order: tuple[str, ...]
    episodes: tuple[EpisodeRef, ...]
    state_names: tuple[str, ...]
    action_dim: int
    cameras: tuple[str, ...]
    skillbase: dict[str, Any]

    def by_task(self, task: str) -> list[EpisodeRef]:
        return [e for e in self.episodes if e.task == task]

    def by_id(self) -> dict[str, EpisodeRef]:
        return {e.episode_id: e for e in self.episodes}

    def skill_names(self) -> dict[int, str]:
        """Skill id -> name, from the skill base copy in the shards folder."""
        path = self.root / "skillbase.json"
        if not path.exists():
            return {}
        data = json.loads(path.read_text(encoding="utf-8"))
        return {int(s["id"]): str(s["name"]) for s in data.get("skills", [])}


@dataclass
class Episode:
    """One episode in memory: JPEG frames (decoded lazily) and the per-frame arrays."""

    episode_id: str
    task: str
    instruction: str
    images: dict[str, list[bytes]]
    state: np.ndarray  # float32 (T, D)
    action: np.ndarray  # float32 (T, A)
    skill_id: np.ndarray  # int64 (T,)
    skill: list[str]
    segment_index: np.ndarray  # int64 (T,)
    segment_start: np.ndarray  # int64 (T,)

    @property
    def frames(self) -> int:
        return int(self.state.shape[0])


def open_shards(root: Path) -> ShardIndex:
    """Index a shards folder from its manifest; a clear error when it is not one."""
    path = root / "manifest.json"
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError as exc:
        raise TrainError(
            f"{path}: no manifest (is {root} a folder written by sce-annotate?)"
        ) from exc
    except (OSError, ValueError) as exc:
        raise TrainError(f"{path}: unreadable manifest ({exc})") from exc
    try:
        layout = data["layout"]
        if layout is None or not data["episodes"]:
            raise TrainError(f"{path}: the shards hold no episodes")
        episodes = tuple(
            EpisodeRef(
                episode_id=str(e["episode_id"]),
                task=str(e["task"]),
                frames=int(e["frames"]),
                file=str(e["file"]),
                row_start=int(e["rows"][0]),
                skill_ids=tuple(int(s) for s in e.get("skills", ())),
                source_name=_source_name(e.get("source") or {}),
            )
            for e in data["episodes"]
        )
        return ShardIndex(
            root=root,
            task_order=tuple(str(t) for t in data["task_order"]),
            episodes=episodes,
            state_names=tuple(str(n) for n in layout["state_names"]),
            action_dim=int(layout["action_dim"]),
            cameras=tuple(str(c) for c in layout["cameras"]),
            skillbase=dict(data.get("skillbase") or {}),
        )
    except (KeyError, TypeError, IndexError) as exc:
        raise TrainError(f"{path}: damaged manifest (missing {exc})") from exc


def _source_name(source: dict[str, Any]) -> str:
    return f"{Path(str(source.get('path', ''))).name}#{source.get('key', '')}"


def _row_group(parquet: pq.ParquetFile, row_start: int, path: Path) -> int:
    offset = 0
    for index in range(parquet.metadata.num_row_groups):
        if offset == row_start:
            return index
        offset += parquet.metadata.row_group(index).num_rows
    raise TrainError(f"{path}: no row group starts at row {row_start} (shards out of date?)")


def read_episodes(
    index: ShardIndex, refs: list[EpisodeRef], cameras: tuple[str, ...]
) -> list[Episode]:
    """Load whole episodes (grouped by file, so each part is opened once)."""
    missing = [c for c in cameras if c not in index.cameras]
    if missing:
        raise TrainError(f"{index.root}: shards have no camera {', '.join(missing)}")
    columns = [*(IMAGE_PREFIX + c for c in cameras), *_COLUMNS, "instruction", "episode_id"]
    by_file: dict[str, list[EpisodeRef]] = {}
    for ref in refs:
        by_file.setdefault(ref.file, []).append(ref)
    loaded: dict[str, Episode] = {}
    for file, group in by_file.items():
        path = index.root / file
        try:
            parquet = pq.ParquetFile(path)
            for ref in group:
                table = parquet.read_row_group(_row_group(parquet, ref.row_start, path), columns)
                if table.num_rows != ref.frames or table["episode_id"][0].as_py() != ref.episode_id:
                    raise TrainError(f"{path}: rows of {ref.episode_id} do not match the manifest")
                loaded[ref.episode_id] = _episode(table, ref, cameras, path)
        except TrainError:
            raise
        except (OSError, ValueError) as exc:
            raise TrainError(f"{path}: unreadable part ({exc})") from exc
    return [loaded[r.episode_id] for r in refs]


def _fixed(table: Any, name: str, path: Path) -> np.ndarray:
    column = table[name].combine_chunks()
    width = column.type.list_size
    values = column.values.to_numpy(zero_copy_only=False).astype(np.float32)
    array = values.reshape(-1, width)
    if not np.isfinite(array).all():
        raise TrainError(f"{path}: {name} holds NaN or infinite values")
    return array


def _episode(table: Any, ref: EpisodeRef, cameras: tuple[str, ...], path: Path) -> Episode:
    return Episode(
        episode_id=ref.episode_id,
        task=ref.task,
        instruction=str(table["instruction"][0].as_py()),
        images={c: table[IMAGE_PREFIX + c].to_pylist() for c in cameras},
        state=_fixed(table, "observation.state", path),
        action=_fixed(table, "action", path),
        skill_id=table["skill_id"].to_numpy().astype(np.int64),
        skill=[str(s) for s in table["skill"].to_pylist()],
        segment_index=table["segment_index"].to_numpy().astype(np.int64),
        segment_start=table["segment_start"].to_numpy().astype(np.int64),
    )
