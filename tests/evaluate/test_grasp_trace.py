"""The grasp trace follows a real rollout: the scripted expert on lift reaches the cube,
closes once near it and lifts it; a policy that never closes is traced as such."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from evaluate.expert_policy import ExpertPolicy
from evaluate.grasp_trace import format_trace, main, trace_episode
from sim.env import SimEnv, make_env
from sim.observation import Observation
from tests.evaluate.helpers import CAMERAS, IMAGE_SIZE


@pytest.fixture(scope="module")
def lift_env() -> Iterator[SimEnv]:
    env = make_env("lift", cameras=CAMERAS, image_size=IMAGE_SIZE)
    yield env
    env.close()


def test_the_expert_closes_near_the_cube_and_moves_it(lift_env: SimEnv) -> None:
    trace = trace_episode(lift_env, ExpertPolicy(CAMERAS, IMAGE_SIZE), seed=3)
    assert trace.success and trace.steps == len(trace.replans)  # the expert replans every step
    assert trace.first_close is not None
    at_close = trace.replans[trace.first_close]
    assert np.linalg.norm(at_close.offset) < 0.02  # it closes only once at the cube
    assert all(r.gripper_commands[0] < 0 for r in trace.replans[: trace.first_close])
    assert trace.nearest_m < 0.02 and trace.object_moved_m > 0.012  # lifted until the check held
    lines = format_trace(trace, replans=3)
    assert lines[0].startswith("seed 3: success") and len(lines) == 4


class _NeverCloses(ExpertPolicy):
    """The expert's moves with the gripper held open: it reaches and cannot lift."""

    def act(self, observation: Observation, task: str, instruction: str) -> np.ndarray:
        action = super().act(observation, task, instruction)
        action[:, 6] = -1.0
        return action


def test_a_policy_that_never_closes_is_traced_as_such(lift_env: SimEnv) -> None:
    trace = trace_episode(lift_env, _NeverCloses(CAMERAS, IMAGE_SIZE), seed=3)
    assert not trace.success and trace.first_close is None
    assert trace.steps == lift_env.task.horizon  # it ran out its horizon


def test_the_command_line_traces_the_given_seeds(capsys: pytest.CaptureFixture[str]) -> None:
    main(["unused-run", "--stage", "0", "--task", "lift", "--seeds", "1,2", "--replans", "0",
          "--policy-loader", "evaluate.expert_policy:load_expert_policy"])
    lines = capsys.readouterr().out.splitlines()
    assert [line.split(":")[0] for line in lines] == ["seed 1", "seed 2"]
