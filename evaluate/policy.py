"""What evaluation needs from a policy, and a picklable way to build one in a worker process.

The trainer's `train.inference.load_policy(run_dir, stage, device)` returns a `ChunkPolicy`;
evaluation only ever talks to that protocol, so a scripted expert (`evaluate.expert_policy`) or a
test policy can stand in for a checkpoint wherever a reference or a cheap policy is wanted.
"""

from __future__ import annotations

import importlib
import inspect
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

from evaluate.errors import EvaluateError
from sim.env import SimEnv
from sim.observation import Observation

DEFAULT_LOADER = "train.inference:load_policy"


class ChunkPolicy(Protocol):
    """A policy that predicts H-step action chunks (the trainer's inference API).

    cameras: canonical camera names the policy reads; image_size: their square side (px);
    chunk: H, the number of actions one `act` returns; state_names: the layout of the
    `Observation.state` it reads (`sim.STATE_NAMES`, optionally followed by
    `sim.OBJECT_STATE_NAMES`), so that its environments observe the same.
    """

    cameras: tuple[str, ...]
    image_size: int
    chunk: int
    state_names: tuple[str, ...]

    def reset(self) -> None:
        """Forget any per-episode state (called before every episode; a policy whose `reset`
        takes a `seed` keyword gets the episode's seed, see `reset_policy`)."""

    def act(self, observation: Observation, task: str, instruction: str) -> np.ndarray:
        """float32 (H, 7) environment actions for the next H control steps."""

    def features(
        self,
        images: dict[str, np.ndarray],
        state: np.ndarray,
        task: str,
        instruction: str,
        noise_seed: int = 0,
    ) -> dict[str, np.ndarray]:
        """Internal features of one observation: "z" (D,), "action_immediate" (D',),
        "action_horizon" (D',) and "alpha" (L,) per decoder layer, or absent/None without DETE."""


@runtime_checkable
class EnvAware(Protocol):
    """Optional: a policy that reads privileged simulator state (a scripted expert).

    The rollout calls `attach` once per episode, after the reset and before the first `act`.
    Learned policies never implement it.
    """

    def attach(self, env: SimEnv, observation: Observation, seed: int) -> None: ...


def reset_policy(policy: ChunkPolicy, seed: int) -> None:
    """`policy.reset(seed=seed)` when its reset takes a seed (the trainer's seeds its sampler's
    noise with it), else `policy.reset()`."""
    try:
        parameters = inspect.signature(policy.reset).parameters
    except (TypeError, ValueError):  # a builtin without a signature
        parameters = {}  # type: ignore[assignment]
    if "seed" in parameters:
        policy.reset(seed=seed)  # type: ignore[call-arg]
    else:
        policy.reset()


PolicyLoader = Callable[[Path, int, str], ChunkPolicy]


def resolve_loader(spec: str) -> PolicyLoader:
    """`module:callable` -> the callable; imported lazily so `evaluate` runs without `train`."""
    module_name, _, attr = spec.partition(":")
    if not module_name or not attr:
        raise EvaluateError(f"policy loader must look like module:callable, got {spec!r}")
    try:
        module = importlib.import_module(module_name)
    except ImportError as error:
        raise EvaluateError(f"cannot import policy loader {module_name!r}: {error}") from error
    try:
        loader = getattr(module, attr)
    except AttributeError:
        raise EvaluateError(f"{module_name} has no policy loader {attr!r}") from None
    if not callable(loader):
        raise EvaluateError(f"policy loader {spec!r} is not callable")
    return loader


@dataclass(frozen=True)
class PolicyFactory:
    """Builds the policy of one stage of a run; only strings and paths, so it pickles into
    spawn workers, each of which loads the checkpoint once.

    loader: `module:callable` taking (run_dir, stage, device), `train.inference:load_policy` by
    default.
    """

    run_dir: Path
    stage: int
    device: str = "cpu"
    loader: str = DEFAULT_LOADER

    def __call__(self) -> ChunkPolicy:
        loader = resolve_loader(self.loader)
        try:
            return loader(self.run_dir, self.stage, self.device)
        except Exception as error:  # the trainer's own errors, translated at the boundary
            raise EvaluateError(
                f"{self.loader} could not load stage {self.stage} of {self.run_dir}: {error}"
            ) from error

    def at_stage(self, stage: int) -> PolicyFactory:
        return PolicyFactory(self.run_dir, stage, self.device, self.loader)
