"""Stack: grasp the red cube from above, carry it over the green cube, set it down, let go."""

from __future__ import annotations

import numpy as np

from sim.env import SimEnv
from sim.experts.base import (
    CLOSE,
    OPEN,
    ScriptedExpert,
    matrix_to_axis_angle,
    orient,
    quat_to_matrix,
    rotate_z,
    servo,
    yaw_of,
)
from sim.observation import Observation

HOVER = 0.08  # m above cubeA before descending
APPROACH_SPEED = 0.4  # action units (2 cm/step) while turning the fingers square to cubeA
TURN_GAIN = 3.0  # orient() gain while turning; high, so the turn rate stays at TURN_MAX...
TURN_MAX = 0.4  # action units (0.2 rad/step) ...until the fingers are nearly square
GRASP_STEPS = 8  # control steps to close the fingers
# Control steps to open the fingers; the episode normally ends (success) within them.
RELEASE_STEPS = 10
CARRY_CLEARANCE = 0.04  # m between cubeA's bottom and cubeB's top while carrying
CUBE_A_HALF = 0.02  # m, robosuite's fixed cube sizes
CUBE_B_HALF = 0.025
LANDED = 0.004  # m; cubeA this close to its resting height on cubeB has been set down
SINK = 0.01  # m below the resting height that lowering aims for, so the cube lands
LOWER_SPEED = 0.5  # action units; slower lowering keeps the cube from bouncing off
RETREAT_HEIGHT = 0.08  # m to rise after letting go
REACHED = 0.01  # m; position error that ends a motion phase...
SETTLED = 0.003  # m per step; ...once the arm has (nearly) stopped, so phases end in a stop
GRASP_REACHED = 0.008  # m between the eef and cubeA's centre before closing
UP = np.array([0.0, 0.0, 1.0])
QUARTER = np.pi / 2  # rad
ALIGNED = 0.05  # rad; the fingers are square to cubeA within this before descending


class StackExpert(ScriptedExpert):
    def plan(self, env: SimEnv, obs: Observation) -> None:
        self.last_eef = obs.eef_pos.copy()
        # Square the fingers to cubeA's faces (the cube looks the same every quarter turn): a
        # finger coming down on a corner of a turned cube stalls on top of it. Of the two square
        # finger axes take the one across the line to cubeB, so no finger lands on cubeB.
        yaw = yaw_of(env.object_quat("cubeA")) - yaw_of(obs.eef_quat)
        yaw = (yaw + QUARTER / 2) % QUARTER - QUARTER / 2
        to_b = env.object_pos("cubeB") - env.object_pos("cubeA")
        to_b[2] = 0.0
        turns = (yaw, yaw - np.copysign(QUARTER, yaw))
        options = [rotate_z(self.start_rot, turn) for turn in turns]
        self.grasp_rot = min(options, key=lambda rot: abs(rot[:, 1] @ to_b))

    def command(
        self, env: SimEnv, obs: Observation
    ) -> tuple[np.ndarray, float, np.ndarray | None]:
        # Switch phase first, so that this step's action already belongs to the labelled phase.
        self._advance(env, obs)
        self.last_eef = obs.eef_pos.copy()
        m, eef = self.machine, obs.eef_pos
        rotation = orient(obs.eef_quat, self.grasp_rot)
        if m.phase == "approach":
            # A steady turn, with the move slowed to last about as long, keeps the path straight:
            # a saturated turn swings the eef off course.
            rotation = np.clip(orient(obs.eef_quat, self.grasp_rot, TURN_GAIN), -TURN_MAX, TURN_MAX)
        if m.phase in ("grasp", "release"):
            return np.zeros(3), CLOSE if m.phase == "grasp" else OPEN, rotation
        gripper = CLOSE if m.phase in ("lift", "carry", "lower") else OPEN
        speed = {"approach": APPROACH_SPEED, "lower": LOWER_SPEED}.get(m.phase, 1.0)
        return servo(eef, self._target(env), max_step=speed), gripper, rotation

    def _target(self, env: SimEnv) -> np.ndarray:
        """The eef position (m) that the current motion phase servos to."""
        phase = self.machine.phase
        cube_a, cube_b = env.object_pos("cubeA"), env.object_pos("cubeB")
        if phase == "approach":
            return cube_a + HOVER * UP
        if phase == "descend":
            return cube_a
        if phase == "lift":
            return self.lift_target
        # The cube hangs at `held` from the eef, so cube goals become eef targets.
        if phase == "carry":
            return np.array([*(cube_b[:2] - self.held[:2]), self.lift_target[2]])
        if phase == "lower":
            rest_z = cube_b[2] + CUBE_B_HALF + CUBE_A_HALF - SINK
            return np.array([*(cube_b[:2] - self.held[:2]), rest_z - self.held[2]])
        return self.retreat_target

    def _advance(self, env: SimEnv, obs: Observation) -> None:
        m, eef = self.machine, obs.eef_pos
        phase = m.phase
        settled = np.linalg.norm(eef - self.last_eef) < SETTLED
        reached = settled and phase not in ("grasp", "release")
        reached = reached and np.linalg.norm(self._target(env) - eef) < REACHED
        cube_a, cube_b = env.object_pos("cubeA"), env.object_pos("cubeB")
        turn = matrix_to_axis_angle(self.grasp_rot @ quat_to_matrix(obs.eef_quat).T)
        if phase == "approach" and reached and np.linalg.norm(turn) < ALIGNED:
            m.go("descend")
        elif phase == "descend" and np.linalg.norm(cube_a - eef) < GRASP_REACHED and settled:
            m.go("grasp")
        elif phase == "grasp" and m.steps >= GRASP_STEPS:
            self.held = cube_a - eef
            carry_z = cube_b[2] + CUBE_B_HALF + CARRY_CLEARANCE + CUBE_A_HALF
            self.lift_target = np.array([*eef[:2], carry_z - self.held[2]])
            m.go("lift")
        elif phase in ("lift", "carry") and reached:
            m.go("carry" if phase == "lift" else "lower")
        elif phase == "lower" and cube_a[2] - (cube_b[2] + CUBE_B_HALF + CUBE_A_HALF) < LANDED:
            m.go("release")
        elif phase == "release" and m.steps >= RELEASE_STEPS:
            self.retreat_target = eef + RETREAT_HEIGHT * UP
            m.go("retreat")
