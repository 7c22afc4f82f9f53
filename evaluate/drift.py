"""Old-task feature drift (Sec. 4.4): cosine distance between the checkpoint of the stage that
learned a task (the reference) and the final checkpoint, on the same old-task samples, at three
levels: the fused vision-language feature z, the immediate action feature (decoder hidden state
at action position 0) and the horizon action feature (averaged over the H positions).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from evaluate.errors import EvaluateError
from evaluate.policy import ChunkPolicy
from evaluate.samples import DemoEpisode

LEVELS = ("z", "action_immediate", "action_horizon")
LEVEL_NAMES = {
    "z": "VLM feature",
    "action_immediate": "immediate action feature",
    "action_horizon": "horizon action feature",
}
_EPS = 1e-12


def cosine_distance(reference: np.ndarray, final: np.ndarray) -> np.ndarray:
    """1 - cos(reference_i, final_i) per row: (N, D), (N, D) -> (N,) in [0, 2].

    A zero vector has no direction; its distance is 1 (orthogonal) rather than NaN, unless both
    are zero (distance 0).
    """
    a = np.asarray(reference, dtype=np.float64)
    b = np.asarray(final, dtype=np.float64)
    if a.shape != b.shape or a.ndim != 2:
        raise EvaluateError(f"features must be two (N, D) arrays, got {a.shape} and {b.shape}")
    norms = np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1)
    cos = np.einsum("nd,nd->n", a, b) / np.maximum(norms, _EPS)
    distance = 1.0 - np.clip(cos, -1.0, 1.0)
    both_zero = (np.linalg.norm(a, axis=1) < _EPS) & (np.linalg.norm(b, axis=1) < _EPS)
    return np.where(both_zero, 0.0, distance)


@dataclass(frozen=True)
class TaskDrift:
    """Mean and std of the per-sample cosine distance at each level, over `samples` frames."""

    task: str
    reference_stage: int
    final_stage: int
    samples: int
    mean: dict[str, float]
    std: dict[str, float]


def summarise(
    task: str, reference_stage: int, final_stage: int, distances: dict[str, np.ndarray]
) -> TaskDrift:
    """Per-level distances (N,) -> a `TaskDrift`."""
    counts = {len(d) for d in distances.values()}
    if len(counts) != 1 or 0 in counts:
        raise EvaluateError(f"every level needs the same non-zero number of samples: {counts}")
    return TaskDrift(
        task=task,
        reference_stage=reference_stage,
        final_stage=final_stage,
        samples=counts.pop(),
        mean={level: float(np.mean(d)) for level, d in distances.items()},
        std={level: float(np.std(d)) for level, d in distances.items()},
    )


def stack_features(
    policy: ChunkPolicy, episodes: Sequence[DemoEpisode], stride: int
) -> dict[str, np.ndarray]:
    """Every `stride`-th frame of `episodes` through `policy.features`: level -> (N, D).

    Sample i uses noise seed i for both checkpoints, so flow-matching noise is shared.
    """
    rows: dict[str, list[np.ndarray]] = {level: [] for level in LEVELS}
    index = 0
    for episode in episodes:
        for t in range(0, episode.length, stride):
            images = {cam: frames[t] for cam, frames in episode.images.items()}
            features = policy.features(
                images, episode.state[t], episode.task, episode.instruction, noise_seed=index
            )
            for level in LEVELS:
                if features.get(level) is None:
                    raise EvaluateError(f"policy.features returned no {level!r}")
                rows[level].append(np.asarray(features[level], dtype=np.float64).reshape(-1))
            index += 1
    if index == 0:
        raise EvaluateError("no samples to measure feature drift on")
    return {level: np.stack(vectors) for level, vectors in rows.items()}


def feature_drift(
    reference: ChunkPolicy,
    final: ChunkPolicy,
    episodes: Sequence[DemoEpisode],
    task: str,
    reference_stage: int,
    final_stage: int,
    stride: int = 1,
) -> TaskDrift:
    """Drift of `task` between two checkpoints on the same demo frames."""
    ref = stack_features(reference, episodes, stride)
    fin = stack_features(final, episodes, stride)
    distances = {level: cosine_distance(ref[level], fin[level]) for level in LEVELS}
    return summarise(task, reference_stage, final_stage, distances)
