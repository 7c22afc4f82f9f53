"""When a placement counts: the hand has let go and the object rests where it is.

libero's `check_success` holds the moment its goal atoms hold, also while the hand still
carries the object there: a bottle lowered onto the rack passes while it is in the fingers
(measured with the old expert). An episode that ends then teaches a policy to stop before the
release. So a goal that places objects (its `On` and `In` atoms) counts only when each placed
object is released: the fingers are open, no part of the gripper touches it, and it is at
rest, and stays so with LIBERO's check holding for `SETTLE_STEPS` steps in a row: an object
that only stands while the hand is beside it (the bottle on the sloping rack, measured) topples
inside that window, or leans on a finger and so counts as touched. LIBERO's check itself is
evaluated as it is.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from sim.libero.bddl import Atom, In, On

# m between the Panda's finger pads (0 closed, 0.08 fully open). Every object the LIBERO-Goal
# experts hold leaves a gap under 3.5 cm (the bottle's neck the widest), so above 4 cm the
# fingers have opened past any grip.
OPENED_GAP = 0.04
# m/s of the object's centre of mass: slower than this it rests (a slide or a topple is faster).
AT_REST = 0.02
# Control steps (20 Hz) that LIBERO's check and the release must hold together: 0.5 s, in which
# a hand that retreats at the experts' speed is 5 cm or more away.
SETTLE_STEPS = 10


def placed_objects(goal: Iterable[Atom]) -> tuple[str, ...]:
    """The objects a goal places (first arguments of its `On` / `In` atoms), in goal order."""
    names: list[str] = []
    for atom in goal:
        if isinstance(atom, On | In) and atom.obj not in names:
            names.append(atom.obj)
    return tuple(names)


@dataclass(frozen=True)
class ReleaseState:
    """What the release check saw: the finger gap (m) and, per placed object, contact and speed."""

    gap: float
    touching: tuple[str, ...]
    moving: tuple[str, ...]

    @property
    def released(self) -> bool:
        return self.gap > OPENED_GAP and not self.touching and not self.moving


def release_state(raw: Any, objects: Iterable[str]) -> ReleaseState:
    """The release of `objects` in libero's robosuite environment `raw` (its current state)."""
    robot = raw.robots[0]
    fingers = raw.sim.data.qpos[robot._ref_gripper_joint_pos_indexes]
    # The Panda's two finger joints move in opposite directions from 0 (closed).
    gap = float(abs(fingers[0]) + abs(fingers[-1])) if len(fingers) > 1 else float(fingers[0])
    touching: list[str] = []
    moving: list[str] = []
    for name in objects:
        model = raw.objects_dict[name]
        if raw.check_contact(robot.gripper, model):
            touching.append(name)
        speed = np.linalg.norm(raw.sim.data.get_body_xvelp(model.root_body))
        if speed > AT_REST:
            moving.append(name)
    return ReleaseState(gap, tuple(touching), tuple(moving))
