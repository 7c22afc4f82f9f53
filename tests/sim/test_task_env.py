"""`sim.task_env`: one entry point from a task id to its spec, environment and expert."""

from __future__ import annotations

import importlib.util

import pytest

from sim import SimEnv, SimError
from sim.experts.lift import LiftExpert
from sim.task_env import is_libero_task, make_task_env, make_task_expert, resolve_task

HAS_LIBERO = importlib.util.find_spec("libero") is not None
NEEDS_LIBERO = pytest.mark.skipif(
    not HAS_LIBERO,
    reason="the LIBERO extra is not installed (SCE_EXTRAS=libero scripts/setup.sh)",
)
STOVE = "libero-goal.turn-on-the-stove"


def test_ids_resolve_to_their_suite() -> None:
    assert resolve_task("lift").env_name == "Lift"
    assert resolve_task(STOVE).horizon == 600
    assert resolve_task("libero-goal:7").id == STOVE
    assert [is_libero_task(t) for t in ("lift", STOVE, "libero-goal:7", "libero-goal")] == [
        False,
        True,
        True,
        True,
    ]
    with pytest.raises(SimError, match=r"unknown task 'nope'.*lift.*libero-tasks"):
        resolve_task("nope")
    with pytest.raises(SimError, match="unknown LIBERO task"):
        resolve_task("libero-goal:10")


def test_robosuite_tasks_get_the_robosuite_env_and_expert() -> None:
    env = make_task_env("lift", cameras=())
    try:
        assert type(env) is SimEnv and env.task.id == "lift"
    finally:
        env.close()
    assert isinstance(make_task_expert("lift"), LiftExpert)


@NEEDS_LIBERO
def test_libero_tasks_get_libero_env_and_expert() -> None:
    from sim.libero import LiberoEnv
    from sim.libero.experts.fixtures import StoveKnobExpert

    env = make_task_env("libero-goal:7", cameras=("agentview",), image_size=32)
    try:
        assert isinstance(env, LiberoEnv) and env.task.id == STOVE
        assert env.reset(3).images["agentview"].shape == (32, 32, 3)
        assert env.init_index == 3
    finally:
        env.close()
    assert isinstance(make_task_expert(STOVE), StoveKnobExpert)
