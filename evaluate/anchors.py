"""Shared-anchor rollouts (Sec. 4.4): does the final checkpoint stay close to the reference
behaviour when both start from the same, previously successful, simulator state?

Anchors are MuJoCo states saved along successful rollouts of the reference checkpoint (the stage
that learned the task). From each anchor the reference and the final checkpoint are rolled out
for a fixed number of steps, and the simulator-state gap is measured at every step: the mean,
over the tracked bodies (end effector and task objects), of their position distance (m).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from evaluate.errors import EvaluateError
from evaluate.policy import ChunkPolicy
from evaluate.rollout import run_episode
from sim.env import SimEnv


@dataclass(frozen=True)
class Anchor:
    """A state to start from: the episode's seed (for the reset before restoring the state),
    the step it was saved at and the flattened MuJoCo state."""

    seed: int
    step: int
    state: np.ndarray


def pad_to(positions: np.ndarray, steps: int) -> np.ndarray:
    """(T, P) -> (steps, P): an episode that ended early (success) stays where it ended."""
    positions = np.asarray(positions, dtype=np.float64)
    if positions.shape[0] >= steps:
        return positions[:steps]
    tail = np.repeat(positions[-1:], steps - positions.shape[0], axis=0)
    return np.concatenate([positions, tail])


def state_gap(reference: np.ndarray, final: np.ndarray, steps: int) -> np.ndarray:
    """(steps,) gap per step between two tracked-position trajectories (T, 3 * B): the mean
    over the B bodies of their Euclidean distance (m)."""
    a = pad_to(reference, steps)
    b = pad_to(final, steps)
    if a.shape != b.shape or a.shape[1] % 3:
        raise EvaluateError(f"positions must be (T, 3 * B) alike, got {a.shape} and {b.shape}")
    bodies = a.shape[1] // 3
    per_body = np.linalg.norm((a - b).reshape(steps, bodies, 3), axis=2)
    return per_body.mean(axis=1)


def anchor_steps(length: int, fractions: Sequence[float]) -> list[int]:
    """Steps at the given fractions of an episode of `length` steps (distinct, in order)."""
    if length < 1:
        return []
    return sorted({min(length - 1, max(0, round(f * length))) for f in fractions})


def load_anchors(
    states_dir: Path, seeds: dict[int, int], fractions: Sequence[float], limit: int
) -> list[Anchor]:
    """Anchors from the saved states (ep_NNNN.npz) of successful episodes under `states_dir`.

    seeds: episode index -> its seed; at most `limit` anchors, earliest episodes first.
    """
    anchors: list[Anchor] = []
    for path in sorted(states_dir.glob("ep_*.npz")):
        episode = int(path.stem.removeprefix("ep_"))
        if episode not in seeds:
            continue
        with np.load(path) as data:
            if not bool(data["success"]):
                continue
            states = np.asarray(data["states"])
        for step in anchor_steps(states.shape[0] - 1, fractions):
            anchors.append(Anchor(seeds[episode], step, states[step]))
            if len(anchors) >= limit:
                return anchors
    return anchors


def collect_anchors(
    env: SimEnv,
    reference: ChunkPolicy,
    seeds: Sequence[int],
    fractions: Sequence[float],
    limit: int,
    exec_steps: int | None = None,
) -> list[Anchor]:
    """Anchors from fresh successful reference rollouts (when no states were saved)."""
    anchors: list[Anchor] = []
    for seed in seeds:
        rollout = run_episode(env, reference, seed, exec_steps=exec_steps, record=True)
        if not rollout.success:
            continue
        assert rollout.states is not None
        for step in anchor_steps(rollout.steps, fractions):
            anchors.append(Anchor(seed, step, rollout.states[step]))
            if len(anchors) >= limit:
                return anchors
    return anchors


def anchor_gaps(
    env: SimEnv,
    reference: ChunkPolicy,
    final: ChunkPolicy,
    anchors: Sequence[Anchor],
    steps: int,
    exec_steps: int | None = None,
) -> np.ndarray:
    """(A, steps) state gap per anchor and step between the two checkpoints' rollouts."""
    gaps = []
    for anchor in anchors:
        trajectories = []
        for policy in (reference, final):
            rollout = run_episode(
                env,
                policy,
                anchor.seed,
                exec_steps=exec_steps,
                max_steps=steps,
                record=True,
                start_state=anchor.state,
            )
            assert rollout.positions is not None
            trajectories.append(rollout.positions[1:])  # the position after each step
        gaps.append(state_gap(trajectories[0], trajectories[1], steps))
    return np.stack(gaps) if gaps else np.zeros((0, steps))
