"""The ten LIBERO-Goal tasks build, reset to their fixed initial states and render on the CPU.

Skipped without the LIBERO extra. Each task's environment takes ~8 s to build; three of the 50
initial states are checked per task here, all 50 in the slow test.
"""

import numpy as np
import pytest

pytest.importorskip(
    "libero", reason="the LIBERO extra is not installed (SCE_EXTRAS=libero scripts/setup.sh)"
)

from sim import CAMERAS, STATE_NAMES
from sim.libero import SUITES, load_init_states, make_libero_env
from sim.libero.suites import INIT_STATES_PER_TASK

GOAL = [spec.id for spec in SUITES["libero-goal"]]
IMAGE = 64


def _object_positions(env) -> np.ndarray:
    return np.stack([env.object_pos(name) for name in env.task.objects])


def _assert_settled_from(env, placed: np.ndarray) -> None:
    """The zero-action steps after `set_init_state` only let the objects settle.

    LIBERO's fixed states hold the objects a few centimetres above their supports (where the
    placement sampler put them); they drop onto them during the wait steps.
    """
    settled = _object_positions(env)
    np.testing.assert_allclose(settled[:, :2], placed[:, :2], atol=0.01)
    assert np.all(settled[:, 2] <= placed[:, 2] + 0.002)
    assert np.all(settled[:, 2] >= placed[:, 2] - 0.10)


@pytest.mark.parametrize("task_id", GOAL)
def test_goal_task_resets_to_fixed_states_and_renders(task_id: str) -> None:
    env = make_libero_env(task_id, image_size=IMAGE)
    try:
        assert env.init_states.shape[0] == INIT_STATES_PER_TASK
        for index in (0, 24, 49):
            # Where the fixed state puts the objects, before any physics step.
            env.set_sim_state(env.init_states[index])
            placed = _object_positions(env)
            obs = env.reset(index)
            assert env.init_index == index and env.steps == 0
            _assert_settled_from(env, placed)
            assert not env.success(), "no LIBERO-Goal task starts solved"
            assert obs.state.shape == (len(STATE_NAMES),)
            raw = env.raw._get_observations(force_update=True)
            for name, robosuite_name in CAMERAS.items():
                image = obs.images[name]
                assert image.shape == (IMAGE, IMAGE, 3) and image.dtype == np.uint8
                assert image.std() > 5, f"{name} rendered a blank image"
                # LIBERO renders bottom-row-first like robosuite; ours are top-row-first. A
                # re-render on llvmpipe may differ by a grey level in a few edge pixels.
                flipped = raw[f"{robosuite_name}_image"][::-1].astype(np.int16)
                assert np.abs(image - flipped).mean() < 0.5
                assert np.abs(image - flipped[::-1]).mean() > 5
        obs, _, done, info = env.step(np.zeros(7))
        assert not done and not info["success"] and env.steps == 1
    finally:
        env.close()


def test_agentview_has_the_table_at_the_bottom() -> None:
    # Orientation by content: the agentview camera looks at the robot across the table, so the
    # table (light wood) fills the image's lower half; upside down it would fill the upper half.
    env = make_libero_env(GOAL[8], cameras=("agentview",), image_size=IMAGE)
    try:
        image = env.reset(0).images["agentview"].astype(np.float64)
    finally:
        env.close()
    top, bottom = image[: IMAGE // 4].mean(), image[-IMAGE // 4 :].mean()
    assert bottom > top


def test_reset_is_reproducible_and_init_states_differ() -> None:
    env = make_libero_env(GOAL[8], cameras=())
    try:
        first = env.reset(3).state
        env.reset(4)
        np.testing.assert_array_equal(env.reset(3).state, first)
        states = load_init_states(env.task)
        assert not np.allclose(states[3], states[4])
    finally:
        env.close()


@pytest.mark.slow
@pytest.mark.parametrize("task_id", GOAL)
def test_goal_task_resets_to_all_50_fixed_states(task_id: str) -> None:
    env = make_libero_env(task_id, cameras=())
    try:
        for index in range(INIT_STATES_PER_TASK):
            env.set_sim_state(env.init_states[index])
            placed = _object_positions(env)
            env.reset(index)
            _assert_settled_from(env, placed)
            assert not env.success()
    finally:
        env.close()
