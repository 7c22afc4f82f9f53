"""The DETE fusion coefficient at skill transitions (Fig. 5, Sec. 4.5).

alpha weighs the execution-expert branch against the transition-expert branch in every decoder
layer. On demo frames it is compared near skill boundaries (within +-w frames of a frame where a
new segment starts by a gripper or motion event; an episode's first segment is no transition)
with inside segments (farther than w from every boundary); the relative decrease
(inside - near) / inside is what the paper reports per task (16.2 % on average on LIBERO-Goal).

That split pools frames of short and long skills unevenly (a short skill is nearly all "near"),
and alpha alone cannot be read apart from the two branches' output scales. The paper's second
measure is the transition branch's normalised contribution,
share = (1 - alpha) |dy_tr| / (alpha |dy_exe| + (1 - alpha) |dy_tr|). `boundary_profile` gives
both in that form: every frame's value divided by the mean of its own skill's frames (so 1 is
the skill's usual level and skills of any length weigh alike), aligned on each transition over
+-10 frames, with a 95 % bootstrap band over transitions and the rise at the boundary (frames
within 2 of it against frames 5-10 away).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from evaluate.errors import EvaluateError
from evaluate.intervals import LEVEL, Interval, percentile_interval
from evaluate.policy import ChunkPolicy
from evaluate.samples import DemoEpisode

PROFILE_WINDOW = 10  # frames either side of a transition (Sec. 4.5's transition windows)
NEAR_FRAMES = 2  # |offset| <= 2: at the boundary
FAR_FRAMES = 5  # 5 <= |offset| <= PROFILE_WINDOW: inside the neighbouring skills
PROFILE_RESAMPLES = 1000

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


@dataclass(frozen=True)
class EpisodeFusion:
    """Per frame and layer: alpha (T, L) and the transition branch's share (T, L), None where
    the policy does not report it."""

    alpha: np.ndarray
    share: np.ndarray | None


def episode_fusion(policy: ChunkPolicy, episode: DemoEpisode) -> EpisodeFusion | None:
    """alpha and the transition share of every frame of `episode`; None without DETE."""
    alphas, shares = [], []
    for t in range(episode.length):
        images = {cam: frames[t] for cam, frames in episode.images.items()}
        features = policy.features(
            images, episode.state[t], episode.task, episode.instruction, noise_seed=t
        )
        alpha = features.get("alpha")
        if alpha is None:
            return None
        alphas.append(np.asarray(alpha, dtype=np.float64).reshape(-1))
        share = features.get("transition_share")
        shares.append(None if share is None else np.asarray(share, np.float64).reshape(-1))
    complete = all(s is not None for s in shares)
    return EpisodeFusion(np.stack(alphas), np.stack(shares) if complete else None)  # type: ignore[arg-type]


def episode_alpha(policy: ChunkPolicy, episode: DemoEpisode) -> np.ndarray | None:
    """(T, L) alpha of every frame of `episode`, or None for a policy without DETE."""
    fusion = episode_fusion(policy, episode)
    return None if fusion is None else fusion.alpha


@dataclass(frozen=True)
class BoundaryProfile:
    """A per-frame value around transitions, each frame divided by its skill's mean.

    mean/low/high: (2 * window + 1,) at offsets -window..window (NaN where no transition has a
    frame); rise: mean over transitions of (near - far), near the frames within NEAR_FRAMES of
    the boundary, far those FAR_FRAMES..window away; positive when the value rises at the
    boundary. Intervals are 95 % bootstrap intervals over transitions.
    """

    window: int
    transitions: int
    mean: np.ndarray
    low: np.ndarray
    high: np.ndarray
    rise: float
    rise_interval: Interval

    def to_json(self) -> dict[str, object]:
        def listed(values: np.ndarray) -> list[float | None]:
            return [None if np.isnan(v) else float(v) for v in values]

        return {
            "window": self.window,
            "transitions": self.transitions,
            "mean": listed(self.mean),
            "low": listed(self.low),
            "high": listed(self.high),
            "rise": None if np.isnan(self.rise) else self.rise,
            "rise_interval": self.rise_interval.to_json(),
            "level": LEVEL,
        }


def skill_normalised(
    values: Sequence[np.ndarray], skills: Sequence[np.ndarray]
) -> list[np.ndarray]:
    """Each frame's value over the mean of every frame of its skill (pooled over episodes);
    NaN for a skill whose mean is 0."""
    pooled_values, pooled_skills = np.concatenate(values), np.concatenate(skills)
    means = {k: float(pooled_values[pooled_skills == k].mean()) for k in np.unique(pooled_skills)}
    out = []
    for value, skill in zip(values, skills, strict=True):
        scale = np.array([means[k] for k in skill], dtype=np.float64)
        out.append(np.where(scale != 0, value / np.where(scale != 0, scale, 1.0), np.nan))
    return out


def boundary_windows(
    values: Sequence[np.ndarray], transitions: Sequence[np.ndarray], window: int
) -> np.ndarray:
    """(transitions, 2 * window + 1) the values around every transition (NaN off the episode)."""
    rows = []
    for value, starts in zip(values, transitions, strict=True):
        for t in starts:
            row = np.full(2 * window + 1, np.nan)
            for offset in range(-window, window + 1):
                if 0 <= t + offset < len(value):
                    row[offset + window] = value[t + offset]
            rows.append(row)
    return np.array(rows).reshape(-1, 2 * window + 1)


def _nanmean(values: np.ndarray, axis: int) -> np.ndarray:
    counts = np.sum(~np.isnan(values), axis=axis)
    sums = np.nansum(values, axis=axis)
    return np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)


def profile_from_windows(
    rows: np.ndarray, window: int, resamples: int = PROFILE_RESAMPLES, seed: int = 0
) -> BoundaryProfile:
    """Mean profile, bootstrap band and boundary rise of windows (transitions, 2w + 1)."""
    offsets = np.abs(np.arange(-window, window + 1))
    near = _nanmean(rows[:, offsets <= NEAR_FRAMES], axis=1)
    far = _nanmean(rows[:, (offsets >= FAR_FRAMES) & (offsets <= window)], axis=1)
    rises = near - far
    if len(rows) == 0:
        empty = np.full(2 * window + 1, np.nan)
        nan = Interval(float("nan"), float("nan"))
        return BoundaryProfile(window, 0, empty, empty, empty, float("nan"), nan)
    rng = np.random.default_rng(seed)
    picks = rng.integers(0, len(rows), size=(resamples, len(rows)))
    means = np.stack([_nanmean(rows[p], axis=0) for p in picks])  # (resamples, 2w + 1)
    band = [percentile_interval(means[:, j][~np.isnan(means[:, j])]) for j in range(means.shape[1])]
    valid = rises[~np.isnan(rises)]
    rise_draws = np.array([_nanmean(rises[p], axis=0) for p in picks])
    return BoundaryProfile(
        window=window,
        transitions=len(rows),
        mean=_nanmean(rows, axis=0),
        low=np.array([b.low for b in band]),
        high=np.array([b.high for b in band]),
        rise=float(valid.mean()) if len(valid) else float("nan"),
        rise_interval=percentile_interval(rise_draws[~np.isnan(rise_draws)]),
    )


def boundary_profile(
    values: Sequence[np.ndarray],
    episodes: Sequence[DemoEpisode],
    window: int = PROFILE_WINDOW,
) -> tuple[BoundaryProfile, np.ndarray]:
    """values[i]: (T_i,) one number per frame of episodes[i] (alpha or the transition share,
    averaged over layers). Returns the profile and its windows (for pooling tasks)."""
    normalised = skill_normalised(values, [np.asarray(e.skill_id) for e in episodes])
    transitions = [
        transition_frames(e.frame_index, e.segment_start, e.boundary) for e in episodes
    ]
    rows = boundary_windows(normalised, transitions, window)
    return profile_from_windows(rows, window), rows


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
