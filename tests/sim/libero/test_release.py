"""Success after the release: a placement counts once the fingers are open, off the object,
and it rests there (LIBERO's own check holding throughout `SETTLE_STEPS` steps)."""

import importlib.util

import numpy as np
import pytest

from sim.libero.bddl import In, On, Open, TurnOn
from sim.libero.release import OPENED_GAP, SETTLE_STEPS, placed_objects

needs_libero = pytest.mark.skipif(
    importlib.util.find_spec("libero") is None,
    reason="the LIBERO extra is not installed (SCE_EXTRAS=libero scripts/setup.sh)",
)


def test_placed_objects_are_the_first_arguments_of_on_and_in() -> None:
    goal = (Open("d"), In("bowl", "d"), On("pot", "stove"), TurnOn("stove"), On("bowl", "x"))
    assert placed_objects(goal) == ("bowl", "pot")
    assert placed_objects((Open("d"),)) == ()


def _trace(task: str, release_check: bool, index: int = 0) -> list[tuple[bool, bool, object]]:
    """Per step of one expert episode: (env.success(), libero's bare check, release state)."""
    from sim.libero import make_libero_env
    from sim.libero.experts import make_libero_expert
    from sim.libero.release import release_state

    env = make_libero_env(task, cameras=(), release_check=release_check)
    try:
        obs = env.reset(index)
        expert = make_libero_expert(env.task.id)
        expert.reset(env, obs, np.random.default_rng(index))
        trace = []
        for _ in range(env.task.horizon):
            action, _ = expert.act(env, obs)
            obs, _, done, info = env.step(action)
            bare = bool(env.wrapper.check_success())
            trace.append((bool(info["success"]), bare, release_state(env.raw, env.placed)))
            if done:
                break
        return trace
    finally:
        env.close()


@needs_libero
def test_bowl_on_plate_succeeds_only_after_the_release() -> None:
    task = "libero-goal.put-the-bowl-on-the-plate"
    held = _trace(task, release_check=False)
    released = _trace(task, release_check=True)
    # libero's bare check ends the episode before the release is done (fingers still closed
    # on the bowl, or it still moving)...
    assert held[-1][0] and not held[-1][2].released
    # ...the release check only once the hand has let go and the bowl rests on the plate.
    assert released[-1][0] and len(released) > len(held)
    assert not any(success for success, _, _ in released[:-1])
    tail = released[-SETTLE_STEPS:]
    assert all(bare and state.released for _, bare, state in tail)
    assert tail[-1][2].gap > OPENED_GAP


@needs_libero
def test_the_release_is_counted_once_per_step() -> None:
    from sim.libero import make_libero_env
    from sim.libero.experts import make_libero_expert
    from sim.libero.release import release_state

    env = make_libero_env("libero-goal:8", cameras=())
    try:
        obs = env.reset(0)
        expert = make_libero_expert(env.task.id)
        expert.reset(env, obs, np.random.default_rng(0))
        streak, first = 0, None
        for _ in range(env.task.horizon):
            action, _ = expert.act(env, obs)
            obs, _, done, _ = env.step(action)
            holds = env.wrapper.check_success() and release_state(env.raw, env.placed).released
            streak = streak + 1 if holds else 0
            if streak == 1 and first is None:
                first = env.steps
                # Asked again and again within this step (the evaluator asks once more at the
                # end of an episode), the settled count must not advance.
                assert not any(env.success() for _ in range(2 * SETTLE_STEPS))
            if done:
                break
        assert first is not None and env.success()
        assert env.steps == first + SETTLE_STEPS - 1
    finally:
        env.close()


@needs_libero
@pytest.mark.parametrize(
    "task",
    [
        "libero-goal.put-the-wine-bottle-on-the-rack",
        "libero-goal.push-the-plate-to-the-front-of-the-stove",
    ],
)
def test_rack_and_push_succeed_after_the_release(task: str) -> None:
    from sim.libero import make_libero_env
    from sim.libero.experts import make_libero_expert
    from sim.libero.release import release_state

    env = make_libero_env(task, cameras=())
    try:
        obs = env.reset(0)
        expert = make_libero_expert(env.task.id)
        expert.reset(env, obs, np.random.default_rng(0))
        trace = []
        for _ in range(env.task.horizon):
            action, _ = expert.act(env, obs)
            obs, _, done, info = env.step(action)
            trace.append((env.wrapper.check_success(), release_state(env.raw, env.placed)))
            if done:
                break
        assert info["success"]
        # The last SETTLE_STEPS steps: libero's check held with the object let go and at rest.
        assert all(bare and state.released for bare, state in trace[-SETTLE_STEPS:])
        # And it stays: the hand goes on retreating, the object stays where libero wants it.
        for _ in range(40):
            action, _ = expert.act(env, obs)
            obs, *_ = env.step(action)
        assert env.wrapper.check_success()
        assert release_state(env.raw, env.placed).touching == ()
    finally:
        env.close()
