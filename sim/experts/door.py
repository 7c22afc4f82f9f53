"""Door: grasp the handle bar from the front and pull the door open along its arc.

A top-down grasp cannot reach the bar: the hand is ~21 cm long along the finger axis and the
bar stands only ~7 cm off the panel. So the gripper turns to point horizontally into the door,
fingers closing vertically on the bar, and moves straight in onto it.
"""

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
)
from sim.observation import Observation

STANDOFF = 0.08  # m in front of the bar (toward the robot) where the straight-in move starts
GRASP_STEPS = 10  # control steps to close the fingers on the bar
APPROACH_SPEED = 0.4  # action units (2 cm/step) for the move in front of the bar
TURN_GAIN = 3.0  # orient() gain while turning; high, so the turn rate stays at TURN_MAX...
TURN_MAX = 0.4  # action units (0.2 rad/step) ...until the gripper is nearly aligned
PULL_LEAD = 0.12  # rad ahead of the current door angle that the pull servoes to
REACHED = 0.01  # m; position error that ends a motion phase...
ALIGNED = 0.05  # rad; ...with the gripper turned to within this of its goal...
SETTLED = 0.003  # m per step; ...and the arm (nearly) stopped, so phases end in a stop
UP = np.array([0.0, 0.0, 1.0])


class DoorExpert(ScriptedExpert):
    def plan(self, env: SimEnv, obs: Observation) -> None:
        raw = env.raw
        self.hinge_id = raw.sim.model.joint_name2id(raw.door.joints[0])
        # The bar's local y axis points from the bar into the door (horizontal).
        bar = raw.sim.model.geom_name2id(f"{raw.door.naming_prefix}handle")
        into = raw.sim.data.geom_xmat[bar].reshape(3, 3)[:, 1]
        self.into = into / np.linalg.norm(into)
        # Gripper frame: approach axis (z) into the door, fingers (y) closing vertically.
        self.grasp_rot = np.column_stack([np.cross(UP, self.into), UP, self.into])
        self.last_eef = obs.eef_pos.copy()

    def _hinge(self, env: SimEnv) -> tuple[np.ndarray, float]:
        """Hinge axis position (m) and door angle (rad)."""
        data = env.raw.sim.data
        return data.xanchor[self.hinge_id].copy(), float(data.qpos[env.raw.hinge_qpos_addr])

    def command(
        self, env: SimEnv, obs: Observation
    ) -> tuple[np.ndarray, float, np.ndarray | None]:
        # Switch phase first, so that this step's action already belongs to the labelled phase.
        self._advance(env, obs)
        self.last_eef = obs.eef_pos.copy()
        m, eef = self.machine, obs.eef_pos
        handle = env.object_pos("handle")
        if m.phase == "approach":
            target = handle - STANDOFF * self.into
            # A steady turn, with the move slowed to last about as long, keeps the path straight:
            # a saturated turn drags the eef off course while the move has already arrived.
            turn = np.clip(orient(obs.eef_quat, self.grasp_rot, TURN_GAIN), -TURN_MAX, TURN_MAX)
            return servo(eef, target, max_step=APPROACH_SPEED), OPEN, turn
        if m.phase == "descend":
            return servo(eef, handle), OPEN, orient(obs.eef_quat, self.grasp_rot)
        if m.phase == "grasp":
            return np.zeros(3), CLOSE, orient(obs.eef_quat, self.grasp_rot)
        # Pull: servo to where the grasp point will be a little further along the arc, turning
        # the gripper with the door so the grip does not twist.
        hinge, angle = self._hinge(env)
        opened = angle - self.grasp_angle
        target = hinge + rotate_z(self.grasp_point - hinge, opened + PULL_LEAD)
        rot = rotate_z(self.grasp_rot, opened)
        return servo(eef, target), CLOSE, orient(obs.eef_quat, rot)

    def _advance(self, env: SimEnv, obs: Observation) -> None:
        m, eef = self.machine, obs.eef_pos
        handle = env.object_pos("handle")
        settled = np.linalg.norm(eef - self.last_eef) < SETTLED
        turn = matrix_to_axis_angle(self.grasp_rot @ quat_to_matrix(obs.eef_quat).T)
        aligned = np.linalg.norm(turn) < ALIGNED
        if m.phase == "approach":
            error = np.linalg.norm(handle - STANDOFF * self.into - eef)
            if error < REACHED and aligned and settled:
                m.go("descend")
        elif m.phase == "descend":
            if np.linalg.norm(handle - eef) < REACHED and settled:
                m.go("grasp")
        elif m.phase == "grasp" and m.steps >= GRASP_STEPS:
            self.grasp_point = eef.copy()
            _, self.grasp_angle = self._hinge(env)
            m.go("pull")
