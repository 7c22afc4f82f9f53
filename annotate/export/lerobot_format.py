"""The files of a LeRobot v3.0 dataset: paths, `meta/info.json`, the task tables, episodes.

What LeRobot 0.4.x writes and loads (`LeRobotDataset`, `codebase_version` "v3.0"):

    meta/info.json                      features (dtype, shape, names), fps, path templates
    meta/stats.json                     per-feature stats (annotate.export.stats)
    meta/tasks.parquet                  task string (the pandas index) -> task_index
    meta/subtasks.parquet               subtask string (the pandas index) -> subtask_index
    meta/episodes/chunk-000/file-000.parquet   one row per episode: length, tasks, rows, videos
    data/chunk-CCC/file-FFF.parquet     one row per frame, many episodes per file
    videos/<key>/chunk-CCC/file-FFF.mp4 one stream per camera, many episodes per file

The annotation reader `annotate.readers.lerobot` reads these files back.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

CODEBASE_VERSION = "v3.0"
CHUNKS_SIZE = 1000  # files per chunk folder, as LeRobot
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
EPISODES_PATH = "meta/episodes/chunk-000/file-000.parquet"
INFO_PATH = "meta/info.json"
STATS_PATH = "meta/stats.json"
TASKS_PATH = "meta/tasks.parquet"
SUBTASKS_PATH = "meta/subtasks.parquet"
CAMERA_PREFIX = "observation.images."
FSYNC_THREADS = 16  # fsyncs in flight at once (they wait on the disk, not on a core)


def chunk_file(number: int) -> dict[str, int]:
    """The (chunk_index, file_index) of the `number`-th file of a kind."""
    return {"chunk_index": number // CHUNKS_SIZE, "file_index": number % CHUNKS_SIZE}


def scalar(dtype: str) -> dict[str, Any]:
    return {"dtype": dtype, "shape": [1], "names": None}


def vector(width: int, names: Sequence[str] | None) -> dict[str, Any]:
    return {"dtype": "float32", "shape": [width], "names": list(names) if names else None}


def video(height: int, width: int, info: dict[str, Any]) -> dict[str, Any]:
    return {
        "dtype": "video",
        "shape": [height, width, 3],
        "names": ["height", "width", "channels"],
        "info": info,
    }


def info_json(
    *,
    fps: int,
    features: dict[str, dict[str, Any]],
    episodes: int,
    frames: int,
    tasks: int,
    robot_type: str | None,
) -> dict[str, Any]:
    """meta/info.json; `features` in column order, the bookkeeping columns included."""
    has_video = any(f["dtype"] == "video" for f in features.values())
    return {
        "codebase_version": CODEBASE_VERSION,
        "robot_type": robot_type,
        "total_episodes": episodes,
        "total_frames": frames,
        "total_tasks": tasks,
        "chunks_size": CHUNKS_SIZE,
        "data_files_size_in_mb": 100,
        "video_files_size_in_mb": 200,
        "fps": fps,
        "splits": {"train": f"0:{episodes}"},
        "data_path": DATA_PATH,
        "video_path": VIDEO_PATH if has_video else None,
        "features": features,
    }


def arrow_type(spec: dict[str, Any]) -> pa.DataType:
    """The column type LeRobot (through HF datasets) expects for a non-video feature."""
    base = pa.from_numpy_dtype(spec["dtype"]) if spec["dtype"] != "string" else pa.string()
    width = int(spec["shape"][0])
    return base if list(spec["shape"]) == [1] else pa.list_(base, width)


def write_json(path: Path, data: Any) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=4, ensure_ascii=False) + "\n", encoding="utf-8")


def write_index_table(path: Path, names: Sequence[str], index_column: str) -> None:
    """A pandas-style table: strings as the (unnamed) index, `index_column` = 0..n-1.

    LeRobot reads meta/tasks.parquet and meta/subtasks.parquet with `pandas.read_parquet` and
    looks a frame's text up by position (`tasks.iloc[task_index].name`), so the rows are in
    index order and the strings travel as the pandas index, declared in the schema metadata.
    """
    pandas_meta = {
        "index_columns": ["__index_level_0__"],
        "column_indexes": [
            {"name": None, "field_name": None, "pandas_type": "unicode",
             "numpy_type": "object", "metadata": {"encoding": "UTF-8"}}
        ],
        "columns": [
            {"name": index_column, "field_name": index_column, "pandas_type": "int64",
             "numpy_type": "int64", "metadata": None},
            {"name": None, "field_name": "__index_level_0__", "pandas_type": "unicode",
             "numpy_type": "object", "metadata": None},
        ],
        "attributes": {},
        "creator": {"library": "pyarrow", "version": pa.__version__},
        "pandas_version": "2.2.3",
    }
    schema = pa.schema(
        [pa.field(index_column, pa.int64()), pa.field("__index_level_0__", pa.string())],
        metadata={b"pandas": json.dumps(pandas_meta).encode()},
    )
    table = pa.table([pa.array(range(len(names)), pa.int64()), pa.array(list(names))],
                     schema=schema)
    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(table, path)


def write_episodes(path: Path, rows: Sequence[dict[str, Any]]) -> None:
    """meta/episodes: one row per episode (lists for tasks, segments and stats)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(pa.Table.from_pylist(list(rows)), path)


def _fsync(path: Path) -> None:
    with open(path, "rb") as handle:
        os.fsync(handle.fileno())


def fsync_tree(root: Path) -> None:
    """Flush every file under `root` to disk before the folder is renamed into place.

    All at once, from a thread per file (at most FSYNC_THREADS): the filesystem commits
    concurrent fsyncs together, measured 9-24 ms instead of 34-40 ms one after another for the
    ten files of a small export on ext4.
    """
    paths = [Path(folder) / name for folder, _, files in os.walk(root) for name in files]
    with ThreadPoolExecutor(max_workers=max(1, min(FSYNC_THREADS, len(paths)))) as pool:
        list(pool.map(_fsync, paths))  # list(): an fsync's error is raised here
