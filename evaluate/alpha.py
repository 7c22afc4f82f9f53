"""The DETE fusion coefficient at skill transitions (Fig. 5).

alpha weighs the execution-expert branch against the transition-expert branch in every decoder
layer. On demo frames it is compared near skill boundaries (within +-w frames of a frame where a
new segment starts by a gripper or motion event; an episode's first segment is no transition)
with inside segments (farther than w from every boundary); the relative decrease
(inside - near) / inside is what the paper reports per task (16.2 % on average on LIBERO-Goal).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from evaluate.errors import EvaluateError
from evaluate.policy import ChunkPolicy
from evaluate.samples import DemoEpisode

FAR = np.iinfo(np.int64).max  # the distance of a frame in an episode with no transition


def transition_frames(
    frame_index: np.ndarray, segment_start: np.ndarray, boundary: Sequence[str]
) -> np.ndarray:
    """Positions (into the arrays) of the frames that start a segment by a transition."""
    frame_index = np.asarray(frame_index)
    starts = frame_index == np.asarray(segment_start)
    transition = np.array([b != "start" for b in boundary], dtype=bool)
    return np.flatnonzero(starts & transition)


def distance_to_transition(length: int, transitions: np.ndarray) -> np.ndarray:
    """int64 (length,): frames to the nearest transition (`FAR` when there is none)."""
    if len(transitions) == 0:
        return np.full(length, FAR, dtype=np.int64)
    frames = np.arange(length)[:, None]
    return np.abs(frames - np.asarray(transitions)[None, :]).min(axis=1).astype(np.int64)


@dataclass(frozen=True)
class AlphaSplit:
    """Mean alpha near transitions and inside segments, and how many frames each had."""

    near: float
    inside: float
    near_frames: int
    inside_frames: int

    @property
    def relative_decrease(self) -> float:
        """(inside - near) / inside: positive when alpha drops at transitions."""
        return relative_decrease(self.near, self.inside)


def relative_decrease(near: float, inside: float) -> float:
    if inside == 0:
        raise EvaluateError("alpha inside segments is 0: the relative decrease is undefined")
    return (inside - near) / inside


def split_alpha(alpha: np.ndarray, distance: np.ndarray, window: int) -> AlphaSplit:
    """alpha (T,) (one value per frame, e.g. the mean over layers) split by `distance` (T,)."""
    alpha = np.asarray(alpha, dtype=np.float64)
    near = distance <= window
    if not near.any() or near.all():
        raise EvaluateError(
            f"alpha needs frames both within and beyond {window} frames of a transition"
        )
    return AlphaSplit(
        near=float(alpha[near].mean()),
        inside=float(alpha[~near].mean()),
        near_frames=int(near.sum()),
        inside_frames=int((~near).sum()),
    )


def alpha_profile(
    sequences: Sequence[tuple[np.ndarray, np.ndarray]], window: int
) -> np.ndarray:
    """(2 * window + 1,) mean alpha at offsets -window..window from every transition.

    sequences: (alpha (T,), transition positions) per episode; an offset that no transition
    reaches inside its episode is NaN.
    """
    sums = np.zeros(2 * window + 1)
    counts = np.zeros(2 * window + 1)
    for alpha, transitions in sequences:
        alpha = np.asarray(alpha, dtype=np.float64)
        for t in transitions:
            for offset in range(-window, window + 1):
                if 0 <= t + offset < len(alpha):
                    sums[offset + window] += alpha[t + offset]
                    counts[offset + window] += 1
    return np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)


@dataclass(frozen=True)
class TaskAlpha:
    """A task's alpha analysis over its demo episodes (alpha averaged over layers).
    profile: (2 * window + 1,) around transitions; per_layer: relative decrease per layer."""

    task: str
    window: int
    split: AlphaSplit
    profile: np.ndarray
    per_layer: tuple[float, ...]


def episode_alpha(policy: ChunkPolicy, episode: DemoEpisode) -> np.ndarray | None:
    """(T, L) alpha of every frame of `episode`, or None for a policy without DETE."""
    rows = []
    for t in range(episode.length):
        images = {cam: frames[t] for cam, frames in episode.images.items()}
        features = policy.features(
            images, episode.state[t], episode.task, episode.instruction, noise_seed=t
        )
        alpha = features.get("alpha")
        if alpha is None:
            return None
        rows.append(np.asarray(alpha, dtype=np.float64).reshape(-1))
    return np.stack(rows)


def analyse_alpha(
    task: str, alphas: Sequence[np.ndarray], episodes: Sequence[DemoEpisode], window: int
) -> TaskAlpha:
    """Pool the frames of `episodes` (alphas[i]: (T_i, L)) into one `TaskAlpha`."""
    values, distances, sequences = [], [], []
    for alpha, episode in zip(alphas, episodes, strict=True):
        transitions = transition_frames(
            episode.frame_index, episode.segment_start, episode.boundary
        )
        values.append(alpha)
        distances.append(distance_to_transition(episode.length, transitions))
        sequences.append((alpha.mean(axis=1), transitions))
    stacked = np.concatenate(values)  # (N, L)
    distance = np.concatenate(distances)
    split = split_alpha(stacked.mean(axis=1), distance, window)
    per_layer = tuple(
        split_alpha(stacked[:, layer], distance, window).relative_decrease
        for layer in range(stacked.shape[1])
    )
    return TaskAlpha(task, window, split, alpha_profile(sequences, window), per_layer)
