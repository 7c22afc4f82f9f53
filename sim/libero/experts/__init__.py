"""Scripted experts for the LIBERO-Goal tasks, from privileged object and fixture poses."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from sim.errors import SimError
from sim.experts.base import Expert
from sim.libero.env import LiberoEnv
from sim.libero.experts.fixtures import StoveKnobExpert
from sim.libero.experts.pick_place import PickPlace, PickPlaceExpert

BOWL = "akita_black_bowl_1"
PLATE = "plate_1"
CHEESE = "cream_cheese_1"
BOTTLE = "wine_bottle_1"

# Grip sites relative to each object's origin (its bottom centre; the cream cheese's centre).
# The bowl is held by its rim wall, the fingers across it along world y; the bottle by its neck.
BOWL_GRASP = (0.0, 0.048, 0.038)
CHEESE_GRASP = (0.0, 0.0, 0.003)
BOTTLE_GRASP = (0.0, 0.0, 0.125)
# The plate by its rim wall on the robot's left (+y), like the bowl: on its right the hand
# would hit the cabinet.
PLATE_GRASP = (0.0, 0.06, 0.012)
# The plate's goal inside the stove-front region (m from its centre, within its 4 cm half size):
# toward the stove's far side, so that the plate clears the cream cheese in front of it.
STOVE_FRONT = (0.0, 0.025, 0.0)

PLATE_TOP = 0.016  # m, plate surface above the plate's origin
BURNER_TOP = 0.025  # m, burner surface above the cook-region site
CABINET_TOP = 0.001  # m, cabinet top above its top_side site


def _site(name: str, dz: float) -> Callable[[LiberoEnv], np.ndarray]:
    return lambda env: env.site_pos(name) + [0.0, 0.0, dz]


def _on_object(name: str, dz: float) -> Callable[[LiberoEnv], np.ndarray]:
    return lambda env: env.object_pos(name) + [0.0, 0.0, dz]


_PICK_PLACE: dict[str, PickPlace] = {
    "libero-goal.put-the-bowl-on-the-plate": PickPlace(
        BOWL, BOWL_GRASP, _on_object(PLATE, PLATE_TOP)
    ),
    "libero-goal.put-the-bowl-on-the-stove": PickPlace(
        BOWL, BOWL_GRASP, _site("flat_stove_1_cook_region", BURNER_TOP)
    ),
    "libero-goal.put-the-bowl-on-top-of-the-cabinet": PickPlace(
        BOWL, BOWL_GRASP, _site("wooden_cabinet_1_top_side", CABINET_TOP)
    ),
    "libero-goal.put-the-cream-cheese-in-the-bowl": PickPlace(
        CHEESE, CHEESE_GRASP, _on_object(BOWL, 0.01), drop=0.03
    ),
    # "push" by its instruction: a pure push cannot route the plate around the cream cheese
    # within the arm's reach, so the plate is lifted by its rim and carried over it.
    "libero-goal.push-the-plate-to-the-front-of-the-stove": PickPlace(
        PLATE,
        PLATE_GRASP,
        lambda env: env.site_pos("main_table_stove_front_region") + STOVE_FRONT,
        drop=0.015,
        clearance=0.06,
    ),
    "libero-goal.put-the-wine-bottle-on-top-of-the-cabinet": PickPlace(
        BOTTLE, BOTTLE_GRASP, _site("wooden_cabinet_1_top_side", CABINET_TOP), drop=0.01
    ),
}

_FACTORIES: dict[str, Callable[[], Expert]] = {
    task: (lambda spec=spec: PickPlaceExpert(spec)) for task, spec in _PICK_PLACE.items()
}
_FACTORIES["libero-goal.turn-on-the-stove"] = StoveKnobExpert

# Tasks that have an expert, in benchmark order of the suite.
EXPERT_TASKS = tuple(_FACTORIES)


def make_libero_expert(task_id: str) -> Expert:
    """A fresh expert for a LIBERO task id."""
    try:
        factory = _FACTORIES[task_id]
    except KeyError:
        raise SimError(f"no scripted expert for LIBERO task {task_id!r}") from None
    return factory()


__all__ = ["EXPERT_TASKS", "make_libero_expert"]
