"""Closed-loop rollouts in the real lift environment (32 px, one camera, scripted experts)."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from evaluate.errors import EvaluateError
from evaluate.expert_policy import ExpertPolicy
from evaluate.policy import PolicyFactory
from evaluate.pool import EpisodeJob, run_jobs
from evaluate.rollout import run_episode
from evaluate.seeds import eval_seed
from sim import make_env
from sim.env import CONTROL_FREQ, SimEnv
from sim.observation import STATE_NAMES, Observation
from tests.evaluate.helpers import CAMERAS, IMAGE_SIZE, SMALL_EXPERT, small_expert


@pytest.fixture(scope="module")
def env() -> SimEnv:
    env = make_env("lift", cameras=CAMERAS, image_size=IMAGE_SIZE)
    yield env
    env.close()


class LoggingExpert(ExpertPolicy):
    """The expert, keeping the actions it took (to replay them as chunks)."""

    def __init__(self) -> None:
        super().__init__(cameras=CAMERAS, image_size=IMAGE_SIZE)
        self.actions: list[np.ndarray] = []

    def act(self, observation: Observation, task: str, instruction: str) -> np.ndarray:
        chunk = super().act(observation, task, instruction)
        self.actions.append(chunk[0])
        return chunk


class ReplayPolicy:
    """Replays a fixed action sequence as H-step chunks indexed by the observation's time:
    any off-by-one in the receding horizon would shift the actions and change the episode.
    Keeps the images it was shown."""

    cameras = CAMERAS
    image_size = IMAGE_SIZE
    state_names = STATE_NAMES

    def __init__(self, actions: np.ndarray, chunk: int) -> None:
        self.actions = actions
        self.chunk = chunk
        self.calls = 0
        self.seen: list[dict[str, np.ndarray]] = []

    def reset(self) -> None:
        self.calls = 0
        self.seen = []

    def act(self, observation: Observation, task: str, instruction: str) -> np.ndarray:
        self.calls += 1
        self.seen.append(observation.images)
        start = round(observation.time * CONTROL_FREQ)
        chunk = np.zeros((self.chunk, 7), np.float32)
        part = self.actions[start : start + self.chunk]
        chunk[: len(part)] = part
        return chunk

    def features(self, *args: object, **kwargs: object) -> dict[str, np.ndarray]:
        raise NotImplementedError


def test_expert_policy_solves_lift_episodes(env: SimEnv) -> None:
    results = list(
        run_jobs(
            PolicyFactory(Path("."), 0, loader=SMALL_EXPERT),
            [EpisodeJob("lift", e, eval_seed("lift", e)) for e in range(2)],
        )
    )
    assert [r.episode for r in results] == [0, 1]
    for result in results:
        assert result.success and 0 < result.steps < env.task.horizon
        assert result.replans == result.steps  # H = 1: one act per step


@pytest.mark.parametrize("chunk, exec_steps", [(5, None), (5, 2), (4, 3)])
def test_receding_horizon_replays_the_expert_exactly(
    env: SimEnv, chunk: int, exec_steps: int | None
) -> None:
    seed = eval_seed("lift", 5)
    expert = LoggingExpert()
    reference = run_episode(env, expert, seed, record=True)
    assert reference.success
    replay = ReplayPolicy(np.stack(expert.actions), chunk)
    rollout = run_episode(env, replay, seed, exec_steps=exec_steps, record=True)
    assert rollout.success and rollout.steps == reference.steps
    k = exec_steps or chunk
    assert rollout.replans == replay.calls == math.ceil(reference.steps / k)
    assert rollout.states is not None and reference.states is not None
    np.testing.assert_array_equal(rollout.states, reference.states)
    # tracked positions: eef then the cube, (steps + 1, 6)
    assert rollout.positions is not None and rollout.positions.shape == (rollout.steps + 1, 6)


def test_exec_steps_beyond_the_chunk_and_bad_chunks_are_refused(env: SimEnv) -> None:
    replay = ReplayPolicy(np.zeros((10, 7), np.float32), 4)
    with pytest.raises(EvaluateError, match="exec steps"):
        run_episode(env, replay, 0, exec_steps=5)
    replay.act = lambda *a: np.zeros((4, 6), np.float32)  # type: ignore[method-assign]
    with pytest.raises(EvaluateError, match="actions"):
        run_episode(env, replay, 0)


def test_max_steps_and_video(env: SimEnv, tmp_path: Path) -> None:
    replay = ReplayPolicy(np.zeros((200, 7), np.float32), 8)
    video = tmp_path / "videos" / "lift.mp4"
    rollout = run_episode(env, replay, eval_seed("lift", 0), max_steps=12, video=video)
    assert rollout.steps == 12 and not rollout.success and rollout.replans == 2
    capture = cv2.VideoCapture(str(video))
    frames = []
    while True:
        ok, frame = capture.read()
        if not ok:
            break
        frames.append(frame)
    assert len(frames) == 13  # the first observation and one after every step
    assert frames[0].shape == (IMAGE_SIZE, IMAGE_SIZE * len(CAMERAS), 3)
    assert not list(video.parent.glob(".*"))  # no temporary file left


def test_the_policy_sees_the_same_images_whether_or_not_every_step_is_drawn(
    tmp_path: Path,
) -> None:
    # A video draws every step; otherwise only the observations the policy replans from are.
    actions = np.random.default_rng(1).uniform(-1, 1, size=(40, 7)).astype(np.float32)
    with make_env("lift", cameras=CAMERAS, image_size=IMAGE_SIZE) as env:
        drawn_every_step = ReplayPolicy(actions, 8)
        run_episode(env, drawn_every_step, 3, max_steps=40, video=tmp_path / "every.mp4")
        drawn_to_replan = ReplayPolicy(actions, 8)
        rollout = run_episode(env, drawn_to_replan, 3, max_steps=40)
    assert rollout.replans == len(drawn_to_replan.seen) == len(drawn_every_step.seen) == 5
    for lazy, every in zip(drawn_to_replan.seen, drawn_every_step.seen, strict=True):
        assert list(lazy) == list(CAMERAS)
        for name in CAMERAS:
            np.testing.assert_array_equal(lazy[name], every[name])


def test_worker_processes_give_the_in_process_results(tmp_path: Path) -> None:
    jobs = [
        EpisodeJob("lift", e, eval_seed("lift", e), states=tmp_path / f"ep_{e}.npz")
        for e in range(2)
    ]
    factory = PolicyFactory(Path("."), 0, loader=SMALL_EXPERT)
    pooled = sorted(run_jobs(factory, jobs, workers=2), key=lambda r: r.episode)
    local = list(run_jobs(factory, [EpisodeJob(j.task, j.episode, j.seed) for j in jobs]))
    assert [(r.success, r.steps) for r in pooled] == [(r.success, r.steps) for r in local]
    with np.load(tmp_path / "ep_1.npz") as saved:
        assert saved["states"].shape[0] == pooled[1].steps + 1 and bool(saved["success"])
        assert saved["positions"].shape == (pooled[1].steps + 1, 6)


def test_a_loader_that_fails_in_a_worker_raises_instead_of_hanging() -> None:
    factory = PolicyFactory(Path("."), 0, loader="tests.evaluate.helpers:no_such_loader")
    jobs = [EpisodeJob("lift", e, eval_seed("lift", e)) for e in range(2)]
    with pytest.raises(EvaluateError, match="no_such_loader"):
        list(run_jobs(factory, jobs, workers=2))
    assert small_expert(Path("."), 0).chunk == 1
