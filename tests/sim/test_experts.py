import numpy as np
import pytest

from sim import TASKS, make_env
from sim.expert_eval import episode_seed, evaluate_expert, run_expert_episode
from sim.experts import PHASES, make_expert


@pytest.mark.parametrize("task_id", list(TASKS))
def test_expert_solves_seeded_episodes_with_known_phases(task_id: str) -> None:
    task = TASKS[task_id]
    env = make_env(task, cameras=())
    try:
        successes = 0
        for attempt in range(3):
            seed = episode_seed(0, list(TASKS).index(task_id), attempt)
            ok, steps = run_expert_episode(task, seed, env)
            successes += ok
            assert steps <= task.horizon
        # >= 90 % over 50 episodes is the slow test; 3 short ones must not all fail.
        assert successes >= 2

        expert = make_expert(task_id)
        obs = env.reset(7)
        expert.reset(env, obs, np.random.default_rng(7))
        phases = set()
        for _ in range(20):
            action, phase = expert.act(env, obs)
            assert action.shape == (7,) and np.all(np.abs(action) <= 1.0)
            phases.add(phase)
            obs, *_ = env.step(action)
        assert phases <= set(PHASES)
    finally:
        env.close()


def test_demos_are_reproducible_per_seed_and_differ_between_seeds() -> None:
    env = make_env(TASKS["lift"], cameras=())
    runs = []
    try:
        for seed in (1, 1, 2):
            expert = make_expert("lift")
            obs = env.reset(seed)
            expert.reset(env, obs, np.random.default_rng(seed))
            actions = []
            for _ in range(10):
                action, _ = expert.act(env, obs)
                actions.append(action)
                obs, *_ = env.step(action)
            runs.append(np.stack(actions))
    finally:
        env.close()
    np.testing.assert_array_equal(runs[0], runs[1])
    assert not np.allclose(runs[0], runs[2])


@pytest.mark.slow
@pytest.mark.parametrize("task_id", list(TASKS))
def test_expert_success_over_50_seeded_episodes(task_id: str) -> None:
    result = evaluate_expert(TASKS[task_id], list(TASKS).index(task_id), 50)
    assert result.success_rate >= 0.9, result
