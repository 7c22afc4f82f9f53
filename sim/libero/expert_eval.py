"""Measure a LIBERO expert over the task's fixed initial states (LIBERO's protocol)."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sim.expert_eval import expert_rollout
from sim.experts.base import Expert
from sim.libero.env import LiberoEnv, make_libero_env
from sim.libero.experts import make_libero_expert
from sim.libero.suites import LiberoTaskSpec


@dataclass(frozen=True)
class LiberoExpertResult:
    """Successes over the initial states tried; lengths in control steps (20 Hz)."""

    task: str
    episodes: int
    successes: int
    mean_length: float  # control steps of the successful episodes
    seconds: float  # wall time of all episodes (state only, no cameras)
    failed_states: tuple[int, ...]

    @property
    def success_rate(self) -> float:
        return self.successes / self.episodes


# A fresh expert for a task (default: `make_libero_expert` of its id).
ExpertFactory = Callable[[LiberoTaskSpec], Expert]


def _default_expert(task: LiberoTaskSpec) -> Expert:
    return make_libero_expert(task.id)


def run_libero_expert_episode(
    env: LiberoEnv, init_index: int, make: ExpertFactory = _default_expert
) -> tuple[bool, int]:
    """One expert episode from fixed initial state `init_index`; returns (success, steps)."""
    return expert_rollout(env, make(env.task), init_index)


def evaluate_libero_expert(
    task: LiberoTaskSpec,
    init_states: range | None = None,
    make: ExpertFactory = _default_expert,
) -> LiberoExpertResult:
    """Success over `init_states` (default: all 50), reusing one state-only environment.

    make: the expert for each episode (default: the task's registered one).
    """
    env = make_libero_env(task, cameras=())
    indices = init_states if init_states is not None else range(len(env.init_states))
    lengths: list[int] = []
    failed: list[int] = []
    start = time.perf_counter()
    try:
        for index in indices:
            ok, steps = run_libero_expert_episode(env, index, make)
            (lengths if ok else failed).append(steps if ok else index)
    finally:
        env.close()
    mean = float(np.mean(lengths)) if lengths else float("nan")
    return LiberoExpertResult(
        task.id, len(indices), len(lengths), mean, time.perf_counter() - start, tuple(failed)
    )
