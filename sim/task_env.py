"""Any task id to its spec, environment and expert: the robosuite suite (`sim.tasks`) or LIBERO.

Consumers that only hold a task id (the evaluator, the analyses) build environments through
here, so a run trained on LIBERO shards is evaluated in LIBERO's own environments. Nothing here
imports libero until a LIBERO environment is built.
"""

from __future__ import annotations

from collections.abc import Sequence

from sim.env import SimEnv, make_env
from sim.errors import SimError
from sim.experts import Expert, make_expert
from sim.libero.suites import LIBERO_TASKS, SUITES, get_libero_task
from sim.render import RenderMode, RenderSettings
from sim.tasks import TASKS, TaskSpec


def is_libero_task(task: str) -> bool:
    """True for a LIBERO task id, `<suite>:<index>` or a LIBERO suite name."""
    return task in LIBERO_TASKS or task in SUITES or task.partition(":")[0] in SUITES


def resolve_task(task: str) -> TaskSpec:
    """The spec of a robosuite or LIBERO task id, or a one-line error naming both lists."""
    if task in TASKS:
        return TASKS[task]
    if is_libero_task(task):
        return get_libero_task(task)
    known = ", ".join(TASKS)
    raise SimError(
        f"unknown task {task!r}; known tasks: {known}, and the LIBERO ids of `sce-sim libero-tasks`"
    )


def make_task_env(
    task: str | TaskSpec,
    cameras: Sequence[str] = ("agentview", "eye_in_hand"),
    image_size: int = 84,
    seed: int = 0,
    render: RenderMode | RenderSettings = "cheap",
    state: str = "robot",
) -> SimEnv:
    """`make_env` for robosuite tasks, `make_libero_env` for LIBERO ones (same arguments).

    state: "robot" or "robot+objects" (robosuite tasks only: LIBERO has no object state here).
    """
    spec = resolve_task(task) if isinstance(task, str) else task
    if spec.id in LIBERO_TASKS:
        if state != "robot":
            raise SimError(f"{spec.id}: LIBERO environments observe the robot state only")
        from sim.libero.env import make_libero_env

        return make_libero_env(spec.id, cameras, image_size, seed, render)
    return make_env(spec, cameras, image_size, seed, render, state)


def make_task_expert(task: str) -> Expert:
    """A fresh scripted expert for a robosuite or LIBERO task id."""
    spec = resolve_task(task)
    if spec.id in LIBERO_TASKS:
        from sim.libero.experts import make_libero_expert

        return make_libero_expert(spec.id)
    return make_expert(spec.id)
