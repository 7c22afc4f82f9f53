"""LIBERO-Goal drawers: grip a cabinet drawer's handle bar from the front and pull it open.

The wooden cabinet's three handles sit one above the other, 7.4 cm apart, each a 16 mm square
bar along world x standing 2 cm proud of its drawer front (the front faces +y). From above, the
hand would hit the handle over the one it wants, so the hand turns level: pointing along -y into
the front (a 90 degree turn about world x from the start pose), fingers closing across the bar.
The hand's body spans 10 cm either side along the finger axis, which with vertical fingers would
graze the plate in front of the cabinet below the middle handle; a roll about the pointing axis
keeps its lower end higher (see `ROLL`). The drawer slides along +y; libero counts it open
below -0.14 m of its slide joint (`WoodenCabinet.is_open`; the joint stops at -0.16 m).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.env import SimEnv
from sim.experts.base import CLOSE, OPEN, ScriptedExpert, orient, servo
from sim.libero.env import LiberoEnv
from sim.observation import Observation


@dataclass(frozen=True)
class Drawer:
    """One drawer: its slide joint (opens toward negative values, m) and its handle bar geom."""

    joint: str
    handle: str


# The handle bars' collision boxes (the cabinet asset names its geoms by index only).
DRAWERS = {
    "top": Drawer("wooden_cabinet_1_top_level", "wooden_cabinet_1_g18"),
    "middle": Drawer("wooden_cabinet_1_middle_level", "wooden_cabinet_1_g29"),
    "bottom": Drawer("wooden_cabinet_1_bottom_level", "wooden_cabinet_1_g40"),
}

OPEN_AT = -0.14  # m of slide: libero's open threshold
PULL_TO = OPEN_AT - 0.012  # m of slide the pull aims for: past the threshold, short of the stop
OUT = np.array([0.0, 1.0, 0.0])  # the drawers slide out along world +y
STANDOFF = 0.07  # m in front of the bar where the straight-in move starts
ABOVE = 0.08  # m over the standoff, where the hand arrives first
# rad about the pointing axis. Level with vertical fingers (0) the hand's lower end grazes the
# plate (measured: it slides 2-4 cm); rolled +45 deg it reaches the bowl on the left; -45 deg
# (lower end toward +x, up to 6 cm over the plate) touches neither, and the pads still hold the
# bar's square section across two edges.
ROLL = np.deg2rad(-45.0)
GRASP_STEPS = 10
RELEASE_STEPS = 8
# m back out along +y and up after release: clear of the open drawer's front before the hand
# turns back (its body sweeps 10 cm either side of the grip site while it turns).
RETREAT = 0.10
RISE = 0.10
REACHED = 0.01  # m
SETTLED = 0.005  # m, tighter for the grip pose
ALIGNED = 0.1  # rotation command (action units, 0.05 rad) under which the turn counts as done
APPROACH_STEPS = 120  # give up refining the standoff pose after this many steps
DESCEND_STEPS = 40
PULL_STEPS = 120
TURN_MAX = 0.5  # action units (0.25 rad/step): a steady turn keeps the approach path smooth


def level_grasp_rotation(roll: float = ROLL) -> np.ndarray:
    """Hand frame (columns x, y = finger axis, z = pointing) for a grip facing a drawer front.

    Pointing along -y; with roll 0 the fingers close along world z. `roll` (rad) turns the
    fingers about the pointing axis.
    """
    pointing = -OUT
    fingers = np.array([np.sin(roll), 0.0, np.cos(roll)])
    return np.column_stack([np.cross(fingers, pointing), fingers, pointing])


class DrawerExpert(ScriptedExpert):
    """Phases: approach, descend (in onto the bar), grasp, pull, release, retreat.

    `finished` turns True once the hand is back out in front of the open drawer, level with the
    start orientation, so that a following expert can take over.
    """

    noise_std = 0.03

    def __init__(self, drawer: Drawer, pull_to: float = PULL_TO) -> None:
        self.drawer = drawer
        self.pull_to = pull_to

    @property
    def finished(self) -> bool:
        return self.machine.phase == "retreat" and self.retreated

    def plan(self, env: SimEnv, obs: Observation) -> None:
        self.grasp_rot = level_grasp_rotation(ROLL)
        self.over = False
        self.backed_out = False
        self.retreated = False

    def command(self, env: SimEnv, obs: Observation) -> tuple[np.ndarray, float, np.ndarray | None]:
        assert isinstance(env, LiberoEnv), "a LIBERO expert needs a LiberoEnv"
        m = self.machine
        eef = obs.eef_pos
        grip = env.geom_pos(self.drawer.handle)  # the grip site goes to the bar's centre
        turn = orient(obs.eef_quat, self.grasp_rot)
        if m.phase == "approach":
            # Over the standoff first, then down to it: level, the hand reaches 9 cm below the
            # grip site and would sweep the bowl or the plate off the table on a straight path.
            target = grip + STANDOFF * OUT
            above = target + [0.0, 0.0, ABOVE]
            self.over = self.over or bool(np.linalg.norm((above - eef)[:2]) < 2 * REACHED)
            aligned = np.abs(turn).max() < ALIGNED
            if (np.linalg.norm(target - eef) < REACHED and aligned) or m.steps >= APPROACH_STEPS:
                m.go("descend")
            goal = target if self.over else above
            return servo(eef, goal), OPEN, np.clip(turn, -TURN_MAX, TURN_MAX)
        if m.phase == "descend":
            if np.linalg.norm(grip - eef) < SETTLED or m.steps >= DESCEND_STEPS:
                m.go("grasp")
            return servo(eef, grip), OPEN, turn
        if m.phase == "grasp":
            if m.steps >= GRASP_STEPS:
                m.go("pull")
                self.pull_start = eef.copy()
                self.slide_start = env.joint_qpos(self.drawer.joint)
            return servo(eef, grip), CLOSE, turn
        if m.phase == "pull":
            slide = env.joint_qpos(self.drawer.joint)
            if slide < self.pull_to or m.steps >= PULL_STEPS:
                m.go("release")
            # The hand follows the handle out: aim a little past the slide's goal.
            target = self.pull_start + (self.slide_start - self.pull_to + 0.02) * OUT
            return servo(eef, target), CLOSE, turn
        if m.phase == "release":
            if m.steps >= RELEASE_STEPS:
                m.go("retreat")
                self.waypoint = eef + RETREAT * OUT + [0.0, 0.0, RISE]
            return np.zeros(3), OPEN, turn
        # Back out, then turn back to the start orientation for whatever comes next.
        self.backed_out = self.backed_out or bool(np.linalg.norm(self.waypoint - eef) < REACHED)
        if self.backed_out:
            back = orient(obs.eef_quat, self.start_rot)
            self.retreated = self.retreated or np.abs(back).max() < ALIGNED
            return servo(eef, self.waypoint), OPEN, np.clip(back, -TURN_MAX, TURN_MAX)
        return servo(eef, self.waypoint), OPEN, turn
