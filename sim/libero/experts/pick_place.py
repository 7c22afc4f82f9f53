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
from sim.experts.base import CLOSE, OPEN, ScriptedExpert, orient, quat_to_matrix, servo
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
    tilt: rad about world x the hand (and the object in it) turns once lifted, to lay the
    object down along a slope; the hand then backs out along its own pointing axis (its
    fingers straddle the object across the slope, so straight up would lift it).
    release_steps: control steps the fingers take to open.
    """

    obj: str
    grasp_offset: tuple[float, float, float]
    goal: GoalFn
    drop: float = 0.02
    clearance: float = 0.12
    approach_high: bool = False
    regrasp: bool = False
    tilt: float = 0.0
    release_steps: int = 8


HOVER = 0.08  # m above the grasp point before descending
GRASP_STEPS = 10  # control steps to close the fingers
RETREAT = 0.12  # m up after release
BACK_OUT = 0.14  # m back along the hand's pointing axis after a tilted release
LOWER_STEPS = 50  # tilt only: release after this many steps of lowering
PIVOTED = 0.01  # tilt only: m the object turns in the hand by when it has touched down
ALIGNED = 0.1  # rotation command (action units) under which a tilt counts as done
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
        self.turn_at: np.ndarray | None = None  # tilt: where the hand turns, once lifted
        self.lower_offset: np.ndarray | None = None  # tilt: hand-object offset when lowering

    def _goal(self, env: SimEnv) -> np.ndarray:
        assert isinstance(env, LiberoEnv), "a LIBERO expert needs a LiberoEnv"
        return np.asarray(self.spec.goal(env), dtype=np.float64)

    def command(self, env: SimEnv, obs: Observation) -> tuple[np.ndarray, float, np.ndarray | None]:
        position, gripper = self._position(env, obs)
        turning = self.machine.phase == "lift" and self.turn_at is not None
        later = self.machine.phase in ("carry", "lower", "release", "retreat")
        if not self.spec.tilt or not (turning or later):
            return position, gripper, None
        return position, gripper, np.clip(self._turn(obs), -0.3, 0.3)

    def _turn(self, obs: Observation) -> np.ndarray:
        c, s = np.cos(self.spec.tilt), np.sin(self.spec.tilt)
        about_x = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
        return orient(obs.eef_quat, about_x @ self.start_rot)

    def _position(self, env: SimEnv, obs: Observation) -> tuple[np.ndarray, float]:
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
                return servo(eef, np.array([*target[:2], self.approach_z])), OPEN
            if np.linalg.norm(target - eef) < REACHED:
                m.go("descend")
            return servo(eef, target), OPEN
        if m.phase == "descend":
            if np.linalg.norm(grasp_point - eef) < SETTLED or m.steps >= DESCEND_STEPS:
                m.go("grasp")
            return servo(eef, grasp_point), OPEN
        if m.phase == "grasp":
            if m.steps >= GRASP_STEPS:
                m.go("lift")
                goal = self._goal(env)
                self.carry_z = max(goal[2], obj[2]) + self.spec.clearance
                self.held = eef - obj
            return np.zeros(3), CLOSE
        # Holding: steer the object, through the hand-object offset measured now.
        offset = eef - obj
        goal = self._goal(env)
        slipped = np.linalg.norm(offset - self.held) > LOST
        if self.spec.regrasp and m.phase in ("lift", "carry", "lower") and slipped:
            # Slipped out of the fingers: take it again from wherever it fell.
            m.go("approach")
            self.over, self.approach_z = False, None
            return np.zeros(3), OPEN
        if m.phase == "lift":
            if self.spec.tilt and obj[2] > self.carry_z - REACHED:
                # Turn in place, the hand held where it is: the object swings round the grip,
                # so servoing the object meanwhile would chase it.
                self.turn_at = eef.copy() if self.turn_at is None else self.turn_at
                if np.abs(self._turn(obs)).max() < ALIGNED:
                    m.go("carry")
                return servo(eef, self.turn_at), CLOSE
            target = np.array([*obj[:2], self.carry_z]) + offset
            if obj[2] > self.carry_z - REACHED:
                m.go("carry")
            return servo(eef, target), CLOSE
        if m.phase == "carry":
            target = np.array([*goal[:2], self.carry_z]) + offset
            aligned = not self.spec.tilt or np.abs(self._turn(obs)).max() < ALIGNED
            over = np.linalg.norm(goal[:2] - obj[:2]) < SETTLED
            if (over and aligned) or m.steps >= CARRY_STEPS:
                m.go("lower")
            return servo(eef, target), CLOSE
        if m.phase == "lower":
            target = goal + [0.0, 0.0, self.spec.drop] + offset
            stalled = False
            if self.spec.tilt:
                # A tilted object touches down with one end first and then turns in the
                # fingers: servoing it through the changing offset would press it on. So the
                # offset is held from the start of the descent, and the object let go once it
                # has turned (touched down) or the descent lasts too long.
                self.lower_offset = offset if self.lower_offset is None else self.lower_offset
                target = goal + [0.0, 0.0, self.spec.drop] + self.lower_offset
                turned = np.linalg.norm(offset - self.lower_offset) > PIVOTED
                stalled = bool(turned) or m.steps >= LOWER_STEPS
            if obj[2] < goal[2] + self.spec.drop + 0.005 or stalled:
                m.go("release")
            return servo(eef, target), CLOSE
        if m.phase == "release":
            if m.steps >= self.spec.release_steps:
                m.go("retreat")
                self.waypoint = eef + [0.0, 0.0, RETREAT]
                if self.spec.tilt:
                    pointing = quat_to_matrix(obs.eef_quat)[:, 2]
                    self.waypoint = eef - BACK_OUT * pointing
            return np.zeros(3), OPEN
        self.retreated = self.retreated or bool(np.linalg.norm(self.waypoint - eef) < REACHED)
        return servo(eef, self.waypoint), OPEN
