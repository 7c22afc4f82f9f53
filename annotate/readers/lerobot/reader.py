"""The LeRobot reader: LeRobot datasets (v2.0, v2.1, v3.0) on local disk as canonical demos.

Metadata comes from `meta`, the role mapping from `roles`. Each episode is read
on its own: only its rows, through a forward cursor over the data files that decodes a small
batch at a time, and only its video frames (`round(t * fps)`, seeking into the mp4). The package
`lerobot` is not needed.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from annotate.demo import Demo, Source, SyncReport, episode_id, slugify, validate
from annotate.errors import BadInputError
from annotate.readers.base import EpisodeShape, Inspection, ReadOptions, StreamInfo
from annotate.readers.detect import is_lerobot
from annotate.readers.gripper import GripperSpec, opening
from annotate.readers.lerobot.meta import (
    READ_ERRORS,
    Episode,
    Meta,
    bad,
    feature_range,
    load_meta,
    metadata_sha256,
    shape,
)
from annotate.readers.lerobot.roles import Mapping, resolve, rpy_to_quat
from annotate.readers.sync import clean_stamps
from annotate.readers.topic_map import load_topic_map
from annotate.readers.video import decode_images, read_frames

BATCH_ROWS = 64  # rows decoded at a time: bounds memory when rows carry embedded images
# Read column chunks through a 1 MiB buffer instead of pre-buffering whole row groups: a v3 data
# file (up to 100 MB) is often a single row group.
STREAM_BUFFER = 1 << 20
BOOKKEEPING = ("episode_index", "index", "task_index")  # read when present, for cross-checks


class RowCursor:
    """Rows of one episode at a time from the data files, never a whole file in memory.

    Episodes come in episode_index order and a v3 file holds consecutive episodes, so each one
    starts where the previous ended: one forward pass per file. A jump back (or another file)
    reopens the file at the row group that holds the wanted row.
    """

    def __init__(self, root: Path, columns: Sequence[str], optional: Sequence[str] = ()) -> None:
        self._root = root
        self._required = list(columns)
        self._optional = list(optional)
        self._file: str | None = None
        self._handle: pq.ParquetFile | None = None
        self._batches: Iterator[pa.RecordBatch] = iter(())
        self._pending: pa.RecordBatch | None = None  # the unread tail of the last batch
        self._position = 0  # file row of the next row the cursor hands out
        self._empty: pa.Table | None = None

    def _open(self, file: str, offset: int, key: str) -> None:
        self.close()
        path = self._root / file
        if not path.is_file():
            raise bad(self._root, f"missing data file {file}", key)
        handle = pq.ParquetFile(path, pre_buffer=False, buffer_size=STREAM_BUFFER)
        schema = handle.schema_arrow
        lacking = [c for c in self._required if c not in schema.names]
        if lacking:
            handle.close()
            raise bad(self._root, f"{file} lacks columns {lacking}", key)
        columns = self._required + [c for c in self._optional if c in schema.names]
        groups = [handle.metadata.row_group(i).num_rows for i in range(handle.num_row_groups)]
        starts = np.concatenate([[0], np.cumsum(groups, dtype=np.int64)])
        first = max(int(np.searchsorted(starts, offset, side="right")) - 1, 0)
        first = min(first, max(len(groups) - 1, 0))
        self._file, self._handle, self._pending = file, handle, None
        self._position = int(starts[first])
        self._empty = pa.schema([schema.field(c) for c in columns]).empty_table()
        if groups:
            self._batches = handle.iter_batches(
                batch_size=BATCH_ROWS,
                row_groups=range(first, len(groups)),
                columns=columns,
                use_threads=False,
            )
        else:
            self._batches = iter(())

    def take(self, file: str, offset: int, length: int, key: str) -> pa.Table:
        """Rows [offset, offset + length) of `file` (fewer if the file ends first)."""
        pieces: list[pa.RecordBatch] = []
        try:
            if file != self._file or offset < self._position:
                self._open(file, offset, key)
            end = offset + length
            while self._position < end:
                batch = self._pending if self._pending is not None else next(self._batches, None)
                self._pending = None
                if batch is None:
                    break
                start = self._position
                low, high = max(offset - start, 0), min(end - start, batch.num_rows)
                if high > low:
                    pieces.append(batch.slice(low, high - low))
                if start + batch.num_rows > end:
                    self._pending, self._position = batch.slice(end - start), end
                else:
                    self._position = start + batch.num_rows
        except READ_ERRORS as err:
            self.close()
            raise bad(self._root, f"cannot read {file}: {err}", key) from err
        assert self._empty is not None  # set by _open, which the first take always runs
        return pa.Table.from_batches(pieces) if pieces else self._empty

    def close(self) -> None:
        if self._handle is not None:
            self._handle.close()
        self._file, self._handle, self._pending = None, None, None
        self._batches = iter(())


def _matrix(column: pa.ChunkedArray) -> np.ndarray:
    """A vector (list) or scalar column as float64 (T, D); ValueError names what is wrong."""
    array = column.combine_chunks()
    if array.null_count:
        raise ValueError("has empty (null) rows")
    rows = len(array)
    if (
        pa.types.is_list(array.type)
        or pa.types.is_large_list(array.type)
        or (pa.types.is_fixed_size_list(array.type))
    ):
        lengths = pc.list_value_length(array).to_numpy(zero_copy_only=False)
        if rows and (lengths != lengths[0]).any():
            raise ValueError("rows hold vectors of different lengths")
        values, size = array.flatten(), int(lengths[0]) if rows else 0
        if pa.types.is_nested(values.type):
            raise ValueError(f"nested {array.type} is not a flat vector")
    else:
        values, size = array, 1
    return np.asarray(values.to_numpy(zero_copy_only=False), dtype=np.float64).reshape(rows, size)


def _blobs(root: Path, column: pa.ChunkedArray) -> list[bytes]:
    """Encoded images of an `image` feature: struct {bytes, path}; path relative to the root."""
    array = column.combine_chunks()
    if not pa.types.is_struct(array.type):
        return [b or b"" for b in array.to_pylist()]
    names = [array.type.field(i).name for i in range(array.type.num_fields)]
    data = pc.struct_field(array, "bytes").to_pylist() if "bytes" in names else [None] * len(array)
    paths = pc.struct_field(array, "path").to_pylist() if "path" in names else [None] * len(array)
    blobs = []
    for blob, path in zip(data, paths, strict=True):
        if not blob and path:
            blob = (root / path).read_bytes()  # OSError: translated by the caller
        blobs.append(blob or b"")
    return blobs


class LeRobotReader:
    """LeRobot datasets: a folder with meta/info.json (see the module docstring)."""

    name = "lerobot"

    def probe(self, path: Path) -> bool:
        return is_lerobot(Path(path))

    def episodes(self, path: Path, options: ReadOptions) -> Iterator[Demo]:
        """One validated `Demo` per episode in episode_index order; raises `BadInputError`."""
        root = Path(path)
        topic_map = load_topic_map(options.topic_map)
        meta = load_meta(root)
        mapping = resolve(meta, topic_map)
        if mapping.missing():
            raise bad(
                root,
                f"cannot find {', '.join(mapping.missing())} in the features "
                f"({', '.join(meta.features)}); pass a topic map, e.g. eef_pose: "
                "{topic: observation.state, index: [0, 7]}, gripper: {topic: "
                "observation.state, index: [7, 8]}",
            )
        if not meta.episodes:
            raise bad(root, "the episode list is empty")
        sha = metadata_sha256(meta)
        spec = mapping.gripper_spec or GripperSpec(mode="width")
        gripper = mapping.gripper
        data_range = None
        if gripper is not None and spec.range is None and spec.mode != "command":
            data_range = feature_range(meta, gripper.feature, gripper.dims)
        columns = ["timestamp", *sorted({s.feature for s in mapping.slots().values()})]
        columns += [f for _, f in mapping.cameras if meta.features[f].get("dtype") == "image"]
        if mapping.instruction_feature:
            columns.append(mapping.instruction_feature)
        cursor = RowCursor(root, list(dict.fromkeys(columns)), BOOKKEEPING)
        try:
            for episode in meta.episodes:
                yield self._demo(meta, mapping, episode, cursor, sha, data_range)
        finally:
            cursor.close()

    def _demo(
        self,
        meta: Meta,
        mapping: Mapping,
        episode: Episode,
        cursor: RowCursor,
        sha: str,
        data_range: tuple[float, float] | None,
    ) -> Demo:
        root, key = meta.root, episode.key

        def fail(reason: str) -> BadInputError:
            return bad(root, reason, key)

        if episode.length <= 0:
            raise fail("zero-length episode (the episode list says it has no frames)")
        table = cursor.take(episode.data_file, episode.row_offset, episode.length, key)
        stop = episode.row_offset + episode.length
        where = f"{episode.data_file} rows {episode.row_offset}..{stop}"
        if table.num_rows != episode.length:
            raise fail(
                f"{where}: found {table.num_rows} rows, the episode list says "
                f"{episode.length} (truncated or mismatched data file)"
            )
        if "episode_index" in table.column_names:
            owners = np.unique(table.column("episode_index").to_numpy(zero_copy_only=False))
            if owners.tolist() != [episode.index]:
                raise fail(
                    f"{where} belong to episodes {owners.tolist()[:5]}: the episode list "
                    "and the data file disagree"
                )
        if episode.first_index is not None and "index" in table.column_names:
            first = table.column("index")[0].as_py()
            if first != episode.first_index:
                raise fail(
                    f"{where} start at index {first}, the episode list says {episode.first_index}"
                )
        try:
            times = _matrix(table.column("timestamp"))[:, 0]
        except ValueError as err:
            raise fail(f"timestamp {err}") from err
        if not np.all(np.isfinite(times)):
            raise fail("timestamps hold NaN or infinite values")
        # Rows in stamp order, a repeated stamp keeping its last row, with a warning each, as
        # the ROS readers treat their streams; video frames follow the stamps.
        order, stamp_warnings = clean_stamps("timestamp", times)
        if stamp_warnings:
            table, times = table.take(pa.array(order)), times[order]
        values: dict[str, np.ndarray] = {}
        for role, slot in mapping.slots().items():
            if slot.feature not in values:
                try:
                    values[slot.feature] = _matrix(table.column(slot.feature))
                except ValueError as err:
                    raise fail(f"{slot.feature} {err}") from err
            matrix = values[slot.feature]
            if matrix.shape[1] <= max(slot.dims):
                raise fail(
                    f"{slot.feature} rows hold {matrix.shape[1]} values, {role} needs "
                    f"{slot.label()} (meta/info.json shape is wrong)"
                )
            part = matrix[:, list(slot.dims)]
            if not np.all(np.isfinite(part)):
                row = int(np.nonzero(~np.isfinite(part))[0][0])
                raise fail(f"{slot.feature} holds NaN or infinite values (first at frame {row})")

        def take(slot_role: str) -> np.ndarray:
            slot = mapping.slots()[slot_role]
            return values[slot.feature][:, list(slot.dims)]

        rotation = take("eef_rot")
        quat = rotation if rotation.shape[1] == 4 else rpy_to_quat(rotation)
        spec = mapping.gripper_spec or GripperSpec(mode="width")
        grip = take("gripper")
        gripper = opening(grip if spec.mode == "fingers" else grip[:, 0], spec, data_range)
        instruction, warnings = self._instruction(meta, mapping, episode, table)
        demo = Demo(
            episode_id=episode_id(sha, key),
            task=mapping.task or slugify(instruction),
            instruction=instruction,
            timestamps=times - times[0],
            images=self._images(meta, mapping, episode, table, times),
            eef_pos=take("eef_pos").astype(np.float32),
            eef_quat=quat.astype(np.float32),
            gripper=gripper,
            joints=take("joints").astype(np.float32) if mapping.joints is not None else None,
            actions=take("action").astype(np.float32),
            source=Source(path=str(root), format=self.name, sha256=sha, key=key),
            sync=SyncReport(
                reference="timestamp", kept=len(times), warnings=(*stamp_warnings, *warnings)
            ),
        )
        return validate(demo)

    def _instruction(
        self, meta: Meta, mapping: Mapping, episode: Episode, table: pa.Table
    ) -> tuple[str, tuple[str, ...]]:
        warnings: list[str] = []
        if mapping.instruction is not None:
            text = mapping.instruction
        elif mapping.instruction_feature is not None:
            text = str(table.column(mapping.instruction_feature)[0].as_py() or "")
        elif episode.tasks:
            text = episode.tasks[0]
            if len(episode.tasks) > 1:
                warnings.append(f"episode lists {len(episode.tasks)} tasks; the first is used")
        elif "task_index" in table.column_names and meta.tasks:
            text = meta.tasks.get(int(table.column("task_index")[0].as_py()), "")
        else:
            text = ""
        if not text:
            warnings.append("no task string for this episode: the instruction is empty")
        return text, tuple(warnings)

    def _images(
        self, meta: Meta, mapping: Mapping, episode: Episode, table: pa.Table, times: np.ndarray
    ) -> dict[str, np.ndarray]:
        root, key = meta.root, episode.key
        images: dict[str, np.ndarray] = {}
        for camera, feature in mapping.cameras:
            spec = meta.features[feature]
            try:
                if spec.get("dtype") == "image":
                    images[camera] = decode_images(_blobs(root, table.column(feature)), feature)
                    continue
                file, start, end = episode.videos[feature]
                fps = float((spec.get("info") or {}).get("video.fps") or meta.fps)
                frames = np.rint((start + times) * fps).astype(np.int64)
                if end is not None and frames[-1] >= round(end * fps):
                    span = round(end * fps) - round(start * fps)
                    raise bad(
                        root,
                        f"{file}: the episode's video span holds {span} frames for "
                        f"{len(times)} rows (fewer video frames than rows)",
                        key,
                    )
                try:
                    images[camera] = read_frames(root / file, frames.tolist())
                except BadInputError as err:
                    raise bad(root, f"{file}: {err.reason}", key) from err
            except BadInputError as err:
                if err.episode is None:  # from decode_images: name the dataset and episode
                    raise bad(root, f"{err.path}: {err.reason}", key) from err
                raise
            except READ_ERRORS as err:
                raise bad(root, f"{feature}: cannot read images ({err})", key) from err
        return images

    def shapes(self, path: Path, options: ReadOptions) -> tuple[EpisodeShape, ...]:
        """One shape for every episode, from meta/info.json's features and the role mapping."""
        root = Path(path)
        meta = load_meta(root)
        mapping = resolve(meta, load_topic_map(options.topic_map))
        if mapping.missing() or mapping.action is None:
            raise bad(root, f"cannot find {', '.join(mapping.missing())} in the features")
        joints = mapping.joints
        return (
            EpisodeShape(
                cameras=tuple(sorted(camera for camera, _ in mapping.cameras)),
                joints=0 if joints is None else len(joints.dims),
                action_dim=len(mapping.action.dims),
            ),
        )

    def inspect(self, path: Path, options: ReadOptions) -> Inspection:
        """Features as streams (count = total frames, rate = fps), roles, missing roles."""
        root = Path(path)
        meta = load_meta(root)
        mapping = resolve(meta, load_topic_map(options.topic_map))
        roles = mapping.roles()
        duration = meta.total_frames / meta.fps
        streams = tuple(
            StreamInfo(
                topic=name,
                type=f"{spec.get('dtype')}{list(shape(spec))}",
                count=meta.total_frames,
                rate_hz=meta.fps,
                start=0.0,
                end=duration,
                role=roles.get(name),
            )
            for name, spec in meta.features.items()
        )
        notes = [
            f"LeRobot codebase_version {meta.version}",
            f"{len(meta.episodes)} episodes, {meta.total_frames} frames at {meta.fps:g} Hz",
        ]
        if meta.declared_episodes is not None and meta.declared_episodes != len(meta.episodes):
            notes.append(
                f"meta/info.json total_episodes is {meta.declared_episodes} but the "
                f"episode list has {len(meta.episodes)}"
            )
        notes += [f"{role} <- {slot.label()}" for role, slot in mapping.slots().items()]
        if mapping.eef_rot is not None and len(mapping.eef_rot.dims) == 3:
            notes.append("eef_rot is roll/pitch/yaw, converted to a quaternion (xyzw)")
        for camera, feature in mapping.cameras:
            notes.append(f"camera {camera} <- {feature} ({meta.features[feature].get('dtype')})")
        if mapping.gripper is not None and mapping.gripper_spec is not None:
            spec = mapping.gripper_spec
            found = spec.range or feature_range(meta, mapping.gripper.feature, mapping.gripper.dims)
            span = "per episode" if found is None else f"[{found[0]:g}, {found[1]:g}]"
            if spec.mode == "command":
                span = f"closed {spec.closed_value:g}, open {spec.open_value:g}"
            notes.append(f"gripper mode {spec.mode}, range {span}")
        if mapping.missing():
            notes.append("missing roles: pass a topic map naming the feature and index slice")
        return Inspection(
            path=str(root),
            format=self.name,
            episodes=len(meta.episodes),
            streams=streams,
            missing=mapping.missing(),
            notes=tuple(notes),
        )
