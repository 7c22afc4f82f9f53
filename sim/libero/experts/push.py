"""Push an object along the table with the closed fingers, never lifting it.

For the plate ("push the plate to the front of the stove"): a push against the plate's outside
slides the fingers over its low rim (1.9 cm), so the closed fingertips go *into* the dish,
a centimetre above its floor, and push the inside of the rim on the side the plate is to move
to. The plate cannot leave the fingers sideways, so the direction of the push can change without
taking a new contact: the plate follows waypoints (its centre's), each a straight slide.

The hand's target is the rim's inner wall in the direction of the next waypoint, plus a push
depth that shrinks with the plate's remaining distance, so the plate stops on the waypoint.
Once the last one is reached the hand rises out of the dish and opens (a placement counts
only after the release, `sim.libero.release`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sim.env import SimEnv
from sim.experts.base import CLOSE, OPEN, ScriptedExpert, orient, rotate_z, servo
from sim.libero.env import LiberoEnv
from sim.observation import Observation

# The plate centre's waypoints (m, world xy), planned from the scene at the episode's start.
RouteFn = Callable[[LiberoEnv], list[np.ndarray]]


@dataclass(frozen=True)
class Push:
    """What to push along which route: the object, its inner reach and the finger height.

    reach: m from the object's centre to where the fingertips meet the surface they push (for
    the plate, where its floor starts rising to the rim); height: grip site above the object's
    origin while pushing (m); yaws: per waypoint, the hand's turn about world z from the start
    orientation (rad), which keeps its 20 cm span along the finger axis off what is beside
    that leg (the last one's default: the first's).
    """

    obj: str
    route: RouteFn
    reach: float
    height: float
    yaws: tuple[float, ...] = (0.0,)


HOVER = 0.05  # m above the object's centre before going down into it
REACHED = 0.012  # m: a hand waypoint counts as reached
AT_WAYPOINT = 0.008  # m: the object's centre counts as on its waypoint
DEPTH = 0.02  # m the hand aims past the contact at full distance: the push's force
DESCEND_STEPS = 40
PUSH_STEPS = 150  # per waypoint: give up refining it after this many steps
RISE = 0.06  # m up out of the dish (rim 1.9 cm) before the fingers open
RELEASE_STEPS = 10
RETREAT = 0.10  # m further up, fingers open


class PushExpert(ScriptedExpert):
    """Phases: approach (fingers closed, over the centre), descend (into it), carry (the
    pushes; the shared vocabulary has no push), retreat (up out of it), release, retreat."""

    noise_std = 0.03

    def __init__(self, spec: Push) -> None:
        self.spec = spec

    def plan(self, env: SimEnv, obs: Observation) -> None:
        assert isinstance(env, LiberoEnv), "a LIBERO expert needs a LiberoEnv"
        self.route = self.spec.route(env)
        self.leg = 0
        self.waypoint = obs.eef_pos.copy()
        self.lifted = False

    def command(self, env: SimEnv, obs: Observation) -> tuple[np.ndarray, float, np.ndarray | None]:
        position, gripper = self._position(env, obs)
        yaws = self.spec.yaws
        hand_rot = rotate_z(self.start_rot, yaws[min(self.leg, len(yaws) - 1)])
        return position, gripper, orient(obs.eef_quat, hand_rot)

    def _position(self, env: SimEnv, obs: Observation) -> tuple[np.ndarray, float]:
        m = self.machine
        eef = obs.eef_pos
        obj = env.object_pos(self.spec.obj)
        inside = obj + [0.0, 0.0, self.spec.height]
        if m.phase == "approach":
            target = inside + [0.0, 0.0, HOVER]
            if np.linalg.norm(target - eef) < REACHED:
                m.go("descend")
            return servo(eef, target), CLOSE
        if m.phase == "descend":
            if np.linalg.norm(inside - eef) < REACHED or m.steps >= DESCEND_STEPS:
                m.go("carry")
            return servo(eef, inside), CLOSE
        if m.phase == "carry":
            goal = self.route[self.leg]
            error = goal - obj[:2]
            distance = float(np.linalg.norm(error))
            if distance < AT_WAYPOINT or m.steps >= PUSH_STEPS:
                if self.leg + 1 < len(self.route):
                    # Out of the dish and in again at its centre: dragged across the floor to
                    # the next wall, the fingers tilt the plate and slip over its rim (measured).
                    self.leg += 1
                    m.go("approach")
                else:
                    m.go("retreat")
                    self.waypoint = eef + [0.0, 0.0, RISE]
                return np.zeros(3), CLOSE
            direction = error / max(distance, 1e-9)
            depth = min(DEPTH, distance)
            target_xy = obj[:2] + direction * (self.spec.reach + depth)
            return servo(eef, np.array([*target_xy, inside[2]])), CLOSE
        if m.phase == "retreat" and not self.lifted:
            # Straight up out of the dish, fingers still closed (open inside, they would
            # catch the rim), then open.
            if np.linalg.norm(self.waypoint - eef) < REACHED or m.steps >= 40:
                self.lifted = True
                m.go("release")
            return servo(eef, self.waypoint), CLOSE
        if m.phase == "release":
            if m.steps >= RELEASE_STEPS:
                m.go("retreat")
                self.waypoint = eef + [0.0, 0.0, RETREAT]
            return np.zeros(3), OPEN
        return servo(eef, self.waypoint), OPEN
