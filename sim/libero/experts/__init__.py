"""Scripted experts for the LIBERO-Goal tasks, from privileged object and fixture poses.

Nine of the ten are the goal-driven expert (`goal.py`: the task's BDDL goal mapped onto the
primitives), which replaced the hand-written expert of each where it measured at least as good
over the same 10 fixed initial states (docs/LIBERO.md). The one left hand-written is "push the
plate to the front of the stove": the goal expert has no push that solves it yet, and the
hand-written one lifts and carries the plate (not a push; kept so that the task has demos).
"""

from __future__ import annotations

from functools import partial

from sim.errors import SimError
from sim.experts.base import Expert
from sim.libero.experts.goal import make_goal_expert
from sim.libero.experts.pick_place import PickPlace, PickPlaceExpert
from sim.libero.experts.scene import PLATE, PLATE_GRASP, STOVE_FRONT
from sim.libero.suites import get_libero_task, suite_tasks

# LIBERO-Goal tasks whose expert is the goal-driven one (measured: docs/LIBERO.md).
GOAL_DRIVEN = frozenset(
    {
        "libero-goal.open-the-middle-drawer-of-the-cabinet",
        "libero-goal.put-the-bowl-on-the-stove",
        "libero-goal.put-the-wine-bottle-on-top-of-the-cabinet",
        "libero-goal.open-the-top-drawer-and-put-the-bowl-inside",
        "libero-goal.put-the-bowl-on-top-of-the-cabinet",
        "libero-goal.put-the-cream-cheese-in-the-bowl",
        "libero-goal.turn-on-the-stove",
        "libero-goal.put-the-bowl-on-the-plate",
        "libero-goal.put-the-wine-bottle-on-the-rack",
    }
)

# "push" by its instruction, but the plate is lifted by its rim and carried over the cream
# cheese: a push from outside slides over the plate's low rim, and the push from inside the
# dish (tried, LIBERO.md) does not reach the goal. Not honest to the instruction; see LIBERO.md.
_CARRY_THE_PLATE = PickPlace(
    PLATE,
    PLATE_GRASP,
    lambda env: env.site_pos("main_table_stove_front_region") + STOVE_FRONT,
    drop=0.015,
    clearance=0.06,
)
_HAND_WRITTEN = {
    "libero-goal.push-the-plate-to-the-front-of-the-stove": partial(
        PickPlaceExpert, _CARRY_THE_PLATE
    ),
}

# Tasks that have an expert, in the suite's benchmark order.
EXPERT_TASKS = tuple(
    spec.id
    for spec in suite_tasks("libero-goal")
    if spec.id in GOAL_DRIVEN or spec.id in _HAND_WRITTEN
)


def make_libero_expert(task_id: str) -> Expert:
    """A fresh expert for a LIBERO task id."""
    if task_id in GOAL_DRIVEN:
        return make_goal_expert(get_libero_task(task_id))
    if task_id in _HAND_WRITTEN:
        return _HAND_WRITTEN[task_id]()
    raise SimError(f"no scripted expert for LIBERO task {task_id!r}")


__all__ = ["EXPERT_TASKS", "GOAL_DRIVEN", "make_libero_expert"]
