"""The task suite: robosuite environments with a stable id, an instruction, a horizon.

Tasks share skills on purpose (reach, grasp, lift, carry, place/insert, release, pull), which is
what makes skill reuse across a continual-learning stream measurable.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from sim.errors import SimError


@dataclass(frozen=True)
class TaskSpec:
    """A task: `id` is stable forever (it names files, stages and results).

    env_name/env_kwargs: the robosuite environment. horizon: control steps allowed (20 Hz).
    objects: names of the task's movable objects, in the order the expert handles them.
    """

    id: str
    env_name: str
    instruction: str
    horizon: int
    objects: tuple[str, ...]
    env_kwargs: dict[str, Any] = field(default_factory=dict)


_SPECS = (
    TaskSpec("lift", "Lift", "pick up the red cube", 150, ("cube",)),
    TaskSpec("stack", "Stack", "stack the red cube on the green cube", 250, ("cubeA", "cubeB")),
    TaskSpec("pick-place-can", "PickPlaceCan", "put the can in its bin", 400, ("Can",)),
    TaskSpec("pick-place-milk", "PickPlaceMilk", "put the milk carton in its bin", 400, ("Milk",)),
    TaskSpec("pick-place-bread", "PickPlaceBread", "put the bread in its bin", 400, ("Bread",)),
    TaskSpec(
        "pick-place-cereal", "PickPlaceCereal", "put the cereal box in its bin", 400, ("Cereal",)
    ),
    TaskSpec(
        "nut-assembly-round",
        "NutAssemblyRound",
        "put the round nut on the round peg",
        400,
        ("RoundNut",),
    ),
    TaskSpec(
        "nut-assembly-square",
        "NutAssemblySquare",
        "put the square nut on the square peg",
        400,
        ("SquareNut",),
    ),
    TaskSpec("door", "Door", "open the door", 300, ("handle",), {"use_latch": False}),
)

# Read-only registry, in the default stream order.
TASKS: dict[str, TaskSpec] = {spec.id: spec for spec in _SPECS}


def get_task(task_id: str) -> TaskSpec:
    """The spec for `task_id`, or a one-line error listing the known ids."""
    try:
        return TASKS[task_id]
    except KeyError:
        known = ", ".join(TASKS)
        raise SimError(f"unknown task {task_id!r}; known tasks: {known}") from None


def parse_task_list(text: str) -> list[TaskSpec]:
    """Comma-separated task ids ("all" for the whole suite) -> specs, in the given order."""
    if text.strip() == "all":
        return list(TASKS.values())
    ids = [part.strip() for part in text.split(",") if part.strip()]
    if not ids:
        raise SimError("no task given; pass e.g. --tasks lift,stack or --tasks all")
    return [get_task(task_id) for task_id in ids]
