"""PickPlace: grasp the object from above in bin 1, carry it over the walls, set it in its compartment."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.env import SimEnv
from sim.experts.base import CLOSE, OPEN, ScriptedExpert, orient, rotate_z, servo, yaw_of
from sim.observation import Observation


@dataclass(frozen=True)
class Grasp:
    """How to take one object: where the grip site goes and which yaws grip it the same."""

    z_offset: float  # m, grip site above the object's body origin
    yaw_period: float  # rad, yaw symmetry of the grip (0: round, any yaw works)
    yaw_offset: float = 0.0  # rad, gripper yaw relative to the object's x axis


# The Panda fingers close along the hand's y axis and reach only 3 cm below the palm, so every
# object is gripped just under its top, with the palm clear of it. Bread and cereal are gripped
# across their thin body-y side, the milk carton across the vertical ends of its gable roof; the
# can is round and needs no turn.
GRASPS = {
    "Can": Grasp(0.02, 0.0),
    "Milk": Grasp(0.06, np.pi),
    "Bread": Grasp(0.005, np.pi),
    "Cereal": Grasp(0.055, np.pi),
}

HOVER = 0.08  # m above the grasp point before descending
FLOOR = 0.02  # m, bin floor above the bin origin
WALL = 0.10  # m, bin wall top above the bin origin
CLEARANCE = 0.03  # m, object bottom above the walls while carried
DROP = 0.01  # m above the grasp height (floors are level) at which the object is let go
RETREAT = 0.10  # m up after release
GRASP_STEPS = 8  # control steps to close the fingers
RELEASE_STEPS = 6  # control steps to open them
REACHED = 0.012  # m, a waypoint counts as reached within this distance
SETTLED = 0.008  # m, tighter for the grasp pose, where a miss costs the grip


def _wrap(angle: float, period: float) -> float:
    """`angle` (rad) brought into [-period / 2, period / 2)."""
    return (angle + period / 2) % period - period / 2


class PickPlaceExpert(ScriptedExpert):
    def __init__(self, object_name: str) -> None:
        self.name = object_name
        self.grasp = GRASPS[object_name]

    def plan(self, env: SimEnv, obs: Observation) -> None:
        g = self.grasp
        turn = 0.0
        if g.yaw_period:
            heading = yaw_of(env.object_quat(self.name)) + g.yaw_offset
            turn = _wrap(heading - yaw_of(obs.eef_quat), g.yaw_period)
        self.rot = rotate_z(self.start_rot, turn)
        raw = env.raw
        self.goal_xy = np.asarray(raw.target_bin_placements[raw.object_id][:2], dtype=np.float64)

    def command(
        self, env: SimEnv, obs: Observation
    ) -> tuple[np.ndarray, float, np.ndarray | None]:
        m = self.machine
        eef = obs.eef_pos
        rot = orient(obs.eef_quat, self.rot)
        grasp_point = env.object_pos(self.name) + [0.0, 0.0, self.grasp.z_offset]
        if m.phase == "approach":
            target = grasp_point + [0.0, 0.0, HOVER]
            if np.linalg.norm(target - eef) < REACHED and np.linalg.norm(rot) < 0.1:
                m.go("descend")
            return servo(eef, target), OPEN, rot
        if m.phase == "descend":
            if np.linalg.norm(grasp_point - eef) < SETTLED:
                m.go("grasp")
            return servo(eef, grasp_point), OPEN, rot
        if m.phase == "grasp":
            if m.steps >= GRASP_STEPS:
                m.go("lift")
                self.grasp_z = float(eef[2])
                # The object stands on the floor now, so its bottom hangs this far below the grip.
                depth = self.grasp_z - (env.raw.bin1_pos[2] + FLOOR)
                self.carry_z = env.raw.bin2_pos[2] + WALL + CLEARANCE + depth
                self.waypoint = np.array([eef[0], eef[1], self.carry_z])
            return np.zeros(3), CLOSE, rot
        if m.phase in ("lift", "carry", "lower"):
            if np.linalg.norm(self.waypoint - eef) < REACHED:
                if m.phase == "lift":
                    m.go("carry")
                    self.waypoint = np.array([*self.goal_xy, self.carry_z])
                elif m.phase == "carry":
                    m.go("lower")
                    self.waypoint = np.array([*self.goal_xy, self.grasp_z + DROP])
                else:
                    m.go("release")
            return servo(eef, self.waypoint), CLOSE, rot
        if m.phase == "release":
            if m.steps >= RELEASE_STEPS:
                m.go("retreat")
                self.waypoint = eef + [0.0, 0.0, RETREAT]
            return np.zeros(3), OPEN, rot
        return servo(eef, self.waypoint), OPEN, rot
