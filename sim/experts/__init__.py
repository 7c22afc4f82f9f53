"""Scripted experts, one per task, chosen by task id."""

from __future__ import annotations

from collections.abc import Callable

from sim.errors import SimError
from sim.experts.base import PHASES, Expert, ScriptedExpert
from sim.experts.door import DoorExpert
from sim.experts.lift import LiftExpert
from sim.experts.nut_assembly import NutAssemblyExpert
from sim.experts.pick_place import PickPlaceExpert
from sim.experts.stack import StackExpert

_FACTORIES: dict[str, Callable[[], Expert]] = {
    "lift": LiftExpert,
    "stack": StackExpert,
    "pick-place-can": lambda: PickPlaceExpert("Can"),
    "pick-place-milk": lambda: PickPlaceExpert("Milk"),
    "pick-place-bread": lambda: PickPlaceExpert("Bread"),
    "pick-place-cereal": lambda: PickPlaceExpert("Cereal"),
    "nut-assembly-round": lambda: NutAssemblyExpert("RoundNut"),
    "nut-assembly-square": lambda: NutAssemblyExpert("SquareNut"),
    "door": DoorExpert,
}


def make_expert(task_id: str) -> Expert:
    """A fresh expert for `task_id`."""
    try:
        factory = _FACTORIES[task_id]
    except KeyError:
        raise SimError(f"no scripted expert for task {task_id!r}") from None
    return factory()


__all__ = ["PHASES", "Expert", "ScriptedExpert", "make_expert"]
