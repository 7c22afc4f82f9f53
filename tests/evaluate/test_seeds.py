"""Evaluation seeds: fixed per task id and episode, disjoint from the recorder's seeds."""

from __future__ import annotations

import pytest

from evaluate.errors import EvaluateError
from evaluate.seeds import eval_seed
from sim.expert_eval import episode_seed
from sim.tasks import TASKS


def test_seeds_depend_on_the_task_id_not_its_position() -> None:
    assert eval_seed("stack", 3) == eval_seed("stack", 3)
    # Known value: a change of the scheme would silently change every stored evaluation.
    assert eval_seed("lift", 0) == 3_335_830_000
    assert eval_seed("lift", 7) - eval_seed("lift", 0) == 7
    seeds = {eval_seed(task, episode) for task in TASKS for episode in range(50)}
    assert len(seeds) == len(TASKS) * 50  # no task shares a seed with another


def test_seeds_are_disjoint_from_the_recorder_and_fit_numpy() -> None:
    recorder_max = episode_seed(2998, len(TASKS), 10_006)
    for task in TASKS:
        for episode in (0, 9_999):
            seed = eval_seed(task, episode)
            assert recorder_max < seed < 2**32


def test_episode_index_is_bounded() -> None:
    with pytest.raises(EvaluateError):
        eval_seed("lift", 10_000)


def test_libero_episode_i_starts_from_fixed_initial_state_i() -> None:
    """A LIBERO environment starts from state `seed % 50`: episode i is state i, for any task,
    so a method, stage or run is always evaluated on the same states, none of them repeated."""
    from sim.libero.suites import INIT_STATES_PER_TASK, SUITES

    for spec in SUITES["libero-goal"]:
        states = [eval_seed(spec.id, i) % INIT_STATES_PER_TASK for i in range(60)]
        assert states == [i % INIT_STATES_PER_TASK for i in range(60)]
