"""Observation conventions shared by the environments and the recorder.

A policy trained on recorded demos must see exactly the same inputs when it is evaluated, so the
camera names, image orientation and state layout are defined once, here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from contract.layout import state_names

# Canonical camera name -> robosuite camera name.
CAMERAS: dict[str, str] = {"agentview": "agentview", "eye_in_hand": "robot0_eye_in_hand"}

# The Panda's finger joints each travel 0..0.04 m, so the finger gap spans 0..0.08 m.
PANDA_MAX_FINGER_GAP = 0.08

ARM_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
FINGER_JOINTS = ("panda_finger_joint1", "panda_finger_joint2")

# Layout of `Observation.state`: the shards' state convention (`contract.layout.state_names`):
# end-effector position (m, world frame), orientation as a quaternion (x, y, z, w), gripper
# opening in [0, 1] (1 = open), then the seven arm joints (rad).
STATE_NAMES: tuple[str, ...] = state_names(len(ARM_JOINTS))

# The object state (`--state robot+objects`): world position, orientation (xyzw) and position
# relative to the end effector (object minus eef, world frame) of the task's first two objects
# in `TaskSpec.objects` order; zeros where a task has fewer objects or an object has no
# orientation (the door handle). A fixed width keeps every task of a stream in one shards
# layout; the privileged poses are what the scripted experts read. The relative position is
# redundant but is what a reach is proportional to, as in robosuite's own object-state.
OBJECT_SLOTS = 2
OBJECT_PARTS = (
    "pos.x", "pos.y", "pos.z", "quat.x", "quat.y", "quat.z", "quat.w", "rel.x", "rel.y", "rel.z"
)
OBJECT_STATE_NAMES: tuple[str, ...] = tuple(
    f"object{slot}.{part}" for slot in range(OBJECT_SLOTS) for part in OBJECT_PARTS
)
# Which observation a policy gets besides its cameras: the robot's own state, or that and the
# object state.
STATE_MODES = ("robot", "robot+objects")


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
    objects: np.ndarray | None = None  # (20,) laid out as `OBJECT_STATE_NAMES`, if observed

    @property
    def state(self) -> np.ndarray:
        """float32 (15,) laid out as `STATE_NAMES`, then the object state (20,) if observed."""
        gripper = np.array([self.gripper])
        parts: list[np.ndarray] = [self.eef_pos, self.eef_quat, gripper, self.joints]
        if self.objects is not None:
            parts.append(self.objects)
        return np.concatenate(parts).astype(np.float32)


def state_mode_of(names: tuple[str, ...]) -> str:
    """The state mode whose `Observation.state` has the layout `names` (a policy's inputs).

    Empty names (checkpoints older than them) are the robot state. A layout with object columns
    other than `OBJECT_STATE_NAMES` (a robomimic file's `obs/object`) has no simulator here.
    """
    extra = names[len(STATE_NAMES) :]
    if not extra:
        return "robot"
    if extra == OBJECT_STATE_NAMES:
        return "robot+objects"
    raise ValueError(
        f"the policy's state has columns the simulator does not observe ({extra[0]}, ...)"
    )


def object_state(raw: dict[str, np.ndarray], objects: tuple[str, ...]) -> np.ndarray:
    """float64 (20,) laid out as `OBJECT_STATE_NAMES` from robosuite's `<name>_pos/_quat`."""
    width = len(OBJECT_PARTS)
    state = np.zeros(len(OBJECT_STATE_NAMES), dtype=np.float64)
    for slot, name in enumerate(objects[:OBJECT_SLOTS]):
        start = width * slot
        state[start : start + 3] = raw[f"{name}_pos"]
        if f"{name}_quat" in raw:
            state[start + 3 : start + 7] = raw[f"{name}_quat"]
        state[start + 7 : start + 10] = state[start : start + 3] - raw["robot0_eef_pos"]
    return state


def from_robosuite(
    raw: dict[str, np.ndarray],
    cameras: tuple[str, ...],
    time: float,
    objects: np.ndarray | None = None,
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
        objects=objects,
    )
