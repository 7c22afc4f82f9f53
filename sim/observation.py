"""Observation conventions shared by the environments and the recorder.

A policy trained on recorded demos must see exactly the same inputs when it is evaluated, so the
camera names, image orientation and state layout are defined once, here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Canonical camera name -> robosuite camera name.
CAMERAS: dict[str, str] = {"agentview": "agentview", "eye_in_hand": "robot0_eye_in_hand"}

# The Panda's finger joints each travel 0..0.04 m, so the finger gap spans 0..0.08 m.
PANDA_MAX_FINGER_GAP = 0.08

ARM_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
FINGER_JOINTS = ("panda_finger_joint1", "panda_finger_joint2")

# Layout of `Observation.state`: end-effector position (m, world frame), orientation as a
# quaternion (x, y, z, w), gripper opening in [0, 1] (1 = open), then the seven arm joints (rad).
STATE_NAMES: tuple[str, ...] = (
    "eef_pos.x",
    "eef_pos.y",
    "eef_pos.z",
    "eef_quat.x",
    "eef_quat.y",
    "eef_quat.z",
    "eef_quat.w",
    "gripper",
    *(f"joint.{i}" for i in range(7)),
)


def gripper_opening(finger_qpos: np.ndarray) -> float:
    """Opening in [0, 1] (1 = fully open) from the two finger joint positions (m).

    robosuite reports the fingers with opposite signs, so the gap is their difference.
    """
    gap = float(finger_qpos[0] - finger_qpos[1])
    return float(np.clip(gap / PANDA_MAX_FINGER_GAP, 0.0, 1.0))


@dataclass(frozen=True)
class Observation:
    """One timestep as the recorder writes it and a policy sees it.

    images: canonical camera name -> uint8 (H, W, 3) RGB, top row first.
    eef_pos (3,) m; eef_quat (4,) xyzw; gripper_qpos (2,) m; joints (7,) rad; gripper in [0, 1].
    """

    images: dict[str, np.ndarray]
    eef_pos: np.ndarray
    eef_quat: np.ndarray
    gripper_qpos: np.ndarray
    joints: np.ndarray
    gripper: float
    time: float

    @property
    def state(self) -> np.ndarray:
        """float32 (15,) laid out as `STATE_NAMES`."""
        return np.concatenate(
            [self.eef_pos, self.eef_quat, [self.gripper], self.joints]
        ).astype(np.float32)


def from_robosuite(
    raw: dict[str, np.ndarray], cameras: tuple[str, ...], time: float
) -> Observation:
    """Convert a robosuite observation dict, flipping OpenGL images to top-row-first."""
    images = {cam: np.ascontiguousarray(raw[f"{CAMERAS[cam]}_image"][::-1]) for cam in cameras}
    qpos = np.asarray(raw["robot0_gripper_qpos"], dtype=np.float64)
    joints = np.arctan2(raw["robot0_joint_pos_sin"], raw["robot0_joint_pos_cos"])
    return Observation(
        images=images,
        eef_pos=np.asarray(raw["robot0_eef_pos"], dtype=np.float64),
        eef_quat=np.asarray(raw["robot0_eef_quat"], dtype=np.float64),
        gripper_qpos=qpos,
        joints=np.asarray(joints, dtype=np.float64),
        gripper=gripper_opening(qpos),
        time=time,
    )
