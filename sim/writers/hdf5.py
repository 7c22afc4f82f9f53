"""LIBERO-layout HDF5 writer: one demo per file, as LIBERO's and robomimic's loaders expect."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np

from sim.episode import RecordedEpisode
from sim.observation import OBJECT_STATE_NAMES
from sim.writers.atomic import atomic_output
from sim.writers.options import WriterOptions
from sim.writers.validate import check_episode

DOMAIN_NAME = "sce-sim"
# robomimic's EnvType.ROBOSUITE_TYPE: tells LIBERO/robomimic to rebuild a robosuite env.
ROBOSUITE_ENV_TYPE = 1
IMAGE_CONVENTION = "opengl"

_LIBRARY_ERRORS: tuple[type[BaseException], ...] = (OSError, ValueError, TypeError, RuntimeError)


def quat_to_axis_angle(quat_xyzw: np.ndarray) -> np.ndarray:
    """(N, 4) xyzw quaternions -> (N, 3) axis-angle, as robosuite's `quat2axisangle`.

    Matches LIBERO's `ee_ori` exactly, including its choice of angle in [0, 2π] (no sign
    canonicalization) and zeros for the identity rotation.
    """
    quat = np.asarray(quat_xyzw, dtype=np.float64)
    w = np.clip(quat[:, 3], -1.0, 1.0)
    den = np.sqrt(1.0 - w * w)
    angle = 2.0 * np.arccos(w)
    scale = np.divide(angle, den, out=np.zeros_like(den), where=den > 0.0)
    return quat[:, :3] * scale[:, None]


def _opengl(frames: np.ndarray) -> np.ndarray:
    """Back to bottom-row-first, the raw robosuite/LIBERO image convention."""
    return np.ascontiguousarray(frames[:, ::-1])


def write_hdf5(episode: RecordedEpisode, path: str | Path, options: WriterOptions) -> None:
    """Write `episode` as `data/demo_0` of a LIBERO-style HDF5 file at `path` (atomically).

    `options` only matters to the ROS formats: LIBERO stores every frame, uncompressed pixels.
    """
    del options
    check_episode(episode)
    with (
        atomic_output(Path(path), library_errors=_LIBRARY_ERRORS) as tmp,
        h5py.File(tmp, "w") as file,
    ):
        data = file.create_group("data")
        data.attrs["problem_info"] = json.dumps(
            {
                "problem_name": episode.task,
                "domain_name": DOMAIN_NAME,
                "language_instruction": episode.instruction,
            }
        )
        data.attrs["env_args"] = json.dumps(
            {
                "type": ROBOSUITE_ENV_TYPE,
                "env_name": episode.env_name,
                "env_kwargs": episode.env_kwargs,
            }
        )
        data.attrs["num_demos"] = 1
        data.attrs["total"] = episode.length
        data.attrs["macros_image_convention"] = IMAGE_CONVENTION
        data.attrs["sce_task"] = episode.task
        data.attrs["sce_seed"] = episode.seed

        write_demo_group(data, "demo_0", episode)


def write_demo_group(data: h5py.Group, key: str, episode: RecordedEpisode) -> h5py.Group:
    """Write `episode` as the LIBERO demo group `data/<key>` and return the group.

    Datasets: actions, states, rewards, dones; obs/{<camera>_rgb (bottom row first, as LIBERO
    stores them), ee_pos, ee_ori (axis-angle), ee_states, gripper_states, joint_states}. Attrs:
    num_samples, model_file, init_state. `rewards` and `dones` keep the episode's dtypes. An
    episode recorded with the object state also gets obs/object (attr `names`, JSON).
    """
    length = episode.length
    axis_angle = quat_to_axis_angle(episode.eef_quat)
    demo = data.create_group(key)
    demo.attrs["num_samples"] = length
    demo.attrs["model_file"] = episode.model_xml
    demo.attrs["init_state"] = np.asarray(episode.states[0], dtype=np.float64)
    demo.create_dataset("actions", data=np.asarray(episode.actions, dtype=np.float64))
    demo.create_dataset("states", data=np.asarray(episode.states, dtype=np.float64))
    demo.create_dataset("rewards", data=np.asarray(episode.rewards))
    demo.create_dataset("dones", data=np.asarray(episode.dones, dtype=np.uint8))

    obs = demo.create_group("obs")
    for camera, frames in episode.images.items():
        images = obs.create_dataset(
            f"{camera}_rgb",
            data=_opengl(frames),
            # One chunk per frame keeps random frame access cheap; gzip (not lzf) so that
            # non-h5py HDF5 tools can read the file too.
            chunks=(1, *frames.shape[1:]),
            compression="gzip",
            compression_opts=4,
        )
        images.attrs["image_convention"] = IMAGE_CONVENTION
        images.attrs["row_order"] = "bottom_first"
    obs.create_dataset("ee_pos", data=np.asarray(episode.eef_pos, dtype=np.float64))
    obs.create_dataset("ee_ori", data=axis_angle)
    obs.create_dataset("ee_states", data=np.concatenate([episode.eef_pos, axis_angle], axis=1))
    obs.create_dataset(
        "gripper_states", data=np.asarray(episode.gripper_qpos, dtype=np.float64)
    )
    obs.create_dataset("joint_states", data=np.asarray(episode.joints, dtype=np.float64))
    if episode.objects is not None:
        # robomimic's key for the object observation; the names say what each column is.
        objects = obs.create_dataset("object", data=np.asarray(episode.objects, np.float64))
        objects.attrs["names"] = json.dumps(list(OBJECT_STATE_NAMES))
    return demo
