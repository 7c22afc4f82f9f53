"""Demo frames from a shards folder (pyarrow only: `annotate/` is never imported), for the
feature-drift and alpha analyses.

The manifest is the commit point of a shards folder: only the episodes it lists are read, each
from its part file and row range (one row group per episode).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pyarrow.parquet as pq

from evaluate.errors import EvaluateError

IMAGE_PREFIX = "observation.images."
_COLUMNS = ("episode_id", "task", "instruction", "frame_index", "observation.state",
            "segment_start", "boundary", "skill_id")


@dataclass(frozen=True)
class DemoEpisode:
    """One annotated demo. images: camera -> uint8 (T, H, W, 3) RGB, top row first; state
    float32 (T, D) in `sim.STATE_NAMES` layout; segment_start (T,) the first frame of each
    frame's segment; boundary (T,) why that segment starts ("start", "gripper", "motion")."""

    episode_id: str
    task: str
    instruction: str
    frame_index: np.ndarray
    images: dict[str, np.ndarray]
    state: np.ndarray
    segment_start: np.ndarray
    boundary: tuple[str, ...]
    skill_id: np.ndarray

    @property
    def length(self) -> int:
        return int(self.frame_index.shape[0])


def manifest_episodes(shards: Path) -> list[dict[str, Any]]:
    """The manifest's episode entries (id, task, file, rows), in annotation order."""
    path = shards / "manifest.json"
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        return [dict(e) for e in data["episodes"]]
    except FileNotFoundError:
        raise EvaluateError(f"{shards}: no manifest.json (not a shards folder?)") from None
    except (OSError, ValueError, KeyError, TypeError) as error:
        raise EvaluateError(f"{path}: unreadable manifest: {error}") from error


def _decode(jpeg: bytes, size: int | None) -> np.ndarray:
    image = cv2.imdecode(np.frombuffer(jpeg, dtype=np.uint8), cv2.IMREAD_COLOR)
    if image is None:
        raise EvaluateError("undecodable JPEG frame in the shards")
    image = cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
    if size is not None and image.shape[:2] != (size, size):
        image = cv2.resize(image, (size, size), interpolation=cv2.INTER_AREA)
    return image


def read_episode(
    shards: Path, entry: dict[str, Any], cameras: tuple[str, ...], image_size: int | None = None
) -> DemoEpisode:
    """The frames of the manifest entry `entry`, images resized to `image_size` when given."""
    path = shards / str(entry["file"])
    try:
        parquet = pq.ParquetFile(path)
    except OSError as error:
        raise EvaluateError(f"{path}: unreadable part: {error}") from error
    start = int(entry["rows"][0])
    offset = 0
    for group in range(parquet.num_row_groups):
        if offset == start:
            break
        offset += parquet.metadata.row_group(group).num_rows
    else:
        raise EvaluateError(f"{path}: no row group starts at row {start}")
    columns = [*_COLUMNS, *(f"{IMAGE_PREFIX}{cam}" for cam in cameras)]
    try:
        table = parquet.read_row_group(group, columns=columns)
    except (KeyError, ValueError) as error:  # pyarrow names the missing column
        raise EvaluateError(f"{path}: {error} (cameras asked: {list(cameras)})") from error
    if table.column("episode_id")[0].as_py() != entry["episode_id"]:
        raise EvaluateError(f"{path}: row group {group} is not episode {entry['episode_id']}")
    width = table.schema.field("observation.state").type.list_size
    state = np.asarray(table.column("observation.state").combine_chunks().flatten())
    return DemoEpisode(
        episode_id=str(entry["episode_id"]),
        task=str(table.column("task")[0].as_py()),
        instruction=str(table.column("instruction")[0].as_py()),
        frame_index=np.asarray(table.column("frame_index"), dtype=np.int64),
        images={
            cam: np.stack(
                [_decode(j, image_size) for j in table.column(f"{IMAGE_PREFIX}{cam}").to_pylist()]
            )
            for cam in cameras
        },
        state=state.reshape(-1, width).astype(np.float32),
        segment_start=np.asarray(table.column("segment_start"), dtype=np.int64),
        boundary=tuple(str(b) for b in table.column("boundary").to_pylist()),
        skill_id=np.asarray(table.column("skill_id"), dtype=np.int64),
    )


def task_episodes(
    shards: Path,
    task: str,
    episode_ids: tuple[str, ...] | None,
    cameras: tuple[str, ...],
    image_size: int | None = None,
    limit: int | None = None,
) -> list[DemoEpisode]:
    """Up to `limit` demos of `task`: those named in `episode_ids` (the held-out ones, in that
    order), or every demo of the task when None."""
    entries = [e for e in manifest_episodes(shards) if e.get("task") == task]
    if episode_ids is not None:
        by_id = {e["episode_id"]: e for e in entries}
        missing = [i for i in episode_ids if i not in by_id]
        if missing:
            raise EvaluateError(f"{shards}: held-out episode(s) {missing} of {task} not found")
        entries = [by_id[i] for i in episode_ids]
    if not entries:
        raise EvaluateError(f"{shards}: no demos of task {task!r}")
    return [read_episode(shards, e, cameras, image_size) for e in entries[:limit]]
