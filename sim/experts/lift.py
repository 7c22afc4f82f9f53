"""Lift: grasp the cube from above and raise it."""

from __future__ import annotations

import numpy as np

from sim.env import SimEnv
from sim.experts.base import CLOSE, OPEN, ScriptedExpert, servo
from sim.observation import Observation

HOVER = 0.08  # m above the grasp point before descending
GRASP_STEPS = 8  # control steps to close the fingers
LIFT_HEIGHT = 0.15  # m above the grasp point


class LiftExpert(ScriptedExpert):
    def command(
        self, env: SimEnv, obs: Observation
    ) -> tuple[np.ndarray, float, np.ndarray | None]:
        m = self.machine
        cube = env.object_pos("cube")
        # Switch phase before acting, so a step's label always describes its own action.
        if m.phase == "approach" and np.linalg.norm(cube + [0, 0, HOVER] - obs.eef_pos) < 0.01:
            m.go("descend")
        elif m.phase == "descend" and np.linalg.norm(cube - obs.eef_pos) < 0.008:
            m.go("grasp")
        elif m.phase == "grasp" and m.steps >= GRASP_STEPS:
            m.go("lift")
            self.lift_target = obs.eef_pos + [0.0, 0.0, LIFT_HEIGHT]

        if m.phase == "approach":
            return servo(obs.eef_pos, cube + [0.0, 0.0, HOVER]), OPEN, None
        if m.phase == "descend":
            return servo(obs.eef_pos, cube), OPEN, None
        if m.phase == "grasp":
            return np.zeros(3), CLOSE, None
        return servo(obs.eef_pos, self.lift_target), CLOSE, None
