"""Skill-annotated Parquet shards: the schema and an append-only part writer (DESIGN.md).

One row per timestep, Hive-partitioned by task (`data/task=<task>/part-NNNNN.parquet`),
zstd-compressed, one row group per episode, column names after LeRobot's where one exists.
Parts are written under a temporary name and renamed when complete; an existing part is never
opened for writing again, so appending a run leaves every earlier file byte-identical.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

# 2: adjacent segments grounded to the same skill are merged (annotate.merging), so no two
# adjacent segments of an episode share a skill id; the columns are those of version 1.
SCHEMA_VERSION = 2
DATA_DIR = "data"
BOUNDARIES = ("start", "gripper", "motion")
IMAGE_PREFIX = "observation.images."


@dataclass(frozen=True)
class Layout:
    """What every row of a shard dataset holds: fixed for the dataset's lifetime.

    state_names: names of `observation.state`'s dimensions; action_dim: width of `action`;
    cameras: the `observation.images.<camera>` columns (JPEG bytes).
    """

    state_names: tuple[str, ...]
    action_dim: int
    cameras: tuple[str, ...]

    def to_json(self) -> dict[str, object]:
        return {
            "state_names": list(self.state_names),
            "action_dim": self.action_dim,
            "cameras": list(self.cameras),
        }

    @classmethod
    def from_json(cls, data: dict[str, object]) -> Layout:
        return cls(
            state_names=tuple(str(n) for n in data["state_names"]),  # type: ignore[attr-defined]
            action_dim=int(data["action_dim"]),  # type: ignore[call-overload]
            cameras=tuple(str(c) for c in data["cameras"]),  # type: ignore[attr-defined]
        )


def state_names(joints: int, objects: tuple[str, ...] = ()) -> tuple[str, ...]:
    """The canonical state layout: eef position, quaternion (xyzw), gripper opening, joints,
    then the object observation's columns when the run stores it (`--state robot+objects`)."""
    return (
        "eef_pos.x",
        "eef_pos.y",
        "eef_pos.z",
        "eef_quat.x",
        "eef_quat.y",
        "eef_quat.z",
        "eef_quat.w",
        "gripper",
        *(f"joint.{i}" for i in range(joints)),
        *objects,
    )


def schema(layout: Layout) -> pa.Schema:
    """The Arrow schema of every part; the state names travel in the schema metadata."""
    fields = [
        pa.field("episode_id", pa.string()),
        pa.field("episode_index", pa.int64()),
        pa.field("task", pa.string()),
        pa.field("task_index", pa.int64()),
        pa.field("instruction", pa.string()),
        pa.field("frame_index", pa.int64()),
        pa.field("timestamp", pa.float64()),
        *(pa.field(f"observation.images.{cam}", pa.binary()) for cam in layout.cameras),
        pa.field("observation.state", pa.list_(pa.float32(), len(layout.state_names))),
        pa.field("action", pa.list_(pa.float32(), layout.action_dim)),
        pa.field("skill_id", pa.int64()),
        pa.field("skill", pa.string()),
        pa.field("segment_index", pa.int64()),
        pa.field("segment_start", pa.int64()),
        pa.field("segment_end", pa.int64()),
        pa.field("boundary", pa.string()),
    ]
    meta = {
        "schema_version": SCHEMA_VERSION,
        "image_format": "jpeg",
        **layout.to_json(),
    }
    return pa.schema(fields, metadata={b"sce": json.dumps(meta, sort_keys=True).encode()})


@dataclass(frozen=True)
class EpisodeRows:
    """One annotated episode, ready to become rows.

    state float32 (T, D); action float32 (T, A); images camera -> T JPEG byte strings;
    segments: (start, end exclusive, boundary) per segment; skills: (id, name) per segment.
    """

    episode_id: str
    episode_index: int
    task: str
    task_index: int
    instruction: str
    timestamps: np.ndarray
    state: np.ndarray
    action: np.ndarray
    images: dict[str, Sequence[bytes]]
    segments: Sequence[tuple[int, int, str]]
    skills: Sequence[tuple[int, str]]

    def table(self, target: pa.Schema) -> pa.Table:
        frames = int(self.timestamps.shape[0])
        seg_of_frame = np.empty(frames, dtype=np.int64)
        for index, (start, end, _) in enumerate(self.segments):
            seg_of_frame[start:end] = index
        starts = np.array([s for s, _, _ in self.segments], dtype=np.int64)[seg_of_frame]
        ends = np.array([e for _, e, _ in self.segments], dtype=np.int64)[seg_of_frame]
        boundary = [self.segments[i][2] for i in seg_of_frame]
        skill_ids = np.array([sid for sid, _ in self.skills], dtype=np.int64)[seg_of_frame]
        skill_names = [self.skills[i][1] for i in seg_of_frame]
        width = self.state.shape[1]
        columns: dict[str, pa.Array] = {
            "episode_id": pa.array([self.episode_id] * frames, pa.string()),
            "episode_index": pa.array(np.full(frames, self.episode_index, np.int64)),
            "task": pa.array([self.task] * frames, pa.string()),
            "task_index": pa.array(np.full(frames, self.task_index, np.int64)),
            "instruction": pa.array([self.instruction] * frames, pa.string()),
            "frame_index": pa.array(np.arange(frames, dtype=np.int64)),
            "timestamp": pa.array(self.timestamps.astype(np.float64)),
            **{
                f"observation.images.{cam}": pa.array(list(jpegs), pa.binary())
                for cam, jpegs in self.images.items()
            },
            "observation.state": pa.FixedSizeListArray.from_arrays(
                pa.array(self.state.astype(np.float32).reshape(-1)), width
            ),
            "action": pa.FixedSizeListArray.from_arrays(
                pa.array(self.action.astype(np.float32).reshape(-1)), self.action.shape[1]
            ),
            "skill_id": pa.array(skill_ids),
            "skill": pa.array(skill_names, pa.string()),
            "segment_index": pa.array(seg_of_frame),
            "segment_start": pa.array(starts),
            "segment_end": pa.array(ends),
            "boundary": pa.array(boundary, pa.string()),
        }
        return pa.table([columns[f.name] for f in target], schema=target)


def read_episode(path: Path, row_start: int, *, images: bool = True) -> EpisodeRows:
    """The episode whose row group starts at row `row_start` of part `path`, as written.

    The inverse of `EpisodeRows.table`: segments and skills come back from the per-frame
    columns. images=False leaves the JPEG columns unread (`images` is then empty). Raises
    `ValueError` naming the part when no row group starts there, `KeyError` for a missing
    column and `OSError` / `pyarrow.ArrowException` for an unreadable file.
    """
    with pq.ParquetFile(path) as parquet:
        starts = np.cumsum([0] + [parquet.metadata.row_group(i).num_rows
                                  for i in range(parquet.metadata.num_row_groups)])
        hits = np.flatnonzero(starts[:-1] == row_start)
        if hits.size == 0:
            raise ValueError(f"{path}: no row group starts at row {row_start}")
        names = parquet.schema_arrow.names
        columns = [n for n in names if images or not n.startswith(IMAGE_PREFIX)]
        table = parquet.read_row_group(int(hits[0]), columns=columns)
    column = table.column

    def fixed(name: str) -> np.ndarray:
        array = column(name).combine_chunks()
        values = array.values.to_numpy(zero_copy_only=False).astype(np.float32)
        return values.reshape(len(array), array.type.list_size)

    segment = column("segment_index").to_numpy()
    firsts = np.flatnonzero(np.r_[True, segment[1:] != segment[:-1]])
    ends = column("segment_end").to_numpy()
    boundary, skill = column("boundary").to_pylist(), column("skill").to_pylist()
    skill_id = column("skill_id").to_numpy()
    return EpisodeRows(
        episode_id=str(column("episode_id")[0].as_py()),
        episode_index=int(column("episode_index")[0].as_py()),
        task=str(column("task")[0].as_py()),
        task_index=int(column("task_index")[0].as_py()),
        instruction=str(column("instruction")[0].as_py()),
        timestamps=column("timestamp").to_numpy().astype(np.float64),
        state=fixed("observation.state"),
        action=fixed("action"),
        images={
            n[len(IMAGE_PREFIX) :]: column(n).to_pylist()
            for n in columns
            if n.startswith(IMAGE_PREFIX)
        },
        segments=[(int(f), int(ends[f]), str(boundary[f])) for f in firsts],
        skills=[(int(skill_id[f]), str(skill[f])) for f in firsts],
    )


def part_path(root: Path, task: str, number: int) -> Path:
    """Deterministic part name: data/task=<task>/part-NNNNN.parquet."""
    return root / DATA_DIR / f"task={task}" / f"part-{number:05d}.parquet"


def write_part(path: Path, episodes: Sequence[EpisodeRows], target: pa.Schema) -> int:
    """Write one part (a row group per episode) atomically; returns the rows written."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    rows = 0
    try:
        # JPEG bytes do not compress: zstd on them only costs CPU in the (serial) writer.
        compression = {
            f.name: "none" if f.name.startswith(IMAGE_PREFIX) else "zstd" for f in target
        }
        with pq.ParquetWriter(
            tmp,
            target,
            compression=compression,  # type: ignore[arg-type]
            use_dictionary=["episode_id", "task", "instruction", "skill", "boundary"],
        ) as writer:
            for episode in episodes:
                table = episode.table(target)
                writer.write_table(table, row_group_size=max(1, table.num_rows))
                rows += table.num_rows
        with open(tmp, "rb+") as handle:
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return rows
