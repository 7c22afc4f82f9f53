"""NutAssembly (round / square): grasp the nut by its handle, carry it over its peg, insert.

The pegs stand at the edge of the Panda's reach, so a nut whose handle points ahead of it (where
the hand could not follow) is turned in the hand while it is carried.
"""

from __future__ import annotations

import itertools

import numpy as np

from sim.env import SimEnv
from sim.experts.base import (
    CLOSE,
    OPEN,
    POS_SCALE,
    ScriptedExpert,
    matrix_to_axis_angle,
    orient,
    quat_to_matrix,
    rotate_z,
    servo,
    yaw_of,
)
from sim.observation import Observation

HOVER = 0.06  # m above the grasp point before descending
GRASP_OUT = 0.015  # m past the handle site, away from the nut's ring, so the fingers clear it
UNDERSHOOT = 0.012  # m the descent aims below the handle centre
GRASP_STEPS = 10  # control steps to close the fingers
MISSED = 0.1  # gripper opening (0..1) below which the fingers closed on nothing
CARRY_Z = 1.0  # m, nut height while carrying: its bottom clears the 0.95 m peg top
RELEASE_Z = 0.89  # m, nut height at release: well below the peg top, so it slides down it
INSERT_STEP = 0.6  # position command cap while inserting (x 0.05 m)
RELEASE_STEPS = 8  # control steps to open the fingers
RETREAT = 0.1  # m to rise after releasing
TURN_TOL = 0.05  # rad, gripper orientation error accepted before descending
HAND_SPEED = 0.012  # m per step the hand moves at a full position command
TURN_MAX = 0.5  # rotation command cap: turning faster swings the hand up to 12 cm off its path
TURN_SPEED = 0.048  # rad per step the hand turns at TURN_MAX
DAMPING = 1.0  # position command per (step velocity / 0.05 m)
SETTLED = 0.005  # m per step: a hand this slow has stopped swinging
STALLED = 0.002  # m per step: a descending hand this slow rests on the nut or the table
YAW_TOL = 0.1  # rad, nut yaw error accepted before inserting; the square hole clears ~0.3 rad
ALIGN_TOL = 0.004  # m, nut-centre-to-peg xy error accepted before inserting
ALIGN_GAIN = 0.2  # per step, integral action on that error: a stretched arm falls short
FORWARD_ARC = 1.45  # rad, a handle heading within this of +x puts the peg out of the hand's reach
SIDEWAYS = 1.0  # rad of extra turning worth avoiding a square nut's sideways handle
WRIST_LIMIT = 2.2  # rad, |joint 7| planned inside its 2.90 rad limit: the estimate is rough


def _turn(eef_quat: np.ndarray, target: np.ndarray) -> np.ndarray:
    return np.clip(orient(eef_quat, target), -TURN_MAX, TURN_MAX)


def _paced(eef: np.ndarray, vel: np.ndarray, target: np.ndarray, turn: float) -> np.ndarray:
    """Position command damped (the lagging arm would overshoot, then creep back) and slowed to
    end with a `turn` (rad): a hand that arrived first would wait, still, inside its phase."""
    steps = max(abs(turn) / TURN_SPEED, 1.0)
    pace = np.clip(np.linalg.norm(target - eef) / HAND_SPEED / steps, 0.15, 1.0)
    return np.clip(servo(eef, target, max_step=pace) - DAMPING * vel / POS_SCALE, -1.0, 1.0)


def _wrap(angle: float, period: float = 2 * np.pi) -> float:
    """`angle` (rad) wrapped to [-period / 2, period / 2)."""
    return float((angle + period / 2) % period - period / 2)


class NutAssemblyExpert(ScriptedExpert):
    # set once the nut is held (`_carry_rot` unwraps its yaw from there)
    nut_yaw: float
    last_nut_yaw: float
    nut_target: float

    def __init__(self, nut: str) -> None:
        self.nut = nut

    def plan(self, env: SimEnv, obs: Observation) -> None:
        sim = env.raw.sim
        peg = "peg1" if self.nut == "SquareNut" else "peg2"  # robosuite's square and round pegs
        self.peg = np.array(sim.data.body_xpos[sim.model.body_name2id(peg)])
        self.handle_site = sim.model.site_name2id(f"{self.nut}_handle_site")
        self.last_eef = obs.eef_pos
        self._plan_grasp(env, obs)

    def _plan_grasp(self, env: SimEnv, obs: Observation) -> None:
        """Gripper yaw turn before the grasp and nut yaw turn while carried: the smallest in total
        that keeps the wrist in range. The fingers close along the gripper's y axis, so the grasp
        yaw is the nut's, mod pi; the square nut must also end square to its peg (mod 90 deg)."""
        nut_yaw = _wrap(yaw_of(env.object_quat(self.nut)))
        if self.nut == "RoundNut":
            ends = (min(nut_yaw, -FORWARD_ARC), max(nut_yaw, FORWARD_ARC))
            targets = [(end - nut_yaw, 0.0) for end in ends]
        else:
            # Handle back (yaw pi) keeps the hand nearest; sideways stretches the arm.
            targets = [(_wrap(q * np.pi / 2 - nut_yaw), SIDEWAYS * (q != 2)) for q in (1, 2, 3)]
        base = _wrap(nut_yaw - yaw_of(obs.eef_quat), np.pi)
        # Joint 7 turns against the hand's world yaw and with joint 1, which points the arm.
        robot = env.raw.sim.data.body_xpos[env.raw.sim.model.body_name2id("robot0_base")]
        heading = [np.arctan2(*(p - robot)[1::-1]) for p in (obs.eef_pos, env.object_pos(self.nut))]
        at_nut = obs.joints[6] + heading[1] - heading[0]
        at_peg = obs.joints[6] + np.arctan2(*(self.peg - robot)[1::-1]) - heading[0]
        best = (np.inf, base, 0.0)
        for k, m, (turn, cost) in itertools.product((-1, 0, 1), (-1, 0, 1), targets):
            grasp, carry = base + k * np.pi, turn + 2 * np.pi * m
            wrist = max(abs(at_nut - grasp), abs(at_peg - grasp - carry))
            # Past pi the grasp turn would go the short way round, not the planned one.
            if abs(grasp) < 2.8 and wrist < WRIST_LIMIT:
                best = min(best, (abs(grasp) + abs(carry) + cost, grasp, carry))
        self.grasp_rot = rotate_z(self.start_rot, best[1])
        self.nut_turn = best[2]

    def _grasp_point(self, env: SimEnv) -> np.ndarray:
        handle = np.array(env.raw.sim.data.site_xpos[self.handle_site])
        outward = handle - env.object_pos(self.nut)
        return handle + GRASP_OUT * outward / np.linalg.norm(outward[:2]) * [1.0, 1.0, 0.0]

    def _carry_rot(self, env: SimEnv, obs: Observation) -> np.ndarray:
        """Rotation command turning the held nut toward its planned yaw, the long way if planned."""
        yaw = yaw_of(env.object_quat(self.nut))
        self.nut_yaw += _wrap(yaw - self.last_nut_yaw)  # unwrapped, so turns beyond pi stay whole
        self.last_nut_yaw = yaw
        # Turn at most 1 rad at a time: an axis-angle error past pi would flip direction.
        step = np.clip(self.nut_target - self.nut_yaw, -1.0, 1.0)
        held = np.arctan2(self.hold_rot[1, 0], self.hold_rot[0, 0])
        return _turn(obs.eef_quat, rotate_z(self.hold_rot, yaw_of(obs.eef_quat) - held + step))

    def command(
        self, env: SimEnv, obs: Observation
    ) -> tuple[np.ndarray, float, np.ndarray | None]:
        m = self.machine
        eef = obs.eef_pos
        if m.phase in ("lift", "carry", "insert") and obs.gripper < MISSED:
            m.go("approach")  # the nut slipped out: open and grasp it again from where it lies
            self._plan_grasp(env, obs)
        vel, self.last_eef = eef - self.last_eef, eef  # m per step
        moved = np.linalg.norm(vel)
        to_grasp = _turn(obs.eef_quat, self.grasp_rot)
        if m.phase == "approach":
            target = self._grasp_point(env) + [0.0, 0.0, HOVER]
            hand = quat_to_matrix(obs.eef_quat)
            turn = float(np.linalg.norm(matrix_to_axis_angle(self.grasp_rot @ hand.T)))
            # Loose (creeping onto a tight target is a stop) but settled (a moving hand drifts on).
            near = np.linalg.norm((target - eef)[:2]) < 0.012 and abs(target[2] - eef[2]) < 0.02
            if near and moved < SETTLED and turn < TURN_TOL:
                m.go("descend")
            return _paced(eef, vel, target, turn), OPEN, to_grasp
        if m.phase == "descend":
            target = self._grasp_point(env)
            low = eef[2] - target[2]
            if low < 0.004 or (m.steps > 3 and moved < STALLED and low < 0.015):
                m.go("grasp")
            # Aim low: near the table the arm stops ~1 cm short, and a shallow pinch slips.
            return servo(eef, target - [0.0, 0.0, UNDERSHOOT]), OPEN, to_grasp
        if m.phase == "grasp":
            if m.steps >= GRASP_STEPS:
                m.go("lift")
                self.hold_rot = quat_to_matrix(obs.eef_quat)
                self.nut_yaw = self.last_nut_yaw = yaw_of(env.object_quat(self.nut))
                self.nut_target = self.nut_yaw + self.nut_turn
                self.bias = np.zeros(2)
                # A fixed target: one that followed the hand would let it drift sideways.
                self.lift_target = eef + [0.0, 0.0, CARRY_Z - env.object_pos(self.nut)[2]]
            return np.zeros(3), CLOSE, to_grasp
        nut = env.object_pos(self.nut)
        if m.phase == "lift":
            if abs(self.lift_target[2] - eef[2]) < 0.015:
                m.go("carry")
            return servo(eef, self.lift_target), CLOSE, _turn(obs.eef_quat, self.hold_rot)
        rot = self._carry_rot(env, obs)
        # Head for where the hand holds the nut over the peg once it is turned: holding it over
        # the peg while it turns would swing the hand round the peg, through the unreachable side.
        remaining = self.nut_target - self.nut_yaw
        grip = rotate_z(np.eye(3), remaining) @ (eef - nut)
        error = (self.peg - nut)[:2]
        turned = abs(remaining) < YAW_TOL
        if turned and np.linalg.norm(error) < 0.02:
            self.bias = np.clip(self.bias + ALIGN_GAIN * error, -0.02, 0.02)
        over_peg = np.array([*(self.peg[:2] + grip[:2] + self.bias), eef[2]])
        if m.phase == "carry":
            if np.linalg.norm(error) < ALIGN_TOL and turned:
                m.go("insert")
            return _paced(eef, vel, over_peg + [0.0, 0.0, CARRY_Z - nut[2]], remaining), CLOSE, rot
        if m.phase == "insert":
            if nut[2] < RELEASE_Z:
                m.go("release")
            # Aim past the release height so as not to slow down; slowly, so as not to catch.
            target = over_peg + [0.0, 0.0, RELEASE_Z - nut[2] - 0.03]
            return servo(eef, target, max_step=INSERT_STEP), CLOSE, rot
        # A zero rotation command holds the current orientation: the nut's turn is kept.
        if m.phase == "release":
            if m.steps >= RELEASE_STEPS:
                m.go("retreat")
                self.retreat_target = eef + [0.0, 0.0, RETREAT]
            return np.zeros(3), OPEN, np.zeros(3)
        return servo(eef, self.retreat_target), OPEN, np.zeros(3)
