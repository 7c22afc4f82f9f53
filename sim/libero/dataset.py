"""`LiberoDatasetWriter`: many demos of one LIBERO task in one HDF5 file, as LIBERO ships them.

The layout is that of the official LIBERO datasets (`libero_goal/<task>_demo.hdf5`, written by
LIBERO's `scripts/create_dataset.py`), so the files can be swapped for the human demos:

    data                      attrs: problem_info (JSON: problem_name, domain_name,
                              language_instruction), env_name, env_args (JSON: type, env_name,
                              problem_name, bddl_file, env_kwargs), bddl_file_name,
                              bddl_file_content, macros_image_convention ("opengl"),
                              num_demos, total (frames over all demos)
    data/demo_<i>             attrs: num_samples, model_file, init_state
        actions (T, 7)        OSC_POSE deltas in [-1, 1]
        states (T, S)         flattened MuJoCo states (time, qpos, qvel)
        robot_states (T, 9)   gripper_states, ee_pos, eef quaternion (xyzw)
        rewards, dones (T,)   uint8, 1 on the last (successful) step only
        obs/agentview_rgb, obs/eye_in_hand_rgb (T, H, W, 3) uint8, bottom row first
        obs/ee_pos (T, 3), ee_ori (T, 3) axis-angle, ee_states (T, 6), gripper_states (T, 2),
            joint_states (T, 7)

Our additions, which LIBERO ignores: `data` attrs `sce_task` (our task id) and `sce_settings`
(JSON, compared when a recording resumes), and `sce_init_index` (which of the task's fixed
initial states) on each demo. The file is built under a temporary name and renamed when the
last demo is in; demos are written as they come, so memory holds one episode.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from sim.episode import RecordedEpisode
from sim.errors import SimError
from sim.writers.atomic import atomic_output
from sim.writers.hdf5 import IMAGE_CONVENTION, ROBOSUITE_ENV_TYPE, write_demo_group
from sim.writers.validate import check_episode

_LIBRARY_ERRORS: tuple[type[BaseException], ...] = (OSError, ValueError, TypeError, RuntimeError)


@dataclass(frozen=True)
class LiberoFileHeader:
    """The file-level facts of one task's dataset (the `data` group's attributes).

    problem_info: libero's `get_problem_info` of the bddl; env_kwargs: what rebuilds the
    environment (bddl_file_name, cameras, control_freq, controller, ...); settings: ours.
    """

    task: str
    env_name: str
    bddl_file: str
    bddl_content: str
    problem_info: dict[str, str]
    env_kwargs: dict[str, Any]
    settings: dict[str, Any]


class LiberoDatasetWriter:
    """Appends demos to an open file; use through `libero_dataset(path, header)`."""

    def __init__(self, file: h5py.File, header: LiberoFileHeader) -> None:
        self.data = file.create_group("data")
        self.demos = 0
        self.total = 0
        attrs = self.data.attrs
        attrs["problem_info"] = json.dumps(header.problem_info)
        attrs["env_name"] = header.env_name
        attrs["env_args"] = json.dumps(
            {
                "type": ROBOSUITE_ENV_TYPE,
                "env_name": header.env_name,
                "problem_name": header.problem_info.get("problem_name", ""),
                "bddl_file": header.bddl_file,
                "env_kwargs": header.env_kwargs,
            }
        )
        attrs["bddl_file_name"] = header.bddl_file
        attrs["bddl_file_content"] = header.bddl_content
        attrs["macros_image_convention"] = IMAGE_CONVENTION
        attrs["sce_task"] = header.task
        attrs["sce_settings"] = json.dumps(header.settings, sort_keys=True)

    def add(self, episode: RecordedEpisode, init_index: int) -> str:
        """Write `episode` (from fixed initial state `init_index`) as the next demo_<i>."""
        check_episode(episode)
        # LIBERO's own files mark only the last step, as uint8.
        flags = np.zeros(episode.length, dtype=np.uint8)
        flags[-1] = 1
        key = f"demo_{self.demos}"
        group = write_demo_group(self.data, key, replace(episode, rewards=flags, dones=flags))
        group.create_dataset(
            "robot_states",
            data=np.concatenate([episode.gripper_qpos, episode.eef_pos, episode.eef_quat], axis=1),
        )
        group.attrs["sce_init_index"] = init_index
        self.demos += 1
        self.total += episode.length
        return key

    def finish(self) -> None:
        if self.demos == 0:
            raise SimError("no demo to write")
        self.data.attrs["num_demos"] = self.demos
        self.data.attrs["total"] = self.total


@contextmanager
def libero_dataset(path: Path, header: LiberoFileHeader) -> Iterator[LiberoDatasetWriter]:
    """A writer whose file appears at `path` only when the block ends without error.

    Raises SimError naming `path` if the file cannot be written or no demo was added; nothing
    is then left at `path` (an existing file there stays as it was until the rename).
    """
    with atomic_output(path, library_errors=_LIBRARY_ERRORS) as tmp, h5py.File(tmp, "w") as file:
        writer = LiberoDatasetWriter(file, header)
        yield writer
        writer.finish()


def read_settings(path: Path) -> dict[str, Any] | None:
    """The `sce_settings` a complete file was recorded with; None if it is not readable."""
    try:
        with h5py.File(path, "r") as file:
            text = file["data"].attrs["sce_settings"]
        return dict(json.loads(text))
    except (OSError, KeyError, ValueError, TypeError):
        return None
