"""The HDF5 demo layouts the hdf5 reader knows, and safe access to a file's demo groups.

All three keep demos as `data/demo_N` groups; they differ in observation keys and metadata:

- LIBERO: `data` attrs `problem_info`, `env_args` (JSON), `macros_image_convention`;
  `obs/{ee_pos, ee_ori (axis-angle), ee_states, gripper_states, joint_states, <cam>_rgb}`.
- robomimic: `data` attrs `env_args` (JSON), `mask/<filter key>` demo lists;
  `obs/{robot0_eef_pos, robot0_eef_quat (xyzw), robot0_gripper_qpos, robot0_joint_pos,
  <cam>_image}`.
- robosuite human demos: `data` attrs `env`, `env_info` (JSON); the robomimic observation keys
  without images, plus per-demo `timestamps` (simulator times).
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Literal

import h5py
import numpy as np

from annotate.errors import BadInputError

LayoutName = Literal["libero", "robomimic", "robosuite-human"]
Rotation = Literal["axis_angle", "quat_xyzw"]

TIMESTAMPS = "timestamps"
OBJECT = "obs/object"  # robomimic's object observation (T, K)
# What h5py and numpy raise on damaged or unexpected content.
LIBRARY_ERRORS: tuple[type[Exception], ...] = (
    OSError,
    KeyError,
    ValueError,
    TypeError,
    RuntimeError,
    IndexError,
)

_DEMO_KEY = re.compile(r"demo_(\d+)")


@dataclass(frozen=True)
class Field:
    """A dataset of a demo group (`path` relative to it) and the columns [start, stop) it holds."""

    path: str
    columns: tuple[int, int] | None = None


@dataclass(frozen=True)
class Layout:
    """Where each canonical role lives in a demo group; the first candidate present wins."""

    name: LayoutName
    eef_pos: tuple[Field, ...]
    eef_rot: tuple[Field, ...]
    rotation: Rotation
    gripper: tuple[Field, ...]
    joints: tuple[Field, ...]
    actions: tuple[Field, ...]
    camera_suffix: str  # obs/<camera><suffix> holds a camera's frames


LIBERO = Layout(
    name="libero",
    eef_pos=(Field("obs/ee_pos"), Field("obs/ee_states", (0, 3))),
    eef_rot=(Field("obs/ee_ori"), Field("obs/ee_states", (3, 6))),
    rotation="axis_angle",
    gripper=(Field("obs/gripper_states"),),
    joints=(Field("obs/joint_states"),),
    actions=(Field("actions"),),
    camera_suffix="_rgb",
)
ROBOMIMIC = Layout(
    name="robomimic",
    eef_pos=(Field("obs/robot0_eef_pos"),),
    eef_rot=(Field("obs/robot0_eef_quat"),),
    rotation="quat_xyzw",
    gripper=(Field("obs/robot0_gripper_qpos"),),
    joints=(Field("obs/robot0_joint_pos"),),
    actions=(Field("actions"),),
    camera_suffix="_image",
)
ROBOSUITE_HUMAN = replace(ROBOMIMIC, name="robosuite-human")

_LIBERO_OBS = {"ee_pos", "ee_ori", "ee_states", "gripper_states", "joint_states"}
_ROBOT0_OBS = {"robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos"}


_TRUNCATED = re.compile(r"truncated file: eof = (\d+),.*stored_eof = (\d+)")


def reason(err: BaseException) -> str:
    """An exception as one short line (h5py messages can span lines; KeyError adds quotes).

    HDF5's own truncation message ("eof = N, sblock->base_addr = 0, stored_eof = M") reads as
    what it means; an HDF5 file has no partial recovery, so no repair is suggested.
    """
    text = " ".join(str(err).split()).strip("'\"") or type(err).__name__
    cut = _TRUNCATED.search(text)
    if cut:
        return (
            f"the file is cut short: {cut.group(1)} of its {cut.group(2)} bytes are there "
            "(an interrupted copy or recording); HDF5 keeps no partial demos: copy or record "
            "the file again"
        )
    return text


@contextmanager
def boundary(path: Path, what: str, episode: str | None = None) -> Iterator[None]:
    """Translate library errors raised inside into `BadInputError` naming `path` (and demo)."""
    try:
        yield
    except LIBRARY_ERRORS as err:
        raise BadInputError(str(path), f"{what}: {reason(err)}", episode=episode) from err


def demo_keys(data: h5py.Group) -> list[str]:
    """The `demo_N` keys of `data` in natural order (demo_2 before demo_10)."""
    matches = (_DEMO_KEY.fullmatch(key) for key in data)
    return [m.group(0) for m in sorted((m for m in matches if m), key=lambda m: int(m.group(1)))]


def detect_layout(data: h5py.Group, first: h5py.Group | None, path: Path) -> Layout:
    """The layout of a file from its `data` attrs and its first demo's observation keys."""
    attrs = set(data.attrs)
    obs = first.get("obs") if first is not None else None
    obs_keys = set(obs) if isinstance(obs, h5py.Group) else set()
    if "problem_info" in attrs or obs_keys & _LIBERO_OBS:
        return LIBERO
    if "env_args" in attrs:
        return ROBOMIMIC
    if attrs & {"env", "env_info"} or (first is not None and TIMESTAMPS in first):
        return ROBOSUITE_HUMAN
    if obs_keys & _ROBOT0_OBS:
        return ROBOMIMIC
    raise BadInputError(
        str(path),
        "unknown HDF5 demo layout: expected LIBERO (obs/ee_pos, obs/gripper_states) or "
        "robomimic/robosuite (obs/robot0_eef_pos, obs/robot0_gripper_qpos) observations",
    )


@contextmanager
def open_demo_file(path: Path) -> Iterator[tuple[h5py.File, h5py.Group, list[str], Layout]]:
    """The open file, its `data` group, its demo keys (natural order) and its layout."""
    if not path.exists():
        raise BadInputError(str(path), "no such file")
    if path.is_dir():
        raise BadInputError(str(path), "is a folder, not an HDF5 file")
    with boundary(path, "cannot open as HDF5"):
        if path.stat().st_size == 0:
            raise BadInputError(str(path), "empty file")
        handle = h5py.File(path, "r")
    with handle:
        with boundary(path, "cannot read the demo list"):
            data = handle.get("data")
            if not isinstance(data, h5py.Group):
                raise BadInputError(str(path), "no 'data' group (not a LIBERO/robomimic file)")
            keys = demo_keys(data)
            if not keys:
                raise BadInputError(str(path), "no demo_N groups under 'data'")
            first = data[keys[0]]
            layout = detect_layout(data, first if isinstance(first, h5py.Group) else None, path)
        yield handle, data, keys, layout


def select_demos(file: h5py.File, keys: list[str], filter_key: str | None, path: Path) -> list[str]:
    """`keys` narrowed to robomimic's `mask/<filter_key>` list (still in natural order)."""
    if filter_key is None:
        return keys
    masks = file.get("mask")
    available = sorted(masks) if isinstance(masks, h5py.Group) else []
    if filter_key not in available:
        known = ", ".join(available) if available else "none (the file has no mask group)"
        raise BadInputError(str(path), f"unknown filter key {filter_key!r}; available: {known}")
    names = {
        name.decode("utf-8") if isinstance(name, bytes) else str(name)
        for name in np.atleast_1d(masks[filter_key][()])
    }
    unknown = sorted(names - set(keys))
    if unknown:
        raise BadInputError(
            str(path), f"mask/{filter_key} lists demos that are not in data: {', '.join(unknown)}"
        )
    return [key for key in keys if key in names]


def find_field(group: h5py.Group, candidates: tuple[Field, ...]) -> Field | None:
    """The first candidate whose dataset exists in `group`."""
    return next((f for f in candidates if isinstance(group.get(f.path), h5py.Dataset)), None)


def read_field(group: h5py.Group, field: Field) -> np.ndarray:
    """The field's data (only its columns, when it names a slice)."""
    dataset = group[field.path]
    if field.columns is None:
        return np.asarray(dataset[()])
    start, stop = field.columns
    if dataset.ndim != 2 or dataset.shape[1] < stop:
        raise ValueError(f"{field.path} must be (T, >= {stop}), got shape {dataset.shape}")
    return np.asarray(dataset[()])[:, start:stop]


def camera_datasets(group: h5py.Group, layout: Layout) -> dict[str, str]:
    """Camera -> dataset path in the demo group: agentview -> obs/agentview_rgb (LIBERO)."""
    obs = group.get("obs")
    if not isinstance(obs, h5py.Group):
        return {}
    suffix = layout.camera_suffix
    return {
        name[: -len(suffix)]: f"obs/{name}"
        for name in sorted(obs)
        if name.endswith(suffix) and len(name) > len(suffix) and isinstance(obs[name], h5py.Dataset)
    }


def object_columns(dataset: h5py.Dataset) -> tuple[str, ...]:
    """The column names of an `obs/object` dataset; ValueError when it is not (T, K) or its
    names do not name its columns.

    Files written by `sce-sim record --state robot+objects` name the columns (attr `names`,
    JSON); other robomimic files get `object.<i>`.
    """
    if dataset.ndim != 2:
        raise ValueError(f"{OBJECT} must be (T, K), got shape {dataset.shape}")
    columns = int(dataset.shape[1])
    names_attr = dataset.attrs.get("names")
    if names_attr is None:
        return tuple(f"object.{i}" for i in range(columns))
    names = json.loads(names_attr)
    if not isinstance(names, list) or len(names) != columns:
        raise ValueError(f"{OBJECT} attr names does not name its {columns} columns")
    return tuple(str(n) for n in names)
