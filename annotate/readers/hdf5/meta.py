"""File-level facts of an HDF5 demo file, from its `data` attributes: task, instruction, rate,
robot and image convention (see `layouts` for where each layout keeps them).
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Any

import h5py
import numpy as np

from annotate.demo import slugify
from annotate.errors import BadInputError
from annotate.readers.gripper import KNOWN_GAPS
from annotate.readers.hdf5.layouts import Layout

# robosuite's default control frequency, which LIBERO and robomimic files inherit.
DEFAULT_CONTROL_FREQ = 20.0
# What robosuite renders and both LIBERO and robomimic store unless a file says otherwise.
DEFAULT_IMAGE_CONVENTION = "opengl"
IMAGE_CONVENTIONS = ("opengl", "opencv")
# The warning (and inspection note) for a source without language.
NO_INSTRUCTION = "no language instruction"

_CAMEL_BOUNDARY = re.compile(r"(?<=[a-z0-9])(?=[A-Z])")
# A task id as `sim` writes them: lowercase words joined by '-', a suite prefix before a '.'.
_TASK_ID = re.compile(r"[a-z0-9]+(-[a-z0-9]+)*(\.[a-z0-9]+(-[a-z0-9]+)*)?")


@dataclass(frozen=True)
class FileInfo:
    """What a file says about all its demos, resolved once when it is opened.

    control_freq: Hz, the frame rate of demos without a `timestamps` dataset.
    robot: the first robot's model name ("" when the file does not say).
    image_convention: the file-wide convention ("opengl" = bottom row first), explicit or default.
    """

    layout: Layout
    task: str
    instruction: str
    control_freq: float
    robot: str
    image_convention: str

    @property
    def gripper_range(self) -> tuple[float, float] | None:
        """(closed, open) finger gap of a known gripper (any Panda variant), else None."""
        return KNOWN_GAPS["panda"] if "panda" in self.robot.lower() else None


def attr_text(attrs: h5py.AttributeManager, name: str) -> str | None:
    """A string attribute as str (h5py gives str, bytes or a 1-element array), None if absent."""
    if name not in attrs:
        return None
    value = attrs[name]
    if isinstance(value, np.ndarray) and value.size == 1:
        value = value.reshape(-1)[0]
    if isinstance(value, bytes | np.bytes_):
        return bytes(value).decode("utf-8", errors="replace")
    return str(value)


def task_slug(name: str) -> str:
    """Task id from an environment class name: "PickPlaceCan" -> "pick-place-can"."""
    return slugify(_CAMEL_BOUNDARY.sub(" ", name))


def check_convention(convention: str, path: Path) -> str:
    """`convention` if it is one we know; a BadInputError otherwise."""
    if convention not in IMAGE_CONVENTIONS:
        raise BadInputError(
            str(path),
            f"unknown image convention {convention!r} (expected {' or '.join(IMAGE_CONVENTIONS)})",
        )
    return convention


def image_convention(dataset: h5py.Dataset, info: FileInfo, path: Path) -> str:
    """A camera dataset's own `image_convention` attribute overrides the file's."""
    own = attr_text(dataset.attrs, "image_convention")
    return check_convention(own, path) if own else info.image_convention


def _json_attr(attrs: h5py.AttributeManager, name: str, path: Path) -> dict[str, Any]:
    text = attr_text(attrs, name)
    if text is None:
        return {}
    try:
        value = json.loads(text)
    except ValueError as err:
        raise BadInputError(str(path), f"data attribute {name} is not valid JSON ({err})") from err
    if not isinstance(value, dict):
        raise BadInputError(str(path), f"data attribute {name} must be a JSON object")
    return value


def _first_robot(robots: Any) -> str:
    if isinstance(robots, list | tuple):
        robots = robots[0] if robots else ""
    return robots if isinstance(robots, str) else ""


def _instruction(*sources: dict[str, Any]) -> str:
    # robomimic has no fixed key for language; these are the ones LIBERO and derivatives use.
    for source in sources:
        for key in ("language_instruction", "env_lang", "lang"):
            value = source.get(key)
            if isinstance(value, list):
                value = " ".join(str(part) for part in value)
            if isinstance(value, str) and value.strip():
                return " ".join(value.split())
    return ""


def libero_language(bddl_file: str) -> str:
    """LIBERO's benchmark instruction for a task, from its bddl file name.

    LIBERO's benchmark takes a task's language from the file name (`grab_language_from_filename`):
    `open_the_middle_drawer_of_the_cabinet.bddl` -> "open the middle drawer of the cabinet";
    LIBERO-100 names drop their `<SCENE>_SCENE<n>_` prefix. The `(:language ...)` inside half
    the LIBERO-Goal bddl files, which `problem_info` copies, is an older wording ("open the
    middle layer of the drawer"), so the file name is what policies are evaluated with.
    """
    name = PurePosixPath(bddl_file.replace("\\", "/")).stem
    if name[:1].isupper() and "SCENE" in name:
        name = name[name.find("SCENE") + (8 if "SCENE10" in name else 7) :]
    return " ".join(name.split("_"))


def _control_freq(env_kwargs: dict[str, Any], path: Path) -> float:
    value = env_kwargs.get("control_freq", DEFAULT_CONTROL_FREQ)
    if isinstance(value, bool) or not isinstance(value, int | float) or not value > 0:
        raise BadInputError(str(path), f"control_freq must be a positive number, got {value!r}")
    return float(value)


def file_info(data: h5py.Group, layout: Layout, path: Path) -> FileInfo:
    """Task, instruction, rate, robot and image convention from the `data` attributes."""
    attrs = data.attrs
    convention = check_convention(
        attr_text(attrs, "macros_image_convention") or DEFAULT_IMAGE_CONVENTION, path
    )
    if layout.name == "robosuite-human":
        env_info = _json_attr(attrs, "env_info", path)
        env_name = attr_text(attrs, "env") or str(env_info.get("env_name") or "")
        return FileInfo(
            layout=layout,
            task=task_slug(env_name) if env_name else slugify(path.stem),
            instruction="",
            control_freq=_control_freq(env_info, path),
            robot=_first_robot(env_info.get("robots")),
            image_convention=convention,
        )
    env_args = _json_attr(attrs, "env_args", path)
    env_kwargs = env_args.get("env_kwargs")
    env_kwargs = env_kwargs if isinstance(env_kwargs, dict) else {}
    env_name = str(env_args.get("env_name") or attr_text(attrs, "env_name") or "")
    task: str | None = None
    if layout.name == "libero":
        problem = _json_attr(attrs, "problem_info", path)
        bddl = attr_text(attrs, "bddl_file_name") or str(env_args.get("bddl_file") or "")
        named = libero_language(bddl) if bddl.endswith(".bddl") else ""
        instruction = named or _instruction(problem)
        # LIBERO's problem_name is a scene class shared by many tasks, so the instruction names
        # a task better; our recorder writes its own task id as `sce_task`, kept verbatim so
        # that the evaluator finds the environment (`libero-goal.turn-on-the-stove`).
        own = attr_text(attrs, "sce_task")
        names = (instruction, str(problem.get("problem_name") or ""))
        if own and _TASK_ID.fullmatch(own):
            task = own
        else:
            task = next((slugify(name) for name in (own, *names) if name), None)
    else:
        instruction = _instruction(env_args, env_kwargs)
    if task is None:
        task = task_slug(env_name) if env_name else slugify(instruction or path.stem)
    return FileInfo(
        layout=layout,
        task=task,
        instruction=instruction,
        control_freq=_control_freq(env_kwargs, path),
        robot=_first_robot(env_kwargs.get("robots")),
        image_convention=convention,
    )
