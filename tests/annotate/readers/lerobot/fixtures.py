"""Real LeRobot datasets (v2.1 and v3.0) for tests, written with pyarrow and cv2.VideoWriter.

Every frame carries its identity: a 4x4 grid of cells whose red/blue split spells the frame index
(bits 0-7), the episode index (bits 8-11) and a fixed marker (bits 12-15, the bottom row, so an
upside-down image reads wrong). Cells are 8x8 pixels at 32x32 and line up with the codec's blocks,
so the pattern survives mp4 and `read_pattern` recovers which row a decoded frame belongs to.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import cv2
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

CAMERA = "observation.images.front"
MARKER = 0b1010
STATE_NAMES = ["x", "y", "z", "qx", "qy", "qz", "qw", "gripper"]
TASKS = ("pick up the red cube", "open the top drawer")
GRIPPER_OPEN = 0.08  # m: state[:, 7] is a finger gap in [0, GRIPPER_OPEN]


@dataclass(frozen=True)
class Damage:
    """Faults written into a dataset on purpose (episode indices; None = none)."""

    nan_state: int | None = None  # NaN in observation.state at frame 3
    backwards_time: int | None = None  # timestamp of frame 5 repeats frame 3's
    zero_length: int | None = None  # an episode with no rows
    short_video: int | None = None  # its video lacks the last 3 frames


@dataclass(frozen=True)
class Built:
    """What a fixture wrote, to compare the reader's demos against."""

    root: Path
    version: str
    fps: int
    lengths: tuple[int, ...]
    tasks: tuple[str, ...]  # per episode
    states: tuple[np.ndarray, ...]  # float32 (T, 8) per episode
    actions: tuple[np.ndarray, ...]  # float32 (T, 7)
    frames: tuple[np.ndarray, ...]  # uint8 (T, H, W, 3) RGB as written
    files: dict[str, list[str]] = field(default_factory=dict)  # kind -> relative paths


def pattern(episode: int, frame: int, size: int = 32) -> np.ndarray:
    """The RGB frame (size, size, 3) that spells (episode, frame)."""
    code = (frame & 0xFF) | (episode & 0xF) << 8 | MARKER << 12
    cell = size // 4
    image = np.empty((size, size, 3), dtype=np.uint8)
    for bit in range(16):
        row, col = divmod(bit, 4)
        on = bool(code >> bit & 1)
        block = image[row * cell : (row + 1) * cell, col * cell : (col + 1) * cell]
        block[...] = (230, 100, 25) if on else (25, 100, 230)
    return image


def read_pattern(image: np.ndarray) -> tuple[int, int]:
    """(episode, frame) spelled by an RGB frame; (-1, -1) when the marker is wrong."""
    cell = image.shape[0] // 4
    code = 0
    for bit in range(16):
        row, col = divmod(bit, 4)
        block = image[row * cell : (row + 1) * cell, col * cell : (col + 1) * cell].astype(int)
        if block[..., 0].mean() > block[..., 2].mean():
            code |= 1 << bit
    if code >> 12 != MARKER:
        return -1, -1
    return code >> 8 & 0xF, code & 0xFF


def episode_state(episode: int, length: int) -> np.ndarray:
    """float32 (T, 8): x y z qx qy qz qw gripper; the gripper closes and reopens once."""
    t = np.arange(length, dtype=np.float64)
    angle = 0.05 * t + episode
    pos = np.stack([0.1 + 0.01 * t, -0.2 + 0.005 * t * episode, 0.3 - 0.002 * t], axis=1)
    quat = np.stack([np.zeros_like(t), np.zeros_like(t), np.sin(angle / 2), np.cos(angle / 2)], 1)
    phase = 2 * np.pi * t / max(length - 1, 1)
    gap = GRIPPER_OPEN * (0.5 + 0.5 * np.cos(phase)) * (1.0 - 0.1 * episode)
    return np.concatenate([pos, quat, gap[:, None]], axis=1).astype(np.float32)


def episode_action(episode: int, length: int) -> np.ndarray:
    t = np.arange(length, dtype=np.float64)[:, None]
    return (np.sin(t * 0.1 + np.arange(7) + episode) * 0.5).astype(np.float32)


def _write_video(path: Path, frames: list[np.ndarray], fps: int) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    height, width = frames[0].shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (width, height))
    assert writer.isOpened(), "cv2 cannot write mp4v here"
    for frame in frames:
        writer.write(cv2.cvtColor(frame, cv2.COLOR_RGB2BGR))
    writer.release()


def _png(image: np.ndarray) -> bytes:
    ok, data = cv2.imencode(".png", cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    assert ok
    return data.tobytes()


def _features(dtype: str, size: int, fps: int) -> dict[str, Any]:
    camera: dict[str, Any] = {
        "dtype": dtype,
        "shape": [size, size, 3],
        "names": ["height", "width", "channels"],
    }
    if dtype == "video":
        camera["info"] = {
            "video.fps": fps,
            "video.codec": "mp4v",
            "video.height": size,
            "video.width": size,
            "video.channels": 3,
        }
    scalar = {"shape": [1], "names": None}
    return {
        CAMERA: camera,
        "observation.state": {"dtype": "float32", "shape": [8], "names": STATE_NAMES},
        "action": {"dtype": "float32", "shape": [7], "names": [f"a{i}" for i in range(7)]},
        "timestamp": {"dtype": "float32", **scalar},
        "frame_index": {"dtype": "int64", **scalar},
        "episode_index": {"dtype": "int64", **scalar},
        "index": {"dtype": "int64", **scalar},
        "task_index": {"dtype": "int64", **scalar},
    }


def _table(
    episode: int,
    start: int,
    state: np.ndarray,
    action: np.ndarray,
    times: np.ndarray,
    task: int,
    images: list[bytes] | None,
    fixed: bool,
) -> pa.Table:
    n = len(state)
    vector = (lambda k: pa.list_(pa.float32(), k)) if fixed else (lambda k: pa.list_(pa.float32()))
    columns: dict[str, pa.Array] = {
        "observation.state": pa.array(list(state), type=vector(8)),
        "action": pa.array(list(action), type=vector(7)),
        "timestamp": pa.array(times, type=pa.float32()),
        "frame_index": pa.array(np.arange(n), type=pa.int64()),
        "episode_index": pa.array(np.full(n, episode), type=pa.int64()),
        "index": pa.array(np.arange(start, start + n), type=pa.int64()),
        "task_index": pa.array(np.full(n, task), type=pa.int64()),
    }
    if images is not None:
        kind = pa.struct([("bytes", pa.binary()), ("path", pa.string())])
        rows = [{"bytes": blob, "path": f"frame_{i:06d}.png"} for i, blob in enumerate(images)]
        columns[CAMERA] = pa.array(rows, type=kind)
    return pa.table(columns)


def _stats(state: np.ndarray) -> dict[str, list[float]]:
    return {
        "min": state.min(0).tolist(),
        "max": state.max(0).tolist(),
        "mean": state.mean(0).tolist(),
        "std": state.std(0).tolist(),
    }


def build(
    root: Path,
    version: Literal["v2.1", "v3.0"] = "v2.1",
    *,
    lengths: tuple[int, ...] = (20, 25, 30),
    images: Literal["video", "image"] = "video",
    size: int = 32,
    fps: int = 10,
    per_file: int | None = None,
    row_group_size: int | None = None,
    noise: bool = False,
    damage: Damage = Damage(),
) -> Built:
    """Write a dataset under `root`; v3.0 packs `per_file` episodes per data and video file."""
    rng = np.random.default_rng(0)
    tasks = tuple(TASKS[i % 2] for i in range(len(lengths)))
    states, actions, frames, tables, blobs = [], [], [], [], []
    for ep, length in enumerate(lengths):
        n = 0 if damage.zero_length == ep else length
        state, action = episode_state(ep, n), episode_action(ep, n)
        if damage.nan_state == ep:
            state[3, 0] = np.nan
        times = (np.arange(n) / fps).astype(np.float32)
        if damage.backwards_time == ep:
            times[5] = times[3]
        pictures = (
            np.stack([pattern(ep, f, size) for f in range(n)])
            if n
            else np.zeros((0, size, size, 3), np.uint8)
        )
        if noise and n:
            pictures = np.clip(pictures + rng.integers(-20, 21, pictures.shape), 0, 255)
            pictures = pictures.astype(np.uint8)
        states.append(state)
        actions.append(action)
        frames.append(pictures)
        blobs.append([_png(p) for p in pictures] if images == "image" else None)
        tables.append((state, action, times))
    built = Built(
        root,
        version,
        fps,
        tuple(len(s) for s in states),
        tasks,
        tuple(states),
        tuple(actions),
        tuple(frames),
        {"data": [], "video": []},
    )
    info: dict[str, Any] = {
        "codebase_version": version,
        "robot_type": "panda",
        "fps": fps,
        "total_episodes": len(lengths),
        "total_frames": int(sum(built.lengths)),
        "total_tasks": len(set(tasks)),
        "chunks_size": 1000,
        "splits": {"train": f"0:{len(lengths)}"},
        "features": _features(images, size, fps),
    }
    (root / "meta").mkdir(parents=True, exist_ok=True)
    task_index = {task: i for i, task in enumerate(dict.fromkeys(tasks))}
    if version == "v2.1":
        _write_v21(root, built, info, task_index, tables, blobs, damage)
    else:
        _write_v30(root, built, info, task_index, tables, blobs, damage, per_file, row_group_size)
    (root / "meta" / "info.json").write_text(json.dumps(info, indent=2))
    return built


def _write_v21(
    root: Path,
    built: Built,
    info: dict[str, Any],
    task_index: dict[str, int],
    tables: list[Any],
    blobs: list[Any],
    damage: Damage,
) -> None:
    info["data_path"] = "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet"
    info["video_path"] = (
        "videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4"
        if blobs[0] is None
        else None
    )
    episodes, stats, start = [], [], 0
    for ep, (state, action, times) in enumerate(tables):
        task = built.tasks[ep]
        table = _table(ep, start, state, action, times, task_index[task], blobs[ep], fixed=False)
        data = root / info["data_path"].format(episode_chunk=0, episode_index=ep)
        data.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(table, data)
        built.files["data"].append(str(data.relative_to(root)))
        if blobs[ep] is None and len(state):
            video = root / info["video_path"].format(
                episode_chunk=0, video_key=CAMERA, episode_index=ep
            )
            keep = len(state) - 3 if damage.short_video == ep else len(state)
            _write_video(video, list(built.frames[ep][:keep]), built.fps)
            built.files["video"].append(str(video.relative_to(root)))
        episodes.append({"episode_index": ep, "tasks": [task], "length": len(state)})
        if len(state):
            stats.append({"episode_index": ep, "stats": {"observation.state": _stats(state)}})
        start += len(state)
    lines = "\n".join(json.dumps(e) for e in episodes) + "\n"
    (root / "meta" / "episodes.jsonl").write_text(lines)
    (root / "meta" / "episodes_stats.jsonl").write_text("\n".join(json.dumps(s) for s in stats))
    (root / "meta" / "tasks.jsonl").write_text(
        "\n".join(json.dumps({"task_index": i, "task": t}) for t, i in task_index.items())
    )


def _write_v30(
    root: Path,
    built: Built,
    info: dict[str, Any],
    task_index: dict[str, int],
    tables: list[Any],
    blobs: list[Any],
    damage: Damage,
    per_file: int | None,
    row_group_size: int | None,
) -> None:
    info["data_path"] = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
    info["video_path"] = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
    info["data_files_size_in_mb"], info["video_files_size_in_mb"] = 100, 200
    per_file = per_file or len(tables)
    rows: list[dict[str, Any]] = []
    start = 0
    for file_index, first in enumerate(range(0, len(tables), per_file)):
        group = range(first, min(first + per_file, len(tables)))
        parts, video_frames = [], []
        for ep in group:
            state, action, times = tables[ep]
            task = built.tasks[ep]
            parts.append(
                _table(ep, start, state, action, times, task_index[task], blobs[ep], fixed=True)
            )
            keep = len(state) - 3 if damage.short_video == ep else len(state)
            from_s = len(video_frames) / built.fps
            video_frames += list(built.frames[ep][:keep])
            row = {
                "episode_index": ep,
                "tasks": [task],
                "length": len(state),
                "data/chunk_index": 0,
                "data/file_index": file_index,
                "dataset_from_index": start,
                "dataset_to_index": start + len(state),
                "meta/episodes/chunk_index": 0,
                "meta/episodes/file_index": 0,
            }
            if blobs[ep] is None:
                row.update(
                    {
                        f"videos/{CAMERA}/chunk_index": 0,
                        f"videos/{CAMERA}/file_index": file_index,
                        f"videos/{CAMERA}/from_timestamp": from_s,
                        f"videos/{CAMERA}/to_timestamp": len(video_frames) / built.fps,
                    }
                )
            if len(state):
                stats = _stats(state)
                row["stats/observation.state/min"] = stats["min"]
                row["stats/observation.state/max"] = stats["max"]
            rows.append(row)
            start += len(state)
        data = root / info["data_path"].format(chunk_index=0, file_index=file_index)
        data.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(pa.concat_tables(parts), data, row_group_size=row_group_size)
        built.files["data"].append(str(data.relative_to(root)))
        if blobs[group[0]] is None:
            video = root / info["video_path"].format(
                video_key=CAMERA, chunk_index=0, file_index=file_index
            )
            _write_video(video, video_frames, built.fps)
            built.files["video"].append(str(video.relative_to(root)))
    episodes = root / "meta" / "episodes" / "chunk-000" / "file-000.parquet"
    episodes.parent.mkdir(parents=True, exist_ok=True)
    keys = dict.fromkeys(key for row in rows for key in row)
    pq.write_table(pa.table({key: [row.get(key) for row in rows] for key in keys}), episodes)
    # LeRobot writes a pandas frame indexed by the task string.
    tasks = pa.table({"task_index": list(task_index.values()), "task": list(task_index)})
    pq.write_table(tasks, root / "meta" / "tasks.parquet")
    if blobs[0] is not None:
        info["video_path"] = None
