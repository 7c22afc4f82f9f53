"""State and action normalisation from the data a stage may read (and nothing later)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from train.episodes import Episode

# Nearly constant dimensions (a quaternion held fixed) would otherwise be blown up to noise.
# The default floor; `data.min_std` sets it per run (docs/TRAINING.md, "Normaliser").
MIN_STD = 1e-2
# The floor of a dimension whose range is known in advance (`contract.layout.bounded_state`:
# quaternion components, gripper opening, joint angles). Statistics fit on a first task that
# holds the wrist still would otherwise meet a later task's turn at up to 1/MIN_STD its scale
# (door after lift: 72 std); a quarter of a unit (or 14 degrees) bounds that to a few std.
# `data.bounded_min_std` sets it per run (docs/TRAINING.md, "Normaliser").
BOUNDED_MIN_STD = 0.25


@dataclass(frozen=True)
class Normalizer:
    """Per-dimension mean and std (float32) of state and action, fitted on the data a stage
    may read (`from_episodes`) or the identity."""

    state_mean: np.ndarray
    state_std: np.ndarray
    action_mean: np.ndarray
    action_std: np.ndarray

    @classmethod
    def identity(cls, state_dim: int, action_dim: int) -> Normalizer:
        """The stored units as they are: SI state, and actions in the controller's own
        normalised range ([-1, 1] for robosuite's and LIBERO's OSC controllers)."""
        zeros = np.zeros
        return cls(
            state_mean=zeros(state_dim, np.float32),
            state_std=np.ones(state_dim, np.float32),
            action_mean=zeros(action_dim, np.float32),
            action_std=np.ones(action_dim, np.float32),
        )

    @classmethod
    def from_episodes(
        cls,
        episodes: list[Episode],
        min_std: float = MIN_STD,
        bounded: Sequence[bool] | None = None,
        bounded_min_std: float = BOUNDED_MIN_STD,
    ) -> Normalizer:
        """Mean and std of every state and action dimension, each std at least `min_std`,
        and a state dimension flagged in `bounded` (its range known in advance) at least
        `bounded_min_std`. Statistics kept for a whole stream meet later tasks that move a
        dimension the first held still: the floor bounds how much such a dimension is enlarged
        (1/floor)."""
        state = np.concatenate([e.state for e in episodes]).astype(np.float64)
        action = np.concatenate([e.action for e in episodes]).astype(np.float64)
        state_floor = np.full(state.shape[1], min_std)
        if bounded is not None:
            if len(bounded) != state.shape[1]:
                raise ValueError(f"{len(bounded)} bounded flags for {state.shape[1]} state dims")
            state_floor[np.asarray(bounded, bool)] = bounded_min_std
        return cls(
            state_mean=state.mean(0).astype(np.float32),
            state_std=np.maximum(state.std(0), state_floor).astype(np.float32),
            action_mean=action.mean(0).astype(np.float32),
            action_std=np.maximum(action.std(0), min_std).astype(np.float32),
        )

    def with_stored_actions(self) -> Normalizer:
        """These state statistics, with actions left in the controller's fixed bounds."""
        stored = Normalizer.identity(self.state_mean.shape[0], self.action_mean.shape[0])
        return replace(self, action_mean=stored.action_mean, action_std=stored.action_std)

    def state(self, state: np.ndarray) -> np.ndarray:
        """State to zero mean and unit std, float32."""
        return ((state - self.state_mean) / self.state_std).astype(np.float32)

    def action(self, action: np.ndarray) -> np.ndarray:
        """Actions to zero mean and unit std, float32."""
        return ((action - self.action_mean) / self.action_std).astype(np.float32)

    def unnormalize_action(self, action: np.ndarray) -> np.ndarray:
        """The inverse of `action`: normalised actions back to the stored units."""
        return (action * self.action_std + self.action_mean).astype(np.float32)

    def to_json(self) -> dict[str, Any]:
        """The four arrays as lists, as checkpoints store them."""
        return {
            k: getattr(self, k).tolist()
            for k in ("state_mean", "state_std", "action_mean", "action_std")
        }

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> Normalizer:
        """The normaliser `to_json` wrote."""
        return cls(**{k: np.asarray(v, np.float32) for k, v in data.items()})
