"""The scripted experts as a `ChunkPolicy`: an upper-bound reference that runs through exactly
the evaluation code a checkpoint does (`sce-eval RUN_DIR --policy-loader
evaluate.expert_policy:load_expert_policy`), and a cheap policy for tests and benchmarks.

An expert reads privileged object poses, so it is `EnvAware`; it replans every step (H = 1).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from evaluate.errors import EvaluateError
from sim.env import SimEnv
from sim.experts import Expert
from sim.observation import STATE_NAMES, Observation
from sim.task_env import make_task_expert


class ExpertPolicy:
    """The scripted experts (robosuite and LIBERO) behind the chunk-policy protocol (one
    action per chunk)."""

    chunk = 1
    state_names = STATE_NAMES  # the experts read privileged poses from the env, not the state

    def __init__(
        self, cameras: tuple[str, ...] = ("agentview", "eye_in_hand"), image_size: int = 84
    ) -> None:
        self.cameras = cameras
        self.image_size = image_size
        self._env: SimEnv | None = None
        self._expert: Expert | None = None

    def reset(self) -> None:
        self._env = None
        self._expert = None

    def attach(self, env: SimEnv, observation: Observation, seed: int) -> None:
        self._env = env
        self._expert = make_task_expert(env.task.id)
        # The same noise stream the recorder gives a demo of this seed.
        self._expert.reset(env, observation, np.random.default_rng(seed))

    def act(self, observation: Observation, task: str, instruction: str) -> np.ndarray:
        if self._env is None or self._expert is None:
            raise EvaluateError("the expert policy acts only inside a rollout (attach first)")
        action, _ = self._expert.act(self._env, observation)
        return np.asarray(action, dtype=np.float32)[None]

    def features(
        self,
        images: dict[str, np.ndarray],
        state: np.ndarray,
        task: str,
        instruction: str,
        noise_seed: int = 0,
    ) -> dict[str, np.ndarray]:
        raise EvaluateError("a scripted expert has no learned features (drift/alpha need one)")


def load_expert_policy(run_dir: Path, stage: int, device: str = "cpu") -> ExpertPolicy:
    """A policy loader (module:callable) with the recorder's cameras and image size."""
    return ExpertPolicy()
