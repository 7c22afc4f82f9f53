"""The HDF5 reader: LIBERO, robomimic and robosuite human-demo files -> canonical `Demo`s.

The layout is detected from the file's structure (`layouts`); demos are read one group at a
time in natural order, so memory is bounded by one episode. Every library error is translated
into a one-line `BadInputError` naming the file and, once a demo is being read, the demo.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import TypeVar

import h5py
import numpy as np

from annotate.demo import Demo, Source, SyncReport, episode_id, file_sha256, validate
from annotate.errors import BadInputError
from annotate.readers.base import EpisodeShape, Inspection, ReadOptions
from annotate.readers.gripper import GripperSpec, finger_gap, opening
from annotate.readers.hdf5.inspection import episode_shapes, inspect_file
from annotate.readers.hdf5.layouts import (
    LIBRARY_ERRORS,
    OBJECT,
    TIMESTAMPS,
    Field,
    Layout,
    boundary,
    camera_datasets,
    find_field,
    object_columns,
    open_demo_file,
    read_field,
    select_demos,
)
from annotate.readers.hdf5.meta import NO_INSTRUCTION, FileInfo, file_info, image_convention
from annotate.readers.sync import clean_stamps
from annotate.rotation import axis_angle_to_quat

HDF5_MAGIC = b"\x89HDF\r\n\x1a\n"
# A stored quaternion further than this from unit norm is not an orientation.
_QUAT_NORM_TOLERANCE = 1e-3


def observed_gripper_range(
    data: h5py.Group, keys: list[str], layout: Layout
) -> tuple[float, float] | None:
    """(closed, open) finger gap over all demos of the file, for grippers of unknown range."""
    low, high = np.inf, -np.inf
    for key in keys:
        try:
            group = data[key]
            field = find_field(group, layout.gripper) if isinstance(group, h5py.Group) else None
            if field is None:
                continue
            gap = finger_gap(read_field(group, field))
        except LIBRARY_ERRORS:
            continue  # a damaged demo raises when it is read; the others still count
        gap = gap[np.isfinite(gap)]
        if gap.size:
            low, high = min(low, float(gap.min())), max(high, float(gap.max()))
    return (low, high) if low <= high else None


def _required(
    group: h5py.Group, candidates: tuple[Field, ...], role: str, source: Source
) -> np.ndarray:
    field = find_field(group, candidates)
    if field is None:
        looked = " or ".join(f.path for f in candidates)
        raise BadInputError(source.path, f"missing {role} dataset ({looked})", episode=source.key)
    return read_field(group, field)


def _timestamps(group: h5py.Group, frames: int, info: FileInfo) -> np.ndarray:
    """float64 (T,) seconds, any origin: recorded simulator times, or frame / rate."""
    if TIMESTAMPS not in group:
        return np.arange(frames, dtype=np.float64) / info.control_freq
    times = np.asarray(group[TIMESTAMPS][()], dtype=np.float64)
    if times.ndim != 1:
        raise ValueError(f"timestamps must be 1-D, got shape {times.shape}")
    return times


def _stamp_order(times: np.ndarray) -> tuple[np.ndarray | None, tuple[str, ...]]:
    """The frames' order by their recorded stamps, a repeated stamp keeping its last frame, as
    the ROS readers treat their streams (`annotate.readers.sync.clean_stamps`), and the
    warnings; None when the stamps already increase (or are not finite, which `validate`
    names)."""
    if not np.all(np.isfinite(times)):
        return None, ()
    order, warnings = clean_stamps(TIMESTAMPS, times)
    return (order, tuple(warnings)) if warnings else (None, ())


Rows = TypeVar("Rows", np.ndarray, np.ndarray | None)


def _take(rows: Rows, order: np.ndarray | None, count: int) -> Rows:
    """`rows` in `order`; a dataset whose row count is not the stamps' stays for `validate`."""
    if order is None or rows is None or rows.shape[0] != count:
        return rows
    return rows[order]


def _images(group: h5py.Group, info: FileInfo, path: Path) -> dict[str, np.ndarray]:
    images: dict[str, np.ndarray] = {}
    for camera, name in camera_datasets(group, info.layout).items():
        dataset = group[name]
        if dataset.ndim != 4:
            raise ValueError(f"{name} must be uint8 (T, H, W, 3), got shape {dataset.shape}")
        frames = np.asarray(dataset[()])
        if image_convention(dataset, info, path) == "opengl":
            frames = np.ascontiguousarray(frames[:, ::-1])  # bottom-row-first -> top-row-first
        images[camera] = frames
    return images


def _check_unit(quat: np.ndarray, source: Source) -> None:
    if quat.ndim != 2 or quat.shape[1] != 4:
        return  # `validate` names the wrong shape
    norm = np.linalg.norm(quat.astype(np.float64), axis=1)
    # NaN compares False here, so non-finite rows are left to `validate`'s clearer message.
    off = np.nonzero(np.abs(norm - 1.0) > _QUAT_NORM_TOLERANCE)[0]
    if off.size:
        raise BadInputError(
            source.path,
            f"end-effector quaternion is not unit length "
            f"(norm {norm[off[0]]:.4g} at frame {off[0]})",
            episode=source.key,
        )


def _objects(group: h5py.Group) -> tuple[np.ndarray | None, tuple[str, ...]]:
    """robomimic's object observation `obs/object` (T, K) and its column names, if present."""
    dataset = group.get(OBJECT)
    if not isinstance(dataset, h5py.Dataset):
        return None, ()
    names = object_columns(dataset)
    return np.asarray(dataset[()]), names


def read_demo(
    group: h5py.Group, source: Source, info: FileInfo, data_range: tuple[float, float] | None
) -> Demo:
    """One demo group as a validated `Demo`; raises library errors or `BadInputError`.

    data_range: the file-wide (closed, open) finger gap, for grippers of unknown range.
    """
    layout = info.layout
    # Values beyond float32 become inf, which `validate` reports with the frame.
    with np.errstate(over="ignore", invalid="ignore"):
        position = _required(group, layout.eef_pos, "end-effector position", source)
        eef_pos = position.astype(np.float32)
        rotation = _required(group, layout.eef_rot, "end-effector orientation", source)
        if layout.rotation == "axis_angle":
            rotation = axis_angle_to_quat(rotation)
        eef_quat = rotation.astype(np.float32)
        fingers = _required(group, layout.gripper, "gripper", source)
        spec = GripperSpec(mode="fingers", range=info.gripper_range)
        gripper = opening(fingers, spec, data_range)
        actions = _required(group, layout.actions, "actions", source).astype(np.float32)
        if actions.ndim == 1:
            actions = actions[:, None]  # one scalar action per step is (T, 1)
        joints_field = find_field(group, layout.joints)
        joints = read_field(group, joints_field).astype(np.float32) if joints_field else None
        objects, object_names = _objects(group)
        if objects is not None:
            objects = objects.astype(np.float32)
    _check_unit(eef_quat, source)
    times = _timestamps(group, int(eef_pos.shape[0]), info)
    order, stamp_warnings = _stamp_order(times)
    count = int(times.shape[0])
    images = {
        camera: _take(frames, order, count)
        for camera, frames in _images(group, info, Path(source.path)).items()
    }
    times = _take(times, order, count)
    demo = Demo(
        episode_id=episode_id(source.sha256, source.key),
        task=info.task,
        instruction=info.instruction,
        timestamps=times - times[0] if times.size else times,
        images=images,
        eef_pos=_take(eef_pos, order, count),
        eef_quat=_take(eef_quat, order, count),
        gripper=_take(gripper, order, count),
        joints=_take(joints, order, count),
        actions=_take(actions, order, count),
        source=source,
        # One clock per demo: nothing is resampled; the frames go in stamp order.
        sync=SyncReport(
            kept=int(times.shape[0]),
            warnings=(*stamp_warnings, *(() if info.instruction else (NO_INSTRUCTION,))),
        ),
        objects=_take(objects, order, count),
        object_names=object_names,
    )
    return validate(demo)


class Hdf5Reader:
    """LIBERO, robomimic and robosuite human-demo HDF5 files (`data/demo_N` groups)."""

    name = "hdf5"

    def probe(self, path: Path) -> bool:
        """True for a file that starts with the HDF5 signature."""
        try:
            with open(path, "rb") as handle:
                return handle.read(len(HDF5_MAGIC)) == HDF5_MAGIC
        except OSError:
            return False

    def episodes(self, path: Path, options: ReadOptions) -> Iterator[Demo]:
        """The selected demos in natural order, one group read at a time, validated."""
        path = Path(path)
        with open_demo_file(path) as (handle, data, keys, layout):
            with boundary(path, "cannot read the file's metadata"):
                info = file_info(data, layout, path)
                selected = select_demos(handle, keys, options.filter_key, path)
                # Over every demo, not just the selected ones, so a filter key does not change
                # the normalisation.
                data_range = (
                    None if info.gripper_range else observed_gripper_range(data, keys, layout)
                )
            with boundary(path, "cannot hash the file"):
                sha = file_sha256(path)
            for key in selected:
                source = Source(path=str(path), format=self.name, sha256=sha, key=key)
                with boundary(path, "cannot read demo", episode=key):
                    group = data[key]
                    if not isinstance(group, h5py.Group):
                        raise ValueError(f"data/{key} is not a group")
                    demo = read_demo(group, source, info, data_range)
                yield demo  # outside `boundary`: the consumer's errors are not ours to translate

    def inspect(self, path: Path, options: ReadOptions) -> Inspection:
        """Datasets, roles, frame counts and rates, from shapes and attributes (no pixel reads)."""
        return inspect_file(Path(path), options, self.name)

    def shapes(self, path: Path, options: ReadOptions) -> tuple[EpisodeShape, ...]:
        """The demos' shapes, from dataset shapes and attributes (no data read)."""
        return episode_shapes(Path(path), options)
