"""The LIBERO-Goal and LIBERO-Long suites as `TaskSpec`s, known without importing libero.

Task order is LIBERO's benchmark order (task order index 0, `libero_suite_task_map`), which the
paper's 10-stage streams follow. Instructions are derived from the task names exactly as
libero's `grab_language_from_filename` does (a test checks both against libero itself).

Ids are `<suite>.<libero task name>` with hyphens, e.g. `libero-goal.put-the-bowl-on-the-plate`:
stable, lowercase, usable in file names.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from sim.errors import SimError
from sim.tasks import TaskSpec

# LIBERO's evaluation budget (its eval config's `max_steps`, the same for every suite), in
# control steps at 20 Hz. OpenVLA-style evaluations use tighter limits (Goal 300, Long 520).
LIBERO_HORIZON = 600
# Zero-action steps after `set_init_state`, so that objects settle before the policy acts
# (LIBERO's own evaluation uses 5; 5-10 is the standard range).
WAIT_STEPS = 5
INIT_STATES_PER_TASK = 50

# LIBERO-Goal: one kitchen scene for all ten tasks, with these movable objects.
GOAL_OBJECTS = ("akita_black_bowl_1", "plate_1", "cream_cheese_1", "wine_bottle_1")

_GOAL = (
    "open_the_middle_drawer_of_the_cabinet",
    "put_the_bowl_on_the_stove",
    "put_the_wine_bottle_on_top_of_the_cabinet",
    "open_the_top_drawer_and_put_the_bowl_inside",
    "put_the_bowl_on_top_of_the_cabinet",
    "push_the_plate_to_the_front_of_the_stove",
    "put_the_cream_cheese_in_the_bowl",
    "turn_on_the_stove",
    "put_the_bowl_on_the_plate",
    "put_the_wine_bottle_on_the_rack",
)

# LIBERO-Long (libero_10): each task in its own scene; objects are that scene's movable objects
# (its bddl's `:objects`, in that order).
_LIVING_ROOM_2 = (
    "alphabet_soup_1",
    "cream_cheese_1",
    "tomato_sauce_1",
    "ketchup_1",
    "orange_juice_1",
    "milk_1",
    "butter_1",
    "basket_1",
)
_LONG: tuple[tuple[str, tuple[str, ...]], ...] = (
    (
        "LIVING_ROOM_SCENE2_put_both_the_alphabet_soup_and_the_tomato_sauce_in_the_basket",
        _LIVING_ROOM_2,
    ),
    (
        "LIVING_ROOM_SCENE2_put_both_the_cream_cheese_box_and_the_butter_in_the_basket",
        _LIVING_ROOM_2,
    ),
    (
        "KITCHEN_SCENE3_turn_on_the_stove_and_put_the_moka_pot_on_it",
        ("chefmate_8_frypan_1", "moka_pot_1"),
    ),
    (
        "KITCHEN_SCENE4_put_the_black_bowl_in_the_bottom_drawer_of_the_cabinet_and_close_it",
        ("akita_black_bowl_1", "wine_bottle_1"),
    ),
    (
        "LIVING_ROOM_SCENE5_put_the_white_mug_on_the_left_plate_and_put_the_yellow_and_white_mug"
        "_on_the_right_plate",
        ("porcelain_mug_1", "red_coffee_mug_1", "white_yellow_mug_1", "plate_1", "plate_2"),
    ),
    (
        "STUDY_SCENE1_pick_up_the_book_and_place_it_in_the_back_compartment_of_the_caddy",
        ("black_book_1", "white_yellow_mug_1"),
    ),
    (
        "LIVING_ROOM_SCENE6_put_the_white_mug_on_the_plate_and_put_the_chocolate_pudding_to_the"
        "_right_of_the_plate",
        ("porcelain_mug_1", "red_coffee_mug_1", "plate_1", "chocolate_pudding_1"),
    ),
    (
        "LIVING_ROOM_SCENE1_put_both_the_alphabet_soup_and_the_cream_cheese_box_in_the_basket",
        ("alphabet_soup_1", "cream_cheese_1", "tomato_sauce_1", "ketchup_1", "basket_1"),
    ),
    ("KITCHEN_SCENE8_put_both_moka_pots_on_the_stove", ("moka_pot_1", "moka_pot_2")),
    (
        "KITCHEN_SCENE6_put_the_yellow_and_white_mug_in_the_microwave_and_close_it",
        ("porcelain_mug_1", "white_yellow_mug_1"),
    ),
)


@dataclass(frozen=True)
class LiberoTaskSpec(TaskSpec):
    """A LIBERO task. `env_name` is libero's problem class; `objects` have `<name>_pos` keys.

    suite: our suite id ("libero-goal"); libero_suite: libero's ("libero_goal");
    name: libero's task name (its bddl and init-state file stem); index: benchmark position.
    """

    suite: str = ""
    libero_suite: str = ""
    name: str = ""
    index: int = 0
    wait_steps: int = WAIT_STEPS


def language_of(name: str) -> str:
    """libero's instruction for a task name (LIBERO-100 names drop their SCENE prefix)."""
    if name[0].isupper():
        name = name[name.find("SCENE") + (8 if "SCENE10" in name else 7) :]
    return " ".join(name.split("_"))


def task_id(suite: str, name: str) -> str:
    """`libero-goal.put-the-bowl-on-the-plate` from a suite id and a libero task name."""
    return f"{suite}.{re.sub(r'_', '-', name.lower())}"


def _spec(
    suite: str, libero_suite: str, index: int, name: str, objects: tuple[str, ...]
) -> LiberoTaskSpec:
    problem = "Libero_Tabletop_Manipulation" if suite == "libero-goal" else _problem_of(name)
    return LiberoTaskSpec(
        id=task_id(suite, name),
        env_name=problem,
        instruction=language_of(name),
        horizon=LIBERO_HORIZON,
        objects=objects,
        suite=suite,
        libero_suite=libero_suite,
        name=name,
        index=index,
    )


def _problem_of(name: str) -> str:
    """libero's problem class for a LIBERO-100 scene name (its bddl's `problem`)."""
    if name.startswith("KITCHEN"):
        return "Libero_Kitchen_Tabletop_Manipulation"
    if name.startswith("LIVING_ROOM"):
        return "Libero_Living_Room_Tabletop_Manipulation"
    return "Libero_Study_Tabletop_Manipulation"


SUITES: dict[str, tuple[LiberoTaskSpec, ...]] = {
    "libero-goal": tuple(
        _spec("libero-goal", "libero_goal", i, name, GOAL_OBJECTS) for i, name in enumerate(_GOAL)
    ),
    "libero-long": tuple(
        _spec("libero-long", "libero_10", i, name, objects)
        for i, (name, objects) in enumerate(_LONG)
    ),
}

# Read-only registry of every LIBERO task, in suite then benchmark order.
LIBERO_TASKS: dict[str, LiberoTaskSpec] = {
    spec.id: spec for specs in SUITES.values() for spec in specs
}


def suite_tasks(suite: str) -> tuple[LiberoTaskSpec, ...]:
    """The ten tasks of `suite` in benchmark order."""
    try:
        return SUITES[suite]
    except KeyError:
        raise SimError(f"unknown LIBERO suite {suite!r}; known: {', '.join(SUITES)}") from None


def get_libero_task(task: str) -> LiberoTaskSpec:
    """A task by id (`libero-goal.turn-on-the-stove`) or `<suite>:<index>` (`libero-goal:7`)."""
    if task in LIBERO_TASKS:
        return LIBERO_TASKS[task]
    suite, sep, index = task.partition(":")
    if sep and suite in SUITES and index.isdigit() and int(index) < len(SUITES[suite]):
        return SUITES[suite][int(index)]
    raise SimError(
        f"unknown LIBERO task {task!r}; use an id such as {next(iter(LIBERO_TASKS))!r} "
        "or <suite>:<index> (`sce-sim libero-tasks` lists them)"
    )
