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
        if m.phase == "approach":
            target = cube + [0.0, 0.0, HOVER]
            if np.linalg.norm(target - obs.eef_pos) < 0.01:
                m.go("descend")
            return servo(obs.eef_pos, target), OPEN, None
        if m.phase == "descend":
            target = cube + [0.0, 0.0, 0.0]
            if np.linalg.norm(target - obs.eef_pos) < 0.008:
                m.go("grasp")
            return servo(obs.eef_pos, target), OPEN, None
        if m.phase == "grasp":
            if m.steps >= GRASP_STEPS:
                m.go("lift")
                self.lift_target = obs.eef_pos + [0.0, 0.0, LIFT_HEIGHT]
            return np.zeros(3), CLOSE, None
        return servo(obs.eef_pos, self.lift_target), CLOSE, None
