"""`inspect` for HDF5 demo files: datasets, roles, frame counts and rates from metadata.

Only shapes, dtypes and attributes are read, plus the first and last entry of each `timestamps`
dataset for the rate; pixels and states stay on disk.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from annotate.readers.base import EpisodeShape, Inspection, ReadOptions, StreamInfo
from annotate.readers.hdf5.layouts import (
    OBJECT,
    TIMESTAMPS,
    Field,
    Layout,
    boundary,
    camera_datasets,
    find_field,
    object_columns,
    open_demo_file,
    select_demos,
)
from annotate.readers.hdf5.meta import NO_INSTRUCTION, FileInfo, file_info, image_convention

# The roles a demo cannot do without (names as in the topic map's REQUIRED_ROLES).
REQUIRED = ("eef_pose", "gripper", "action")


@dataclass(frozen=True)
class DatasetSummary:
    """One dataset path over all inspected demos: dtype, per-frame shape (None = varies), rows."""

    dtype: str
    tail: tuple[int | None, ...]
    count: int

    def merged(self, dataset: h5py.Dataset) -> DatasetSummary:
        shape = tuple(dataset.shape[1:])
        tail = (
            tuple(a if a == b else None for a, b in zip(self.tail, shape, strict=True))
            if len(shape) == len(self.tail)
            else ()
        )
        dtype = self.dtype if self.dtype == dataset.dtype.name else "mixed"
        return DatasetSummary(dtype, tail, self.count + _rows(dataset))

    @property
    def type(self) -> str:
        dims = ["T", *("*" if d is None else str(d) for d in self.tail)]
        return f"{self.dtype}[{','.join(dims)}]"


def _rows(dataset: h5py.Dataset) -> int:
    return int(dataset.shape[0]) if dataset.shape else 1


def summary(dataset: h5py.Dataset) -> DatasetSummary:
    """The summary of one demo's dataset."""
    return DatasetSummary(dataset.dtype.name, tuple(dataset.shape[1:]), _rows(dataset))


def _datasets(group: h5py.Group) -> dict[str, h5py.Dataset]:
    found: dict[str, h5py.Dataset] = {}

    def visit(name: str, item: object) -> None:
        if isinstance(item, h5py.Dataset):
            found[name] = item

    group.visititems(visit)
    return found


def _role_fields(group: h5py.Group, layout: Layout) -> dict[str, Field | None]:
    """role -> the field that plays it in this demo (None when absent)."""
    fields: dict[str, Field | None] = {
        "eef_pos": find_field(group, layout.eef_pos),
        "eef_quat": find_field(group, layout.eef_rot),
        "gripper": find_field(group, layout.gripper),
        "joints": find_field(group, layout.joints),
        "action": find_field(group, layout.actions),
    }
    for camera, name in camera_datasets(group, layout).items():
        fields[f"camera:{camera}"] = Field(name)
    if TIMESTAMPS in group:
        fields["timestamps"] = Field(TIMESTAMPS)
    return fields


def _absent(fields: dict[str, Field | None]) -> list[str]:
    absent = []
    if fields["eef_pos"] is None or fields["eef_quat"] is None:
        absent.append("eef_pose")
    if fields["gripper"] is None:
        absent.append("gripper")
    if fields["action"] is None:
        absent.append("action")
    return absent


def _notes(info: FileInfo, flipped: bool, cameras: bool, timed: bool) -> list[str]:
    notes = [f"layout: {info.layout.name}"]
    if not info.instruction:
        notes.append(NO_INSTRUCTION)
    if not cameras:
        notes.append("no camera images")
    if flipped:
        notes.append("images flipped from OpenGL convention (stored bottom row first)")
    if info.layout.rotation == "axis_angle":
        notes.append("orientation: axis-angle converted to quaternion xyzw")
    if info.gripper_range:
        closed, opened = info.gripper_range
        notes.append(f"gripper: {info.robot} finger gap {closed:g}..{opened:g} m -> opening")
    else:
        notes.append("gripper: finger gap range observed over all demos of the file")
    if timed:
        notes.append("timestamps: recorded times, from the first frame")
    else:
        notes.append(f"timestamps: frame / {info.control_freq:g} Hz control frequency")
    return notes


def inspect_file(path: Path, options: ReadOptions, fmt: str) -> Inspection:
    """The `Inspection` of one HDF5 demo file (the demos `options.filter_key` selects)."""
    with open_demo_file(path) as (handle, data, keys, layout), boundary(path, "cannot inspect"):
        info = file_info(data, layout, path)
        selected = select_demos(handle, keys, options.filter_key, path)
        summaries: dict[str, DatasetSummary] = {}
        roles: dict[str, set[str]] = {}
        missing: dict[str, str] = {}  # role -> first demo without it
        flipped = timed_all = bool(selected)
        intervals, duration = 0, 0.0
        for key in selected:
            group = data[key]
            if not isinstance(group, h5py.Group):
                raise ValueError(f"data/{key} is not a group")
            for name, dataset in _datasets(group).items():
                previous = summaries.get(name)
                summaries[name] = previous.merged(dataset) if previous else summary(dataset)
            fields = _role_fields(group, layout)
            for role, field in fields.items():
                if field is not None:
                    roles.setdefault(field.path, set()).add(role)
            for role in _absent(fields):
                missing.setdefault(role, key)
            cameras = camera_datasets(group, layout)
            flipped = flipped and all(
                image_convention(group[name], info, path) == "opengl" for name in cameras.values()
            )
            times = group.get(TIMESTAMPS)
            if isinstance(times, h5py.Dataset) and times.ndim == 1 and times.shape[0] > 1:
                intervals += times.shape[0] - 1
                duration += float(times[-1]) - float(times[0])
            else:
                timed_all = False
    timed = timed_all and duration > 0
    rate = intervals / duration if timed else info.control_freq
    rate = rate if rate > 0 else 1.0
    streams = [
        # Demos are separate recordings with no common clock: the span is their total duration.
        StreamInfo(name, summary.type, summary.count, rate, 0.0, summary.count / rate, role)
        for name, summary in sorted(summaries.items())
        for role in (sorted(roles[name]) if name in roles else [None])
    ]
    has_cameras = any(s.role and s.role.startswith("camera:") for s in streams)
    notes = _notes(info, flipped and has_cameras, has_cameras, timed)
    notes += [f"{role} missing from {key}" for role, key in missing.items()]
    if options.filter_key is not None:
        notes.append(f"filter key {options.filter_key}: {len(selected)} of {len(keys)} demos")
    return Inspection(
        path=str(path),
        format=fmt,
        episodes=len(selected),
        streams=tuple(streams),
        missing=tuple(role for role in REQUIRED if role in missing),
        notes=tuple(notes),
    )


def _width(group: h5py.Group, field: Field) -> int:
    """Values per frame of a field, from its dataset's shape (a 1-D dataset holds one)."""
    if field.columns is not None:
        return field.columns[1] - field.columns[0]
    return int(np.prod(group[field.path].shape[1:], dtype=np.int64))


def episode_shapes(path: Path, options: ReadOptions) -> tuple[EpisodeShape, ...]:
    """The distinct shapes of the selected demos, from dataset shapes and attributes."""
    with open_demo_file(path) as (handle, data, keys, layout), boundary(path, "cannot inspect"):
        shapes: dict[EpisodeShape, None] = {}
        for key in select_demos(handle, keys, options.filter_key, path):
            group = data[key]
            if not isinstance(group, h5py.Group):
                raise ValueError(f"data/{key} is not a group")
            fields = _role_fields(group, layout)
            joints, action = fields["joints"], fields["action"]
            if action is None:
                raise ValueError(f"data/{key} has no actions")
            objects = group.get(OBJECT)
            shape = EpisodeShape(
                cameras=tuple(sorted(camera_datasets(group, layout))),
                joints=0 if joints is None else _width(group, joints),
                action_dim=_width(group, action),
                objects=object_columns(objects) if isinstance(objects, h5py.Dataset) else None,
            )
            shapes[shape] = None
    return tuple(shapes)
