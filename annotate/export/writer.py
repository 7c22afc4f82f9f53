"""Episodes of shards -> the files of a LeRobot v3.0 dataset (`lerobot_format`), streamed.

One episode at a time: its rows go into the open data file as one row group, its camera frames
into the open mp4 of each camera, its metadata row and stats into memory (a few hundred bytes
per episode). A data file and its videos close together after `frames_per_file` frames.

The video encoder is the export's bottleneck, so it has a thread to itself (`_encode`) and
nothing else runs there. Everything else about an episode runs on one worker thread (`_work`),
in this order: its frames are converted to the encoder's pixel format (the encoder starts on
the first few as soon as they are), its Parquet rows written, its stats and meta/episodes row
made; the metadata files after the last episode, while the encoder is still on it. Each of
the two runs its jobs in the order given, so rows, frames and files stay in episode order.
"""

from __future__ import annotations

from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any

import av
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from annotate.export import lerobot_format as fmt
from annotate.export import skills as skill_columns
from annotate.export.config import ExportConfig
from annotate.export.errors import ExportError
from annotate.export.stats import (
    StatsAccumulator,
    columns_stats,
    episode_columns,
    image_stats,
    to_json,
)
from annotate.export.video import VideoEncoder, video_info
from contract.layout import Layout
from contract.writer import EpisodeRows

BOOKKEEPING = ("timestamp", "frame_index", "episode_index", "index", "task_index")


def _encode(converted: list[tuple[VideoEncoder, list[Future[list[av.VideoFrame]]]]]) -> None:
    """One episode's frames into each camera's encoder, chunk by chunk as they are converted."""
    for encoder, chunks in converted:
        for chunk in chunks:
            encoder.write_converted(chunk.result())


def _close_all(encoders: list[VideoEncoder]) -> None:
    for encoder in encoders:
        encoder.close()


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
    Threads: the caller's (bookkeeping), `_work` (conversion, rows, stats, metadata, in the
    order given) and `_encode` (the encoders); an error on either surfaces in the next `add`
    or in `finish`.
    """

    def __init__(self, root: Path, layout: Layout, fps: int, config: ExportConfig) -> None:
        self.root, self.layout, self.fps, self.config = root, layout, fps, config
        self.tasks: dict[str, int] = {}
        self.episodes: list[dict[str, Any]] = []  # appended on `_work`, in episode order
        self.frames = 0  # rows written: the next row's global `index`
        self.sizes: dict[str, tuple[int, int]] = {}
        self._stats: dict[str, StatsAccumulator] = {}  # added to on `_work`
        self._added = 0  # episodes given to `add`
        self._file = 0  # number of the open data file (and of its videos)
        self._file_frames = 0
        self._video_frames: dict[str, int] = {}  # frames given to each open mp4
        self._data: pq.ParquetWriter | None = None
        self._videos: dict[str, VideoEncoder] = {}
        self._schema: pa.Schema | None = None
        # One worker each, so that jobs run in the order given: rows in episode order, the
        # frames the encoder needs first converted first, a file closed after its last write.
        self._work = ThreadPoolExecutor(max_workers=1, thread_name_prefix="export-work")
        self._encode = ThreadPoolExecutor(max_workers=1, thread_name_prefix="export-encode")
        self._jobs: list[Future[Any]] = []  # submitted, their errors not yet looked at
        self._encoding: Future[None] | None = None  # the episode the encoder has last been given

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
            self._video_frames[camera] = 0
        self._file_frames = 0

    def _close_files(self) -> None:
        """Close the open data file and its videos, each on its thread after its last write."""
        if self._data is not None:
            self._jobs.append(self._work.submit(self._data.close))
            self._data = None
        encoders = list(self._videos.values())
        self._jobs.append(self._encode.submit(_close_all, encoders))
        self._videos = {}

    def close(self) -> None:
        """Stop the threads and close the open files (after an error too)."""
        # What has not begun is dropped; a job in flight finishes before its file closes.
        self._work.shutdown(wait=True, cancel_futures=True)
        self._encode.shutdown(wait=True, cancel_futures=True)
        if self._data is not None:
            self._data.close()
            self._data = None
        for encoder in self._videos.values():
            encoder.close()
        self._videos = {}

    def _raise_failed(self) -> None:
        """Raise the first error of a finished job; forget the jobs that finished well."""
        for job in self._jobs:
            if job.done():
                job.result()
        self._jobs = [job for job in self._jobs if not job.done()]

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
        """Append one episode; images: camera -> uint8 (T, H, W, 3) RGB, decoded.

        Returns once the previous episode is encoded (so at most two are in memory here): this
        one is converted, written and encoded on the writer's threads meanwhile.
        """
        self._raise_failed()
        length = int(episode.timestamps.shape[0])
        sizes = {c: (int(f.shape[1]), int(f.shape[2])) for c, f in images.items()}
        if self.sizes and sizes != self.sizes:
            raise ExportError(
                f"episode {episode.episode_id}: camera sizes {sizes} differ from the first "
                f"episode's {self.sizes}; LeRobot needs one size per camera"
            )
        self.sizes = sizes
        if self._data is not None and self._file_frames + length > self.config.frames_per_file:
            self._close_files()
            self._file += 1
        if self._data is None:
            self._open(sizes)
        assert self._data is not None and self._schema is not None  # opened just above
        index = self._added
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
        where = fmt.chunk_file(self._file)
        row: dict[str, Any] = {
            "episode_index": index,
            "tasks": texts,
            "length": length,
            "data/chunk_index": where["chunk_index"],
            "data/file_index": where["file_index"],
            "dataset_from_index": self.frames,
            "dataset_to_index": self.frames + length,
        }
        for camera, frames in images.items():
            key, start = fmt.CAMERA_PREFIX + camera, self._video_frames[camera]
            self._video_frames[camera] = start + len(frames)
            row[f"videos/{key}/chunk_index"] = where["chunk_index"]
            row[f"videos/{key}/file_index"] = where["file_index"]
            row[f"videos/{key}/from_timestamp"] = start / self.fps
            row[f"videos/{key}/to_timestamp"] = self._video_frames[camera] / self.fps
        row["meta/episodes/chunk_index"], row["meta/episodes/file_index"] = 0, 0
        row.update(skill_columns.episode_columns(episode))
        row["sce/episode_id"], row["sce/task"] = episode.episode_id, episode.task
        row["sce/instruction"] = episode.instruction
        # The conversions first: the encoder waits for them, the rows wait for nobody.
        converted = [(self._videos[camera], self._videos[camera].convert_on(self._work, frames))
                     for camera, frames in images.items()]
        self._jobs.append(self._work.submit(self._write_rows, self._data, values, images, row))
        previous, self._encoding = self._encoding, self._encode.submit(_encode, converted)
        self._jobs.append(self._encoding)
        if previous is not None:
            previous.result()
        self._added += 1
        self.frames += length
        self._file_frames += length

    def _write_rows(self, data: pq.ParquetWriter, values: dict[str, np.ndarray],
                    images: dict[str, np.ndarray], row: dict[str, Any]) -> None:
        """The episode's row group, its stats (the rows' features, then the cameras') and its
        meta/episodes row."""
        length = len(values["index"])
        data.write_table(self._table(values), row_group_size=max(1, length))
        stats = columns_stats(values)
        for camera, frames in images.items():
            stats[fmt.CAMERA_PREFIX + camera] = image_stats(frames)
        row.update(episode_columns(stats, list(stats)))
        for name, value in stats.items():
            self._stats.setdefault(name, StatsAccumulator([])).add(value)
        self.episodes.append(row)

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
        """Close the files and write meta/; returns the info.json written.

        The metadata is written on `_work` once the last rows are, while the encoder is still
        on the last episode.
        """
        if not self._added:
            self.close()
            raise ExportError(f"{self.root}: no episode to export")
        self._close_files()
        meta: Future[dict[str, Any]] = self._work.submit(self._write_meta, skill_names,
                                                          robot_type)
        for job in [*self._jobs, meta]:
            job.result()
        self._jobs = []
        self.close()
        return meta.result()

    def _write_meta(self, skill_names: list[str], robot_type: str | None) -> dict[str, Any]:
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
