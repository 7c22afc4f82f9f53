"""LeRobot dataset metadata (codebase v2.0, v2.1, v3.0): `meta/` read into records, no rows.

v2.x keeps one parquet (and one mp4 per camera) per episode and lists the episodes in
`meta/episodes.jsonl`; v3.0 packs many episodes into shared parquet and mp4 files and gives each
episode's rows (`dataset_from_index..dataset_to_index`) and video span (`from_timestamp..`) in
`meta/episodes/chunk-*/file-*.parquet`. Both become a list of `Episode`s saying where to look.
"""

from __future__ import annotations

import hashlib
import itertools
import json
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from annotate.errors import BadInputError

SUPPORTED_VERSIONS = ("v2.0", "v2.1", "v3.0")
NUMERIC = ("float16", "float32", "float64", "int8", "int16", "int32", "int64", "bool")
# What file and parquet reading raise (ArrowInvalid and JSONDecodeError are ValueErrors).
READ_ERRORS = (OSError, ValueError, pa.ArrowException)
ROW_ERRORS = (KeyError, TypeError, ValueError)  # a metadata row with a missing or null field


@dataclass(frozen=True)
class Episode:
    """One episode's place on disk; files relative to the dataset folder.

    videos: video feature -> (mp4 file, from_timestamp s, to_timestamp s or None); a frame at
    episode time t is frame round((from_timestamp + t) * fps) of the file.
    """

    index: int
    length: int
    tasks: tuple[str, ...]
    data_file: str
    row_offset: int  # first row of the episode in data_file
    first_index: int | None  # its global `index` (v3), to check the metadata against the rows
    videos: dict[str, tuple[str, float, float | None]] = field(default_factory=dict)

    @property
    def key(self) -> str:
        return f"episode_{self.index:06d}"


@dataclass(frozen=True)
class Meta:
    """A dataset's metadata: features as in info.json, episodes in episode_index order."""

    root: Path
    version: str
    fps: float
    features: dict[str, dict[str, Any]]
    total_frames: int
    episodes: tuple[Episode, ...]
    tasks: dict[int, str]  # task_index -> task string
    episode_files: tuple[Path, ...]
    files: tuple[Path, ...]  # the metadata files the source hash covers
    declared_episodes: int | None  # info.json total_episodes


def bad(root: Path, reason: str, episode: str | None = None) -> BadInputError:
    return BadInputError(str(root), reason, episode=episode)


def shape(spec: dict[str, Any]) -> tuple[int, ...]:
    return tuple(int(n) for n in spec.get("shape") or ())


def width(spec: dict[str, Any]) -> int:
    """Values per row of a feature (its flattened shape)."""
    return int(np.prod(shape(spec))) if shape(spec) else 1


def dim_names(spec: dict[str, Any]) -> list[str] | None:
    """Flat dimension names: a list, or v2.0's {"motors": [...]} style; None when absent."""
    names = spec.get("names")
    if isinstance(names, dict):
        names = [n for group in names.values() for n in (group if isinstance(group, list) else [])]
    if not isinstance(names, list) or any(isinstance(n, list | dict) for n in names):
        return None
    return [str(n) for n in names] if len(names) == width(spec) else None


def read_json(root: Path, rel: str) -> Any:
    try:
        return json.loads((root / rel).read_text(encoding="utf-8"))
    except FileNotFoundError as err:
        raise bad(root, f"missing {rel}") from err
    except READ_ERRORS as err:
        raise bad(root, f"cannot read {rel}: {err}") from err


def read_jsonl(root: Path, rel: str) -> list[dict[str, Any]]:
    try:
        lines = (root / rel).read_text(encoding="utf-8").splitlines()
    except FileNotFoundError as err:
        raise bad(root, f"missing {rel}") from err
    except READ_ERRORS as err:
        raise bad(root, f"cannot read {rel}: {err}") from err
    rows = []
    for number, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except ValueError as err:
            raise bad(root, f"{rel} line {number}: invalid JSON ({err})") from err
        if not isinstance(row, dict):
            raise bad(root, f"{rel} line {number}: not a JSON object")
        rows.append(row)
    return rows


def read_parquet(root: Path, file: Path, columns: list[str] | None = None) -> pa.Table:
    """A small metadata table; `columns` the file lacks are left out, not an error."""
    rel = file.relative_to(root)
    try:
        names = pq.read_schema(file).names
        keep = None if columns is None else [c for c in columns if c in names]
        return pq.read_table(file, columns=keep)
    except FileNotFoundError as err:
        raise bad(root, f"missing {rel}") from err
    except READ_ERRORS as err:
        raise bad(root, f"cannot read {rel}: {err}") from err


def _template(root: Path, key: str, template: str, **values: Any) -> str:
    try:
        return str(template).format(**values)
    except (KeyError, IndexError, ValueError) as err:
        reason = f"meta/info.json {key} {template!r} is not a usable template ({err})"
        raise bad(root, reason) from err


def _v2_episodes(root: Path, info: dict[str, Any], videos: list[str]) -> list[Episode]:
    try:
        chunks = int(info["chunks_size"])
    except (TypeError, ValueError) as err:
        raise bad(root, f"meta/info.json chunks_size is not a number ({err})") from err
    episodes = []
    for row in read_jsonl(root, "meta/episodes.jsonl"):
        try:
            index, length = int(row["episode_index"]), int(row["length"])
        except ROW_ERRORS as err:
            raise bad(
                root, f"meta/episodes.jsonl: entry without episode_index/length ({err})"
            ) from err
        where = {"episode_chunk": index // max(chunks, 1), "episode_index": index}
        clips: dict[str, tuple[str, float, float | None]] = {
            key: (
                _template(root, "video_path", info["video_path"], video_key=key, **where),
                0.0,
                None,
            )
            for key in videos
        }
        data = _template(root, "data_path", info["data_path"], **where)
        tasks = tuple(str(t) for t in row.get("tasks") or ())
        episodes.append(Episode(index, length, tasks, data, 0, None, clips))
    return episodes


def _v3_row(
    root: Path, info: dict[str, Any], videos: list[str], row: dict[str, Any], start: int
) -> Episode:
    data = _template(
        root,
        "data_path",
        info["data_path"],
        chunk_index=int(row["data/chunk_index"]),
        file_index=int(row["data/file_index"]),
    )
    clips = {}
    for key in videos:
        where = {
            "chunk_index": int(row[f"videos/{key}/chunk_index"]),
            "file_index": int(row[f"videos/{key}/file_index"]),
        }
        end = row.get(f"videos/{key}/to_timestamp")
        path = _template(root, "video_path", info["video_path"], video_key=key, **where)
        start_s = float(row[f"videos/{key}/from_timestamp"])
        clips[key] = (path, start_s, None if end is None else float(end))
    first, length = int(row["dataset_from_index"]), int(row["length"])
    if int(row["dataset_to_index"]) - first != length:
        raise ValueError("dataset_to_index - dataset_from_index != length")
    tasks = tuple(str(t) for t in row.get("tasks") or ())
    return Episode(int(row["episode_index"]), length, tasks, data, first - start, first, clips)


def _v3_episodes(
    root: Path, info: dict[str, Any], videos: list[str]
) -> tuple[list[Episode], list[Path]]:
    files = sorted((root / "meta" / "episodes").rglob("*.parquet"))
    if not files:
        raise bad(root, "missing meta/episodes/chunk-*/file-*.parquet (the v3.0 episode list)")
    needed = [
        "episode_index",
        "length",
        "data/chunk_index",
        "data/file_index",
        "dataset_from_index",
        "dataset_to_index",
    ]
    needed += [
        f"videos/{k}/{c}" for k in videos for c in ("chunk_index", "file_index", "from_timestamp")
    ]
    optional = ["tasks", *(f"videos/{k}/to_timestamp" for k in videos)]
    rows: list[dict[str, Any]] = []
    for file in files:
        table = read_parquet(root, file, needed + optional)
        lacking = [c for c in needed if c not in table.column_names]
        if lacking:
            raise bad(root, f"{file.relative_to(root)} lacks columns {lacking}")
        rows.extend(table.to_pylist())
    # A data file holds consecutive episodes, so its first row has the smallest global index.
    starts: dict[tuple[Any, Any], int] = {}
    for row in rows:
        where, first = (row["data/chunk_index"], row["data/file_index"]), row["dataset_from_index"]
        if isinstance(first, int):
            starts[where] = min(starts.get(where, first), first)
    episodes = []
    for row in rows:
        try:
            start = starts[(row["data/chunk_index"], row["data/file_index"])]
            episodes.append(_v3_row(root, info, videos, row, start))
        except ROW_ERRORS as err:
            raise bad(
                root, f"meta/episodes: bad entry for episode {row.get('episode_index')} ({err})"
            ) from err
    return episodes, files


def _tasks(root: Path, version: str) -> tuple[dict[int, str], list[Path]]:
    """task_index -> task string (used when an episode lists no task); the file is optional."""
    name = "meta/tasks.parquet" if version == "v3.0" else "meta/tasks.jsonl"
    path = root / name
    if not path.is_file():
        return {}, []
    try:
        if version == "v3.0":
            table = read_parquet(root, path)
            # pandas writes the task strings as the index: a "task" or "__index_level_0__" column.
            text = next(c for c in ("task", "__index_level_0__") if c in table.column_names)
            pairs: Iterable[tuple[Any, Any]] = zip(
                table.column("task_index").to_pylist(), table.column(text).to_pylist(), strict=True
            )
        else:
            pairs = ((r["task_index"], r["task"]) for r in read_jsonl(root, name))
        return {int(i): str(t) for i, t in pairs}, [path]
    except (StopIteration, *ROW_ERRORS) as err:
        raise bad(root, f"{name} lacks task / task_index ({err})") from err


def load_meta(root: Path) -> Meta:
    """Read `meta/` (info, episode list, tasks); raises `BadInputError`."""
    info = read_json(root, "meta/info.json")
    if not isinstance(info, dict):
        raise bad(root, "meta/info.json is not a JSON object")
    lacking = [k for k in ("codebase_version", "fps", "features", "data_path") if k not in info]
    if lacking:
        raise bad(root, f"meta/info.json lacks keys {lacking}")
    version = str(info["codebase_version"])
    if version not in SUPPORTED_VERSIONS:
        raise bad(
            root,
            f"unsupported codebase_version {version!r} (supported: "
            f"{', '.join(SUPPORTED_VERSIONS)}); convert it with LeRobot first",
        )
    features = info["features"]
    if not isinstance(features, dict) or not all(isinstance(v, dict) for v in features.values()):
        raise bad(root, "meta/info.json features must map names to {dtype, shape, names}")
    videos = [k for k, spec in features.items() if spec.get("dtype") == "video"]
    if videos and not info.get("video_path"):
        raise bad(root, "meta/info.json lacks keys ['video_path'] but has video features")
    if version != "v3.0" and "chunks_size" not in info:
        raise bad(root, "meta/info.json lacks keys ['chunks_size']")
    try:
        fps = float(info["fps"])
    except (TypeError, ValueError) as err:
        raise bad(root, f"meta/info.json fps is not a number: {info['fps']!r}") from err
    if not fps > 0:
        raise bad(root, f"meta/info.json fps must be positive, got {fps}")
    if version == "v3.0":
        episodes, episode_files = _v3_episodes(root, info, videos)
    else:
        episodes, episode_files = _v2_episodes(root, info, videos), [root / "meta/episodes.jsonl"]
    tasks, task_files = _tasks(root, version)
    episodes.sort(key=lambda e: e.index)
    repeated = sorted({a.index for a, b in itertools.pairwise(episodes) if a.index == b.index})
    if repeated:
        raise bad(root, f"episode list names episodes {repeated[:5]} more than once")
    try:
        total = int(info.get("total_frames") or sum(e.length for e in episodes))
        declared = None if info.get("total_episodes") is None else int(info["total_episodes"])
    except (TypeError, ValueError) as err:
        raise bad(root, f"meta/info.json total_frames/total_episodes not numbers ({err})") from err
    return Meta(
        root,
        version,
        fps,
        features,
        total,
        tuple(episodes),
        tasks,
        tuple(episode_files),
        (root / "meta/info.json", *episode_files, *task_files),
        declared,
    )


def metadata_sha256(meta: Meta) -> str:
    """Hash of the metadata files (info, episode list, tasks), not of the data.

    Hashing every mp4 and parquet of a large dataset would take about as long as annotating it;
    the episode list already pins each episode's length, files and (in v3) row and video spans.
    """
    digest = hashlib.sha256()
    for file in meta.files:
        digest.update(str(file.relative_to(meta.root)).encode())
        try:
            digest.update(file.read_bytes())
        except OSError as err:
            raise bad(meta.root, f"cannot read {file.relative_to(meta.root)}: {err}") from err
    return digest.hexdigest()


def _stats(meta: Meta, feature: str) -> list[tuple[Any, Any]]:
    """(min, max) per episode from v3 episode stats columns or v2.1 episodes_stats.jsonl."""
    if meta.version == "v3.0":
        pairs: list[tuple[Any, Any]] = []
        for file in meta.episode_files:
            table = read_parquet(meta.root, file, [f"stats/{feature}/min", f"stats/{feature}/max"])
            if table.num_columns == 2:
                pairs += zip(table.column(0).to_pylist(), table.column(1).to_pylist(), strict=True)
        return pairs
    if not (meta.root / "meta/episodes_stats.jsonl").is_file():
        return []
    rows = read_jsonl(meta.root, "meta/episodes_stats.jsonl")
    return [(r["stats"][feature]["min"], r["stats"][feature]["max"]) for r in rows]


def feature_range(meta: Meta, feature: str, dims: tuple[int, ...]) -> tuple[float, float] | None:
    """Dataset-wide (min, max) of one dimension from the recorded stats; None without them.

    Per-episode stats come first, then meta/stats.json; a damaged or partial stats file is the
    same as none (the caller falls back to each episode's own extremes).
    """
    if len(dims) != 1:
        return None  # a finger gap's extremes do not follow from per-finger extremes
    try:
        pairs = _stats(meta, feature)
        if not pairs and (meta.root / "meta/stats.json").is_file():
            stats = read_json(meta.root, "meta/stats.json")[feature]
            pairs = [(stats["min"], stats["max"])]
        lows = [float(np.ravel(np.asarray(lo, dtype=np.float64))[dims[0]]) for lo, _ in pairs]
        highs = [float(np.ravel(np.asarray(hi, dtype=np.float64))[dims[0]]) for _, hi in pairs]
    except (BadInputError, IndexError, *ROW_ERRORS):
        return None
    if not lows or not all(np.isfinite(lows + highs)):
        return None
    return min(lows), max(highs)
