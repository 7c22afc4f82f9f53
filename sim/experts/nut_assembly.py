"""NutAssembly (round / square): grasp the nut by its handle, carry it over its peg, insert.

The pegs stand near the edge of the Panda's reach, so the nut is turned in the hand while it is
carried until its handle points back toward the robot: the hand then stays well inside its reach.
"""

from __future__ import annotations

import itertools

import numpy as np

from sim.env import SimEnv
from sim.experts.base import CLOSE, OPEN, ScriptedExpert, orient, quat_to_matrix, rotate_z, servo, yaw_of
from sim.observation import Observation

HOVER = 0.06  # m above the handle before descending
GRASP_STEPS = 10  # control steps to close the fingers
CARRY_Z = 1.02  # m, nut height while carrying: its bottom clears the 0.95 m peg top
RELEASE_Z = 0.89  # m, nut height at release: well below the peg top, so it slides down it
RELEASE_STEPS = 8  # control steps to open the fingers
RETREAT = 0.1  # m to rise after releasing
ROT_TOL = 0.1  # rotation command (action units, x 0.5 rad) accepted as aligned
ALIGN_TOL = 0.004  # m, nut-centre-to-peg xy error accepted before inserting
WRIST_LIMIT = 2.5  # rad, |joint 7| kept inside the Panda's 2.90 rad limit
BACK_ARC = 1.0  # rad, handle headings around "toward the robot" (yaw pi) that keep the hand in reach

# The peg each nut goes on (robosuite's peg1 is square, peg2 round).
PEGS = {"SquareNut": "peg1", "RoundNut": "peg2"}


def _wrap(angle: float, period: float = 2 * np.pi) -> float:
    """`angle` (rad) wrapped to [-period / 2, period / 2)."""
    return float((angle + period / 2) % period - period / 2)


class NutAssemblyExpert(ScriptedExpert):
    def __init__(self, nut: str) -> None:
        self.nut = nut

    def plan(self, env: SimEnv, obs: Observation) -> None:
        sim = env.raw.sim
        self.peg = np.array(sim.data.body_xpos[sim.model.body_name2id(PEGS[self.nut])])
        self.handle_site = sim.model.site_name2id(f"{self.nut}_handle_site")
        nut_yaw = yaw_of(env.object_quat(self.nut))
        grasp_turn, self.nut_turn = self._plan_turns(nut_yaw, yaw_of(obs.eef_quat), obs.joints[6])
        self.grasp_rot = rotate_z(self.start_rot, grasp_turn)

    def _plan_turns(self, nut_yaw: float, eef_yaw: float, wrist: float) -> tuple[float, float]:
        """Gripper yaw change before the grasp and nut yaw change while carrying (rad).

        The fingers close along the gripper's y axis, so the grasp yaw is the nut's, mod pi. The
        nut then turns until its handle points back (square: exactly back, by its 90 deg
        symmetry; sideways only if the wrist cannot); the cheapest plan within the wrist's range wins.
        """
        offset = _wrap(nut_yaw - np.pi)  # handle heading away from "back"
        if self.nut == "RoundNut":
            targets = [(-offset + np.clip(offset, -BACK_ARC, BACK_ARC), 0.0)]
        else:
            targets = [(-offset, 0.0), (-offset + np.pi / 2, 1.0), (-offset - np.pi / 2, 1.0)]
        base = _wrap(nut_yaw - eef_yaw, np.pi)
        best: tuple[float, float, float] = (np.inf, base, 0.0)
        for k, m, (turn, penalty) in itertools.product((-1, 0, 1), (-1, 0, 1), targets):
            grasp, carry = base + k * np.pi, _wrap(turn) + 2 * np.pi * m
            # Joint 7 turns against the world yaw of a downward-pointing hand.
            if max(abs(wrist - grasp), abs(wrist - grasp - carry)) > WRIST_LIMIT or abs(grasp) > 2.6:
                continue
            best = min(best, (abs(grasp) + abs(carry) + penalty, grasp, carry))
        return best[1], best[2]

    def _handle(self, env: SimEnv) -> np.ndarray:
        return np.array(env.raw.sim.data.site_xpos[self.handle_site])

    def _carry_rot(self, env: SimEnv, obs: Observation) -> np.ndarray:
        """Rotation command that turns the held nut toward its planned yaw, the long way if planned."""
        yaw = yaw_of(env.object_quat(self.nut))
        self.nut_yaw += _wrap(yaw - self.last_nut_yaw)  # unwrapped, so turns beyond pi stay whole
        self.last_nut_yaw = yaw
        # Turn at most 1 rad at a time: an axis-angle error past pi would flip direction.
        step = np.clip(self.nut_target - self.nut_yaw, -1.0, 1.0)
        held = np.arctan2(self.hold_rot[1, 0], self.hold_rot[0, 0])
        return orient(obs.eef_quat, rotate_z(self.hold_rot, yaw_of(obs.eef_quat) - held + step))

    def command(
        self, env: SimEnv, obs: Observation
    ) -> tuple[np.ndarray, float, np.ndarray | None]:
        m = self.machine
        eef = obs.eef_pos
        if m.phase == "approach":
            target = self._handle(env) + [0.0, 0.0, HOVER]
            rot = orient(obs.eef_quat, self.grasp_rot)
            if np.linalg.norm(target - eef) < 0.01 and np.linalg.norm(rot) < ROT_TOL:
                m.go("descend")
            return servo(eef, target), OPEN, rot
        if m.phase == "descend":
            target = self._handle(env)
            if np.linalg.norm(target - eef) < 0.006:
                m.go("grasp")
            return servo(eef, target), OPEN, orient(obs.eef_quat, self.grasp_rot)
        if m.phase == "grasp":
            if m.steps >= GRASP_STEPS:
                m.go("lift")
                self.hold_rot = quat_to_matrix(obs.eef_quat)
                self.nut_yaw = self.last_nut_yaw = yaw_of(env.object_quat(self.nut))
                self.nut_target = self.nut_yaw + self.nut_turn
            return np.zeros(3), CLOSE, orient(obs.eef_quat, self.grasp_rot)
        nut = env.object_pos(self.nut)
        # Servo the nut, not the hand: the grasp offset and any slip in the fingers cancel out.
        over_peg = eef + [self.peg[0] - nut[0], self.peg[1] - nut[1], 0.0]
        if m.phase == "lift":
            target = eef + [0.0, 0.0, CARRY_Z - nut[2]]
            if abs(target[2] - eef[2]) < 0.015:
                m.go("carry")
            return servo(eef, target), CLOSE, orient(obs.eef_quat, self.hold_rot)
        if m.phase == "carry":
            target = over_peg + [0.0, 0.0, CARRY_Z - nut[2]]
            rot = self._carry_rot(env, obs)
            if np.linalg.norm(target[:2] - eef[:2]) < ALIGN_TOL and np.linalg.norm(rot) < ROT_TOL:
                m.go("insert")
            return servo(eef, target), CLOSE, rot
        if m.phase == "insert":
            target = over_peg + [0.0, 0.0, RELEASE_Z - nut[2] - 0.01]
            if nut[2] < RELEASE_Z:
                m.go("release")
            return servo(eef, target), CLOSE, self._carry_rot(env, obs)
        # A zero rotation command holds the current orientation: the nut's turn is kept.
        if m.phase == "release":
            if m.steps >= RELEASE_STEPS:
                m.go("retreat")
                self.retreat_target = eef + [0.0, 0.0, RETREAT]
            return np.zeros(3), OPEN, np.zeros(3)
        return servo(eef, self.retreat_target), OPEN, np.zeros(3)
