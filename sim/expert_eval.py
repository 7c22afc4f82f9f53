"""Measure a scripted expert: success rate and episode length over seeded episodes."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.env import SimEnv, make_env
from sim.experts import Expert, make_expert
from sim.tasks import TaskSpec


@dataclass(frozen=True)
class ExpertResult:
    task: str
    episodes: int
    successes: int
    mean_length: float  # control steps of the successful episodes

    @property
    def success_rate(self) -> float:
        return self.successes / self.episodes


def episode_seed(base_seed: int, task_index: int, attempt: int) -> int:
    """Seed of one attempt: distinct per task and attempt, reproducible from `base_seed`."""
    return base_seed * 1_000_003 + task_index * 10_007 + attempt


def run_expert_episode(
    task: TaskSpec, env_seed: int, env: SimEnv | None = None
) -> tuple[bool, int]:
    """One state-only expert episode; returns (success, steps)."""
    own = env is None
    env = env or make_env(task, cameras=(), seed=env_seed)
    try:
        return expert_rollout(env, make_expert(task.id), env_seed)
    finally:
        if own:
            env.close()


def expert_rollout(env: SimEnv, expert: Expert, seed: int) -> tuple[bool, int]:
    """`expert` from `env.reset(seed)` until success or the task's horizon: (success, steps).

    The expert's noise generator is seeded with `seed` too, so an episode is reproducible.
    """
    obs = env.reset(seed)
    expert.reset(env, obs, np.random.default_rng(seed))
    for _ in range(env.task.horizon):
        action, _ = expert.act(env, obs)
        obs, _, done, info = env.step(action)
        if done:
            return bool(info["success"]), env.steps
    return False, env.steps


def evaluate_expert(
    task: TaskSpec, task_index: int, episodes: int, base_seed: int = 0
) -> ExpertResult:
    """Success over `episodes` seeded episodes, reusing one environment."""
    env = make_env(task, cameras=(), seed=base_seed)
    lengths: list[int] = []
    try:
        for attempt in range(episodes):
            ok, steps = run_expert_episode(task, episode_seed(base_seed, task_index, attempt), env)
            if ok:
                lengths.append(steps)
    finally:
        env.close()
    mean = float(np.mean(lengths)) if lengths else float("nan")
    return ExpertResult(task.id, episodes, len(lengths), mean)
