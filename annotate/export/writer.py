"""Episodes of shards -> the files of a LeRobot v3.0 dataset (`lerobot_format`), streamed.

One episode at a time: its rows go into the open data file as one row group, its camera frames
into the open mp4 of each camera, its metadata row and stats into memory (a few hundred bytes
per episode). A data file and its videos close together after `frames_per_file` frames.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from annotate.export import lerobot_format as fmt
from annotate.export import skills as skill_columns
from annotate.export.config import ExportConfig
from annotate.export.errors import ExportError
from annotate.export.stats import (
    StatsAccumulator,
    episode_columns,
    image_stats,
    to_json,
    vector_stats,
)
from annotate.export.video import VideoEncoder, video_info
from annotate.shards import EpisodeRows, Layout

BOOKKEEPING = ("timestamp", "frame_index", "episode_index", "index", "task_index")


def features(layout: Layout, sizes: dict[str, tuple[int, int]], fps: int,
             config: ExportConfig) -> dict[str, dict[str, Any]]:
    """meta/info.json features in column order; sizes: camera -> (height, width)."""
    out: dict[str, dict[str, Any]] = {}
    for camera in layout.cameras:
        height, width = sizes[camera]
        out[fmt.CAMERA_PREFIX + camera] = fmt.video(
            height, width, video_info(config, fps, height, width)
        )
    out["observation.state"] = fmt.vector(len(layout.state_names), layout.state_names)
    out["action"] = fmt.vector(layout.action_dim, None)
    out.update(skill_columns.frame_features())
    out["timestamp"] = fmt.scalar("float32")
    for name in BOOKKEEPING[1:]:
        out[name] = fmt.scalar("int64")
    return out


class DatasetWriter:
    """Writes episodes into a dataset folder; `finish` writes the metadata.

    The folder is a staging folder: the caller renames it into place when `finish` returned.
    """

    def __init__(self, root: Path, layout: Layout, fps: int, config: ExportConfig) -> None:
        self.root, self.layout, self.fps, self.config = root, layout, fps, config
        self.tasks: dict[str, int] = {}
        self.episodes: list[dict[str, Any]] = []
        self.frames = 0  # rows written: the next row's global `index`
        self.sizes: dict[str, tuple[int, int]] = {}
        self._stats: dict[str, StatsAccumulator] = {}
        self._file = 0  # number of the open data file (and of its videos)
        self._file_frames = 0
        self._data: pq.ParquetWriter | None = None
        self._videos: dict[str, VideoEncoder] = {}
        self._schema: pa.Schema | None = None

    # --- files --------------------------------------------------------------------------

    def _open(self, sizes: dict[str, tuple[int, int]]) -> None:
        where = fmt.chunk_file(self._file)
        if self._schema is None:
            spec = features(self.layout, sizes, self.fps, self.config)
            self._schema = pa.schema(
                [pa.field(k, fmt.arrow_type(v)) for k, v in spec.items() if v["dtype"] != "video"]
            )
        path = self.root / fmt.DATA_PATH.format(**where)
        path.parent.mkdir(parents=True, exist_ok=True)
        # snappy, as LeRobot writes: every parquet reader of the ecosystem opens it.
        self._data = pq.ParquetWriter(path, self._schema, compression="snappy")
        for camera, (height, width) in sizes.items():
            key = fmt.CAMERA_PREFIX + camera
            self._videos[camera] = VideoEncoder(
                self.root / fmt.VIDEO_PATH.format(video_key=key, **where),
                fps=self.fps, height=height, width=width, config=self.config,
            )
        self._file_frames = 0

    def _close(self) -> None:
        if self._data is not None:
            self._data.close()
            self._data = None
        for encoder in self._videos.values():
            encoder.close()
        self._videos = {}

    def close(self) -> None:
        """Close the open files (after an error too)."""
        self._close()

    # --- episodes -----------------------------------------------------------------------

    def _task_indices(self, episode: EpisodeRows, subtask: np.ndarray,
                      skill_names: list[str]) -> tuple[np.ndarray, list[str]]:
        """Per-frame task_index and the episode's task strings (the frame's prompt)."""
        if self.config.prompt == "skill":
            texts = [skill_names[int(s)] for s in subtask]
        else:
            texts = [episode.instruction or episode.task] * len(subtask)
        for text in texts:
            self.tasks.setdefault(text, len(self.tasks))
        return np.array([self.tasks[t] for t in texts], dtype=np.int64), list(dict.fromkeys(texts))

    def add(self, episode: EpisodeRows, images: dict[str, np.ndarray],
            skill_names: list[str]) -> None:
        """Append one episode; images: camera -> uint8 (T, H, W, 3) RGB, decoded."""
        length = int(episode.timestamps.shape[0])
        sizes = {c: (int(f.shape[1]), int(f.shape[2])) for c, f in images.items()}
        if self.sizes and sizes != self.sizes:
            raise ExportError(
                f"episode {episode.episode_id}: camera sizes {sizes} differ from the first "
                f"episode's {self.sizes}; LeRobot needs one size per camera"
            )
        self.sizes = sizes
        if self._data is not None and self._file_frames + length > self.config.frames_per_file:
            self._close()
            self._file += 1
        if self._data is None:
            self._open(sizes)
        assert self._data is not None and self._schema is not None  # opened just above
        index = len(self.episodes)
        per_frame = skill_columns.frame_columns(episode)
        task_index, texts = self._task_indices(
            episode, per_frame[skill_columns.SUBTASK_INDEX], skill_names
        )
        frame_index = np.arange(length, dtype=np.int64)
        values: dict[str, np.ndarray] = {
            "observation.state": episode.state.astype(np.float32),
            "action": episode.action.astype(np.float32),
            **per_frame,
            # LeRobot's clock: frame k of an episode is at k / fps (checked on load).
            "timestamp": (frame_index / self.fps).astype(np.float32),
            "frame_index": frame_index,
            "episode_index": np.full(length, index, dtype=np.int64),
            "index": np.arange(self.frames, self.frames + length, dtype=np.int64),
            "task_index": task_index,
        }
        self._data.write_table(self._table(values), row_group_size=max(1, length))
        row: dict[str, Any] = {
            "episode_index": index,
            "tasks": texts,
            "length": length,
            "data/chunk_index": fmt.chunk_file(self._file)["chunk_index"],
            "data/file_index": fmt.chunk_file(self._file)["file_index"],
            "dataset_from_index": self.frames,
            "dataset_to_index": self.frames + length,
        }
        stats = {name: vector_stats(array) for name, array in values.items()}
        for camera, frames in images.items():
            encoder, key = self._videos[camera], fmt.CAMERA_PREFIX + camera
            start = encoder.frames
            encoder.write(frames)
            row[f"videos/{key}/chunk_index"] = fmt.chunk_file(self._file)["chunk_index"]
            row[f"videos/{key}/file_index"] = fmt.chunk_file(self._file)["file_index"]
            row[f"videos/{key}/from_timestamp"] = start / self.fps
            row[f"videos/{key}/to_timestamp"] = encoder.frames / self.fps
            stats[key] = image_stats(frames)
        row["meta/episodes/chunk_index"], row["meta/episodes/file_index"] = 0, 0
        row.update(skill_columns.episode_columns(episode))
        row["sce/episode_id"], row["sce/task"] = episode.episode_id, episode.task
        row["sce/instruction"] = episode.instruction
        row.update(episode_columns(stats, list(stats)))
        for name, value in stats.items():
            self._stats.setdefault(name, StatsAccumulator([])).add(value)
        self.episodes.append(row)
        self.frames += length
        self._file_frames += length

    def _table(self, values: dict[str, np.ndarray]) -> pa.Table:
        assert self._schema is not None
        columns = []
        for field in self._schema:
            array = values[field.name]
            if pa.types.is_fixed_size_list(field.type):
                flat = pa.array(array.reshape(-1), field.type.value_type)
                columns.append(pa.FixedSizeListArray.from_arrays(flat, field.type.list_size))
            else:
                columns.append(pa.array(array, field.type))
        return pa.Table.from_arrays(columns, schema=self._schema)

    # --- metadata -----------------------------------------------------------------------

    def finish(self, skill_names: list[str], robot_type: str | None) -> dict[str, Any]:
        """Close the files and write meta/; returns the info.json written."""
        self._close()
        if not self.episodes:
            raise ExportError(f"{self.root}: no episode to export")
        fmt.write_index_table(self.root / fmt.TASKS_PATH, list(self.tasks), "task_index")
        fmt.write_index_table(self.root / fmt.SUBTASKS_PATH, skill_names, "subtask_index")
        fmt.write_episodes(self.root / fmt.EPISODES_PATH, self.episodes)
        stats = {name: acc.result() for name, acc in self._stats.items()}
        fmt.write_json(self.root / fmt.STATS_PATH, to_json(stats))
        info = fmt.info_json(
            fps=self.fps,
            features=features(self.layout, self.sizes, self.fps, self.config),
            episodes=len(self.episodes),
            frames=self.frames,
            tasks=len(self.tasks),
            robot_type=robot_type,
        )
        fmt.write_json(self.root / fmt.INFO_PATH, info)
        return info
