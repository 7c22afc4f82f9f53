"""LIBERO-Goal experts that move a fixture: the stove knob.

Knob: grip the knob's handle from above (fingers across it along world y) and turn the wrist
about world z; the knob is a hinge about z, on above 0.5 rad.
"""

from __future__ import annotations

import numpy as np

from sim.env import SimEnv
from sim.experts.base import CLOSE, OPEN, ScriptedExpert, orient, rotate_z, servo
from sim.libero.env import LiberoEnv
from sim.observation import Observation

HOVER = 0.08  # m above the contact point before descending
REACHED = 0.012  # m
SETTLED = 0.006  # m
GRASP_STEPS = 10
RELEASE_STEPS = 8
RETREAT = 0.10  # m

KNOB_JOINT = "flat_stove_1_button"
KNOB_BODY = "flat_stove_1_button"
KNOB_GRIP = np.array([-0.006, 0.002, 0.035])  # m, grip site relative to the knob body origin
KNOB_TURN = 1.2  # rad of wrist turn commanded; the stove counts as on from 0.5 rad
KNOB_ON = 0.7  # rad: stop turning here (the task's own check ends the episode first)


def _libero(env: SimEnv) -> LiberoEnv:
    assert isinstance(env, LiberoEnv), "a LIBERO expert needs a LiberoEnv"
    return env


class StoveKnobExpert(ScriptedExpert):
    """Phases: approach, descend, grasp, pull (turn the knob), release, retreat."""

    noise_std = 0.03

    def command(self, env: SimEnv, obs: Observation) -> tuple[np.ndarray, float, np.ndarray | None]:
        lib = _libero(env)
        m = self.machine
        eef = obs.eef_pos
        grip = lib.body_pos(KNOB_BODY) + KNOB_GRIP
        if m.phase == "approach":
            target = grip + [0.0, 0.0, HOVER]
            if np.linalg.norm(target - eef) < REACHED:
                m.go("descend")
            return servo(eef, target), OPEN, None
        if m.phase == "descend":
            if np.linalg.norm(grip - eef) < SETTLED or m.steps >= 40:
                m.go("grasp")
            return servo(eef, grip), OPEN, None
        if m.phase == "grasp":
            if m.steps >= GRASP_STEPS:
                m.go("pull")
                self.turn_rot = rotate_z(self.start_rot, KNOB_TURN)
            return servo(eef, grip), CLOSE, None
        if m.phase == "pull":
            if lib.joint_qpos(KNOB_JOINT) > KNOB_ON or m.steps >= 80:
                m.go("release")
            return servo(eef, grip), CLOSE, orient(obs.eef_quat, self.turn_rot)
        if m.phase == "release":
            if m.steps >= RELEASE_STEPS:
                m.go("retreat")
                self.waypoint = eef + [0.0, 0.0, RETREAT]
            return np.zeros(3), OPEN, np.zeros(3)
        return servo(eef, self.waypoint), OPEN, np.zeros(3)
