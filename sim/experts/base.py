"""Building blocks of the scripted experts: a phase machine and Cartesian servoing.

An expert reads privileged object poses from the simulator and emits OSC_POSE delta actions. It
also names the phase it is in (approach, grasp, lift, ...): the recorder stores these labels as
ground truth for the segmentation tests, never as input to the annotator.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from sim.env import SimEnv
from sim.observation import Observation

OPEN = -1.0
CLOSE = 1.0

# Shared phase vocabulary, so that the same skill gets the same label in every task.
PHASES = (
    "approach",  # move above / in front of the object, gripper open
    "descend",  # move down onto the grasp pose
    "grasp",  # stop and close the gripper
    "lift",  # move up holding the object
    "carry",  # move laterally holding the object
    "lower",  # move down onto the goal holding the object
    "insert",  # lower a nut over a peg
    "release",  # stop and open the gripper
    "retreat",  # move away, gripper open
    "pull",  # pull a handle along its arc
)

# Position deltas saturate at 0.05 m per step (OSC_POSE output_max).
POS_SCALE = 0.05
ROT_SCALE = 0.5


class Expert(Protocol):
    """A scripted policy for one task."""

    def reset(self, env: SimEnv, obs: Observation, rng: np.random.Generator) -> None:
        """Start a new episode (plan from the initial object poses)."""

    def act(self, env: SimEnv, obs: Observation) -> tuple[np.ndarray, str]:
        """The next action (7,) and the name of the current phase (one of `PHASES`)."""


def servo(
    eef_pos: np.ndarray, target: np.ndarray, gain: float = 1.5, max_step: float = 1.0
) -> np.ndarray:
    """Proportional position command (3,) in action units toward `target` (m)."""
    command = gain * (np.asarray(target) - eef_pos) / POS_SCALE
    return np.clip(command, -max_step, max_step)


def quat_to_matrix(quat: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) of a unit quaternion (x, y, z, w)."""
    x, y, z, w = np.asarray(quat, dtype=np.float64) / np.linalg.norm(quat)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_axis_angle(rot: np.ndarray) -> np.ndarray:
    """Axis-angle vector (3,) (rad) of a rotation matrix."""
    cos = np.clip((np.trace(rot) - 1.0) / 2.0, -1.0, 1.0)
    angle = float(np.arccos(cos))
    if angle < 1e-6:
        return np.zeros(3)
    axis = np.array([rot[2, 1] - rot[1, 2], rot[0, 2] - rot[2, 0], rot[1, 0] - rot[0, 1]])
    norm = np.linalg.norm(axis)
    if norm < 1e-9:  # angle near pi: take the axis from the symmetric part
        sym = (rot + np.eye(3)) / 2.0
        axis = sym[:, int(np.argmax(np.diag(sym)))]
        norm = np.linalg.norm(axis)
    return axis / norm * angle


def rotate_z(rot: np.ndarray, yaw: float) -> np.ndarray:
    """`rot` turned by `yaw` (rad) about the world z axis."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ rot


def orient(eef_quat: np.ndarray, target_rot: np.ndarray, gain: float = 1.0) -> np.ndarray:
    """Rotation command (3,) in action units that turns the end effector toward `target_rot`."""
    error = matrix_to_axis_angle(target_rot @ quat_to_matrix(eef_quat).T)
    return np.clip(gain * error / ROT_SCALE, -1.0, 1.0)


def yaw_of(quat: np.ndarray) -> float:
    """Heading (rad) of a body's x axis in the world xy plane."""
    rot = quat_to_matrix(quat)
    return float(np.arctan2(rot[1, 0], rot[0, 0]))


@dataclass
class PhaseMachine:
    """The current phase and how many steps it has lasted."""

    phase: str = "approach"
    steps: int = 0

    def go(self, phase: str) -> None:
        assert phase in PHASES, phase
        self.phase = phase
        self.steps = 0

    def tick(self) -> None:
        self.steps += 1


class ScriptedExpert:
    """Base for the experts: holds the start orientation, adds seeded action noise.

    Subclasses implement `plan` (called once per episode) and `command`, which returns the
    position command (3,), the gripper command and optionally a rotation command for the
    current phase; `act` adds the noise and assembles the action.
    """

    # Noise on the position command (action units, so 0.1 ~ 5 mm per step): demos differ, and a
    # policy sees small recoveries, but an expert never fails because of it.
    noise_std = 0.1

    def reset(self, env: SimEnv, obs: Observation, rng: np.random.Generator) -> None:
        self.rng = rng
        self.machine = PhaseMachine()
        self.start_rot = quat_to_matrix(obs.eef_quat)
        self.plan(env, obs)

    def act(self, env: SimEnv, obs: Observation) -> tuple[np.ndarray, str]:
        position, gripper, rotation = self.command(env, obs)
        if rotation is None:
            rotation = orient(obs.eef_quat, self.start_rot)
        noise = self.rng.normal(0.0, self.noise_std, size=3)
        action = np.concatenate([np.clip(position + noise, -1, 1), rotation, [gripper]])
        phase = self.machine.phase
        self.machine.tick()
        return action, phase

    def plan(self, env: SimEnv, obs: Observation) -> None:
        """Prepare an episode; the default needs nothing."""

    def command(
        self, env: SimEnv, obs: Observation
    ) -> tuple[np.ndarray, float, np.ndarray | None]:
        raise NotImplementedError
