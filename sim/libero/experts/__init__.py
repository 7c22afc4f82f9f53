"""Scripted experts for the LIBERO-Goal tasks, from privileged object and fixture poses."""

from __future__ import annotations

from collections.abc import Callable
from functools import partial

import numpy as np

from sim.errors import SimError
from sim.experts.base import Expert
from sim.libero.env import LiberoEnv
from sim.libero.experts.chain import ExpertChain
from sim.libero.experts.drawer import DRAWERS, DrawerExpert
from sim.libero.experts.fixtures import StoveKnobExpert
from sim.libero.experts.pick_place import PickPlace, PickPlaceExpert
from sim.libero.suites import suite_tasks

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

# Where the bottle's bottom centre goes on the rack (m from the site `wine_rack_1_top_region`,
# world frame). The site sits at the lip of the rack's upper shelf, which slopes 31 deg up
# toward -y; libero's `On` wants the bottle's origin within 2.2 cm of the shelf plane and 0-10
# cm upslope of the lip (the site's own z axis points upslope), touching the rack. Set down
# upright 4 cm upslope, the bottom's upslope edge lands on the shelf with the origin ~3 cm
# above the lip's height. The check holds from that touch on, so the episode ends with the
# bottle still in the hand (as LIBERO's own evaluation would end it).
RACK_SPOT = (0.0, -0.04, 0.03)

# The bowl starts in front of the top drawer: once the drawer is open, its front stands 1-2 cm
# from where the hand's far end (10 cm along the finger axis) must be to grip the rim, and no
# yaw of a rim grip clears it. So the bowl is first set aside, 7 cm further left (+y), where the
# hand's far end stays 2 cm clear of the open drawer, and 5 cm toward the robot, clear of the
# cream cheese (m from the bowl's start-region site). Nearer the robot than that, the arm
# cannot bring the hand down to the rim's grip height (measured at 11 cm toward it).
BOWL_ASIDE = (-0.05, 0.07, 0.003)
# The bowl's goal in the open top drawer, from the drawer's region site (which moves with the
# drawer): the floor is 2.7 cm under the site, and 1 cm out from the site's centre (+y) keeps
# the bowl (11 cm across) clear of the cabinet's front edge above the drawer's back half.
IN_TOP_DRAWER = (0.0, 0.01, -0.027)

PLATE_TOP = 0.016  # m, plate surface above the plate's origin
BURNER_TOP = 0.025  # m, burner surface above the cook-region site
CABINET_TOP = 0.001  # m, cabinet top above its top_side site


def _site(
    name: str, dz: float, offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
) -> Callable[[LiberoEnv], np.ndarray]:
    return lambda env: env.site_pos(name) + np.asarray(offset) + [0.0, 0.0, dz]


def _on_object(name: str, dz: float) -> Callable[[LiberoEnv], np.ndarray]:
    return lambda env: env.object_pos(name) + [0.0, 0.0, dz]


_PICK_PLACE: dict[str, PickPlace] = {
    "libero-goal.put-the-bowl-on-the-plate": PickPlace(
        BOWL, BOWL_GRASP, _on_object(PLATE, PLATE_TOP), regrasp=True
    ),
    "libero-goal.put-the-bowl-on-the-stove": PickPlace(
        BOWL, BOWL_GRASP, _site("flat_stove_1_cook_region", BURNER_TOP), regrasp=True
    ),
    "libero-goal.put-the-bowl-on-top-of-the-cabinet": PickPlace(
        BOWL, BOWL_GRASP, _site("wooden_cabinet_1_top_side", CABINET_TOP), regrasp=True
    ),
    "libero-goal.put-the-cream-cheese-in-the-bowl": PickPlace(
        CHEESE, CHEESE_GRASP, _on_object(BOWL, 0.01), drop=0.03, regrasp=True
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
    "libero-goal.put-the-wine-bottle-on-the-rack": PickPlace(
        BOTTLE,
        BOTTLE_GRASP,
        lambda env: env.site_pos("wine_rack_1_top_region") + RACK_SPOT,
        drop=0.0,
    ),
}

_FACTORIES: dict[str, Callable[[], Expert]] = {
    task: partial(PickPlaceExpert, spec) for task, spec in _PICK_PLACE.items()
}
_FACTORIES["libero-goal.turn-on-the-stove"] = StoveKnobExpert
_FACTORIES["libero-goal.open-the-top-drawer-and-put-the-bowl-inside"] = lambda: ExpertChain(
    PickPlaceExpert(
        PickPlace(
            BOWL,
            BOWL_GRASP,
            _site("main_table_akita_black_bowl_region", 0.0, BOWL_ASIDE),
            regrasp=True,
        )
    ),
    DrawerExpert(DRAWERS["top"]),
    PickPlaceExpert(
        PickPlace(
            BOWL,
            BOWL_GRASP,
            _site("wooden_cabinet_1_top_region", 0.0, IN_TOP_DRAWER),
            approach_high=True,
            regrasp=True,
        )
    ),
)
_FACTORIES["libero-goal.open-the-middle-drawer-of-the-cabinet"] = lambda: DrawerExpert(
    DRAWERS["middle"]
)

# Tasks that have an expert, in the suite's benchmark order.
EXPERT_TASKS = tuple(spec.id for spec in suite_tasks("libero-goal") if spec.id in _FACTORIES)


def make_libero_expert(task_id: str) -> Expert:
    """A fresh expert for a LIBERO task id."""
    try:
        factory = _FACTORIES[task_id]
    except KeyError:
        raise SimError(f"no scripted expert for LIBERO task {task_id!r}") from None
    return factory()


__all__ = ["EXPERT_TASKS", "make_libero_expert"]
