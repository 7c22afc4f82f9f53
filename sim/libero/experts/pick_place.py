"""LIBERO-Goal pick-and-place: grasp an object from above, carry it, set it on a goal.

The grasp holds the start orientation (hand pointing down, fingers closing along world y). After
the grasp the expert servos the *object* (not the hand) onto the goal: the hand target is the
goal plus the measured hand-object offset, so a grasp a centimetre off does not miss the goal.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sim.env import SimEnv
from sim.experts.base import CLOSE, OPEN, ScriptedExpert, servo
from sim.libero.env import LiberoEnv
from sim.observation import Observation

# Where the object's origin (its bottom centre in LIBERO) goes (m, world), from the scene.
GoalFn = Callable[[LiberoEnv], np.ndarray]


@dataclass(frozen=True)
class PickPlace:
    """One pick-and-place: what to grasp where, and where to let it go.

    grasp_offset: grip site relative to the object's origin (m, world frame) at the grasp.
    goal: the object origin's target; drop: object origin above the goal when the fingers open.
    clearance: object origin above the goal (and above its start) while carried.
    approach_high: reach the point over the grasp at the hand's current height first, then go
    straight down to it (for an approach past an obstacle, such as an open drawer).
    regrasp: take the object again when it slips out while held (more than `LOST` from where
    the grasp left it). Not for the plate, which tilts in the hand by more than that.
    """

    obj: str
    grasp_offset: tuple[float, float, float]
    goal: GoalFn
    drop: float = 0.02
    clearance: float = 0.12
    approach_high: bool = False
    regrasp: bool = False


HOVER = 0.08  # m above the grasp point before descending
GRASP_STEPS = 10  # control steps to close the fingers
RELEASE_STEPS = 8  # control steps to open them
RETREAT = 0.12  # m up after release
REACHED = 0.012  # m: a waypoint counts as reached
SETTLED = 0.007  # m: tighter for the grasp pose and for the object over the goal
DESCEND_STEPS = 40  # give up refining the grasp pose after this many steps
LOST = 0.04  # m the object may shift in the hand before it counts as dropped
CARRY_STEPS = 120  # give up refining the object's position over the goal after this many


class PickPlaceExpert(ScriptedExpert):
    """Phases: approach, descend, grasp, lift, carry, lower, release, retreat.

    `finished` turns True once the hand is back up after the release (for `ExpertChain`).
    """

    noise_std = 0.05

    def __init__(self, spec: PickPlace) -> None:
        self.spec = spec

    @property
    def finished(self) -> bool:
        return self.machine.phase == "retreat" and self.retreated

    def plan(self, env: SimEnv, obs: Observation) -> None:
        self.retreated = False
        self.over = False  # approach_high: over the grasp point yet
        self.approach_z: float | None = None

    def _goal(self, env: SimEnv) -> np.ndarray:
        assert isinstance(env, LiberoEnv), "a LIBERO expert needs a LiberoEnv"
        return np.asarray(self.spec.goal(env), dtype=np.float64)

    def command(self, env: SimEnv, obs: Observation) -> tuple[np.ndarray, float, np.ndarray | None]:
        m = self.machine
        eef = obs.eef_pos
        obj = env.object_pos(self.spec.obj)
        grasp_point = obj + np.asarray(self.spec.grasp_offset)
        if m.phase == "approach":
            target = grasp_point + [0.0, 0.0, HOVER]
            if self.spec.approach_high and not self.over:
                self.over = bool(np.linalg.norm((target - eef)[:2]) < REACHED)
                if self.approach_z is None:
                    self.approach_z = max(eef[2], target[2])
                return servo(eef, np.array([*target[:2], self.approach_z])), OPEN, None
            if np.linalg.norm(target - eef) < REACHED:
                m.go("descend")
            return servo(eef, target), OPEN, None
        if m.phase == "descend":
            if np.linalg.norm(grasp_point - eef) < SETTLED or m.steps >= DESCEND_STEPS:
                m.go("grasp")
            return servo(eef, grasp_point), OPEN, None
        if m.phase == "grasp":
            if m.steps >= GRASP_STEPS:
                m.go("lift")
                goal = self._goal(env)
                self.carry_z = max(goal[2], obj[2]) + self.spec.clearance
                self.held = eef - obj
            return np.zeros(3), CLOSE, None
        # Holding: steer the object, through the hand-object offset measured now.
        offset = eef - obj
        goal = self._goal(env)
        slipped = np.linalg.norm(offset - self.held) > LOST
        if self.spec.regrasp and m.phase in ("lift", "carry", "lower") and slipped:
            # Slipped out of the fingers: take it again from wherever it fell.
            m.go("approach")
            self.over, self.approach_z = False, None
            return np.zeros(3), OPEN, None
        if m.phase == "lift":
            target = np.array([*obj[:2], self.carry_z]) + offset
            if obj[2] > self.carry_z - REACHED:
                m.go("carry")
            return servo(eef, target), CLOSE, None
        if m.phase == "carry":
            target = np.array([*goal[:2], self.carry_z]) + offset
            if np.linalg.norm(goal[:2] - obj[:2]) < SETTLED or m.steps >= CARRY_STEPS:
                m.go("lower")
            return servo(eef, target), CLOSE, None
        if m.phase == "lower":
            target = goal + [0.0, 0.0, self.spec.drop] + offset
            if obj[2] < goal[2] + self.spec.drop + 0.005:
                m.go("release")
            return servo(eef, target), CLOSE, None
        if m.phase == "release":
            if m.steps >= RELEASE_STEPS:
                m.go("retreat")
                self.waypoint = eef + [0.0, 0.0, RETREAT]
            return np.zeros(3), OPEN, None
        self.retreated = self.retreated or bool(np.linalg.norm(self.waypoint - eef) < REACHED)
        return servo(eef, self.waypoint), OPEN, None
