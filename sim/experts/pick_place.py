"""PickPlace: grasp the object from above in bin 1, carry it over the walls, set it in bin 2."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.env import SimEnv
from sim.experts.base import CLOSE, OPEN, ScriptedExpert, orient, rotate_z, servo, yaw_of
from sim.observation import Observation


@dataclass(frozen=True)
class Grasp:
    """How to take one object: where the grip site goes, which yaws grip alike, where to let go."""

    z_offset: float  # m, grip site above the object's body origin
    yaw_period: float  # rad, yaw symmetry of the grip (0: round, any yaw works)
    drop: float  # m, grip site above its grasp height when the fingers open


# The Panda fingers close along the hand's y axis and reach only 3 cm below the palm, so every
# object is gripped just under its top, with the palm clear of it. Cereal is gripped across its
# thin body-y side, the milk carton across the vertical ends of its gable roof; the bread fits
# the fingers either way and the can is round. Milk and cereal are held more than 4.2 cm above
# their centre, which robosuite's check already counts as let go: set down, they would succeed
# still in the hand, so they are let go a little higher. The bread is let go high enough that
# the palm stays above the compartment walls.
GRASPS = {
    "Can": Grasp(0.02, 0.0, 0.01),
    "Milk": Grasp(0.06, np.pi, 0.025),
    "Bread": Grasp(0.005, np.pi / 2, 0.035),
    "Cereal": Grasp(0.055, np.pi, 0.015),
}

HOVER = 0.08  # m above the grasp point before descending
FLOOR = 0.02  # m, bin floor above the bin origin
WALL = 0.10  # m, bin wall top above the bin origin
BIN_INNER_HALF = np.array([0.19, 0.24])  # m, half size of a bin inside its walls
CLEARANCE = 0.03  # m, object bottom above the walls while carried
# The palm's underside spans this much either side along the finger axis: over a low object near
# a wall it would land on the wall top.
PALM_HEIGHT = 0.03  # m, palm underside above the grip site
PALM_HALF_SPAN = 0.10  # m
PALM_MARGIN = 0.01  # m
REACH = 0.80  # m, farthest the hand gets from the robot base (horizontally) pointing down
# A gripped object's fingers stick out 5 cm from its centre; they go below the compartment walls.
GOAL_MARGIN = 0.06  # m, goal inside a compartment's edges (1 cm of them is divider)
RETREAT = 0.10  # m up after release
GRASP_STEPS = 8  # control steps to close the fingers
RELEASE_STEPS = 6  # control steps to open them
REACHED = 0.012  # m, a waypoint counts as reached within this distance
SETTLED = 0.008  # m, tighter for the grasp pose, where a miss costs the grip
# In a corner of bin 1 no yaw keeps the palm off the walls: after this many control steps of
# descent it rests on one, with the finger pads low enough to grip the bread's top anyway.
DESCEND_STEPS = 25
# Twice base's default, so that the yaw is done by the time the hand is over the object.
ORIENT_GAIN = 2.0
ALIGNED = 0.1  # rotation command (action units) under which the yaw counts as done: 0.025 rad


def _wrap(angle: float, period: float) -> float:
    """`angle` (rad) brought into [-period / 2, period / 2)."""
    return (angle + period / 2) % period - period / 2


class PickPlaceExpert(ScriptedExpert):
    def __init__(self, object_name: str) -> None:
        self.name = object_name
        self.grasp = GRASPS[object_name]

    def plan(self, env: SimEnv, obs: Observation) -> None:
        heading = yaw_of(obs.eef_quat)
        period = self.grasp.yaw_period or np.pi / 2  # round: any yaw, so try quarter turns
        first = 0.0
        if self.grasp.yaw_period:
            first = _wrap(yaw_of(env.object_quat(self.name)) - heading, period)
        turns = [first + k * period for k in range(-2, 3) if abs(first + k * period) <= np.pi / 2]
        # Smallest turn whose palm clears the walls, else the one that clears them most.
        turn = max(turns, key=lambda t: (min(self._palm_clearance(env, heading + t), 0.0), -abs(t)))
        self.rot = rotate_z(self.start_rot, turn)
        raw = env.raw
        base = np.asarray(raw.robots[0].base_pos[:2], dtype=np.float64)
        self.goal_xy = np.asarray(raw.target_bin_placements[raw.object_id][:2], dtype=np.float64)
        if np.linalg.norm(self.goal_xy - base) > REACH:
            # Out of reach: aim at the compartment's corner nearest the robot instead.
            half = np.asarray(raw.bin_size[:2]) / 4 - GOAL_MARGIN
            self.goal_xy = np.clip(base, self.goal_xy - half, self.goal_xy + half)

    def _palm_clearance(self, env: SimEnv, heading: float) -> float:
        """Gap (m, less the margin) between the palm's ends over the object and bin 1's walls."""
        top = env.object_pos(self.name)[2] + self.grasp.z_offset + PALM_HEIGHT
        if top > env.raw.bin1_pos[2] + WALL + PALM_MARGIN:
            return np.inf  # the palm passes over the walls
        axis = np.array([-np.sin(heading), np.cos(heading)])
        rel = env.object_pos(self.name)[:2] - env.raw.bin1_pos[:2]
        ends = np.abs([rel + PALM_HALF_SPAN * axis, rel - PALM_HALF_SPAN * axis])
        return float(np.min(BIN_INNER_HALF - ends)) - PALM_MARGIN

    def command(self, env: SimEnv, obs: Observation) -> tuple[np.ndarray, float, np.ndarray | None]:
        m = self.machine
        eef = obs.eef_pos
        rot = orient(obs.eef_quat, self.rot, gain=ORIENT_GAIN)
        if m.phase not in ("approach", "descend", "grasp"):
            # Holding the grasp yaw while the arm swings to bin 2 can run the wrist joint into its
            # limit, which then stalls the carry: keep the hand pointing down, let the yaw go.
            rot[2] = 0.0
        grasp_point = env.object_pos(self.name) + [0.0, 0.0, self.grasp.z_offset]
        if m.phase == "approach":
            target = grasp_point + [0.0, 0.0, HOVER]
            if np.linalg.norm(target - eef) < REACHED and np.linalg.norm(rot) < ALIGNED:
                m.go("descend")
            return servo(eef, target), OPEN, rot
        if m.phase == "descend":
            if np.linalg.norm(grasp_point - eef) < SETTLED or m.steps >= DESCEND_STEPS:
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
            # Each leg ends on its own axis: a centimetre off elsewhere is harmless here, and the
            # arm's far reach sometimes leaves one.
            error = np.abs(self.waypoint - eef)
            if np.linalg.norm(error[:2] if m.phase == "carry" else error[2:]) < REACHED:
                if m.phase == "lift":
                    m.go("carry")
                    self.waypoint = np.array([*self.goal_xy, self.carry_z])
                elif m.phase == "carry":
                    m.go("lower")
                    self.waypoint = np.array([*self.goal_xy, self.grasp_z + self.grasp.drop])
                else:
                    m.go("release")
            return servo(eef, self.waypoint), CLOSE, rot
        if m.phase == "release":
            if m.steps >= RELEASE_STEPS:
                m.go("retreat")
                self.waypoint = eef + [0.0, 0.0, RETREAT]
            return np.zeros(3), OPEN, rot
        return servo(eef, self.waypoint), OPEN, rot
