"""Scripted LIBERO-Goal experts: short checks here, success over all 50 fixed states in slow.

Skipped without the LIBERO extra.
"""

import numpy as np
import pytest

pytest.importorskip(
    "libero", reason="the LIBERO extra is not installed (SCE_EXTRAS=libero scripts/setup.sh)"
)

from sim import SimError
from sim.experts import PHASES
from sim.libero import get_libero_task, make_libero_env
from sim.libero.expert_eval import evaluate_libero_expert, run_libero_expert_episode
from sim.libero.experts import EXPERT_TASKS, make_libero_expert


@pytest.mark.parametrize("task_id", EXPERT_TASKS)
def test_expert_solves_two_fixed_states_with_known_phases(task_id: str) -> None:
    env = make_libero_env(task_id, cameras=())
    try:
        successes = 0
        for index in (0, 25):
            ok, steps = run_libero_expert_episode(env, index)
            successes += ok
            assert steps <= env.task.horizon
        # >= 90 % over all 50 states is the slow test; two must not both fail.
        assert successes >= 1

        expert = make_libero_expert(task_id)
        obs = env.reset(7)
        expert.reset(env, obs, np.random.default_rng(7))
        phases = set()
        for _ in range(30):
            action, phase = expert.act(env, obs)
            assert action.shape == (7,) and np.all(np.abs(action) <= 1.0)
            phases.add(phase)
            obs, *_ = env.step(action)
        assert phases <= set(PHASES)
    finally:
        env.close()


def test_unknown_task_has_no_expert() -> None:
    with pytest.raises(SimError, match="no scripted expert"):
        make_libero_expert("libero-goal.nope")


# The plate's expert still lifts and carries the plate, and under the release check it solves
# 27/50 (docs/LIBERO.md, issue 26): a known miss, kept visible rather than dropped.
PUSH_TASK = "libero-goal.push-the-plate-to-the-front-of-the-stove"
OVER_50_STATES = [
    pytest.param(task, marks=pytest.mark.xfail(strict=True, reason="no honest push yet: 27/50"))
    if task == PUSH_TASK else task
    for task in EXPERT_TASKS
]


@pytest.mark.slow
@pytest.mark.parametrize("task_id", OVER_50_STATES)
def test_expert_success_over_the_50_fixed_initial_states(task_id: str) -> None:
    result = evaluate_libero_expert(get_libero_task(task_id))
    print(
        f"{task_id}: {result.successes}/{result.episodes}, mean length "
        f"{result.mean_length:.0f} steps, {result.seconds:.0f} s"
    )
    assert result.success_rate >= 0.9, result


def test_drawer_grip_points_the_hand_into_the_drawer_front() -> None:
    from sim.libero.experts.drawer import OUT, level_grasp_rotation

    for roll in (0.0, np.deg2rad(-45.0)):
        rot = level_grasp_rotation(roll)
        np.testing.assert_allclose(rot.T @ rot, np.eye(3), atol=1e-12)
        assert np.linalg.det(rot) == pytest.approx(1.0)
        np.testing.assert_allclose(rot[:, 2], -OUT)  # pointing into the front (-y)
        assert rot[2, 1] == pytest.approx(np.cos(roll))  # fingers off vertical by the roll


def test_chain_hands_over_when_a_stage_is_finished() -> None:
    from sim.libero.experts.chain import ExpertChain

    class Stage:
        def __init__(self, name: str, steps: int) -> None:
            self.name, self.steps = name, steps

        def reset(self, env, obs, rng) -> None:
            self.done, self.planned = 0, 0

        def plan(self, env, obs) -> None:
            self.planned += 1

        @property
        def finished(self) -> bool:
            return self.done >= self.steps

        def act(self, env, obs):
            self.done += 1
            return np.zeros(7), self.name

    first, second = Stage("approach", 2), Stage("pull", 1)
    chain = ExpertChain(first, second)  # type: ignore[arg-type]
    chain.reset(None, None, np.random.default_rng(0))  # type: ignore[arg-type]
    phases = [chain.act(None, None)[1] for _ in range(5)]  # type: ignore[arg-type]
    assert phases == ["approach", "approach", "pull", "pull", "pull"]
    assert second.planned == 1 and chain.stage == 1
