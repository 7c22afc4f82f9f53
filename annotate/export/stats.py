"""Feature statistics in LeRobot's layout: meta/stats.json and per-episode `stats/...` columns.

Numeric features get min, max, mean, std, count and the quantiles q01..q99 per dimension (what
LeRobot's normalisers read); cameras get per-channel min, max, mean and std of pixels scaled to
[0, 1], shaped (3, 1, 1), from at most `IMAGE_SAMPLES` frames per episode. The dataset's stats
aggregate the episodes' (quantiles as the frame-weighted mean of the episodes' quantiles, as
LeRobot aggregates them).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)
QUANTILE_KEYS = tuple(f"q{round(q * 100):02d}" for q in QUANTILES)
IMAGE_SAMPLES = 16  # frames per episode whose pixels enter a camera's stats

Stats = dict[str, np.ndarray]


def vector_stats(values: np.ndarray) -> Stats:
    """Stats of float (T, D) or integer (T,) values, each of shape (D,) or (1,)."""
    array = np.asarray(values, dtype=np.float64)
    array = array.reshape(array.shape[0], -1)
    stats = {
        "min": array.min(axis=0),
        "max": array.max(axis=0),
        "mean": array.mean(axis=0),
        "std": array.std(axis=0),
        "count": np.array([array.shape[0]]),
    }
    for key, q in zip(QUANTILE_KEYS, np.quantile(array, QUANTILES, axis=0), strict=True):
        stats[key] = q
    return stats


def image_stats(frames: np.ndarray) -> Stats:
    """Per-channel stats of uint8 (T, H, W, 3) frames scaled to [0, 1], each (3, 1, 1).

    From at most IMAGE_SAMPLES frames spread over the episode, through a 256-bin histogram per
    channel: exact, and about ten times faster than reducing the pixels themselves.
    """
    step = max(1, -(-frames.shape[0] // IMAGE_SAMPLES))
    sample = frames[::step]
    levels = np.arange(256, dtype=np.float64)
    counts = np.stack([np.bincount(sample[..., c].ravel(), minlength=256) for c in range(3)])
    n = counts.sum(axis=1)
    mean = counts @ levels / n
    std = np.sqrt(np.maximum(counts @ levels**2 / n - mean**2, 0.0))
    seen = counts > 0

    def shaped(values: np.ndarray) -> np.ndarray:
        return (np.asarray(values, dtype=np.float64) / 255.0).reshape(3, 1, 1)

    return {
        "min": shaped(seen.argmax(axis=1)),
        "max": shaped(255 - seen[:, ::-1].argmax(axis=1)),
        "mean": shaped(mean),
        "std": shaped(std),
        "count": np.array([frames.shape[0]]),
    }


@dataclass
class StatsAccumulator:
    """The dataset-wide stats of one feature, from its episodes' stats."""

    parts: list[Stats]

    def add(self, stats: Stats) -> None:
        self.parts.append(stats)

    def result(self) -> Stats:
        counts = np.array([float(p["count"][0]) for p in self.parts])
        weights = counts / counts.sum()

        def weighted(key: str) -> np.ndarray:
            return np.sum([w * p[key] for w, p in zip(weights, self.parts, strict=True)], axis=0)

        mean = weighted("mean")
        # Pooled variance: within-episode variance plus the spread of the episode means.
        pairs = zip(weights, self.parts, strict=True)
        second = np.sum([w * (p["std"] ** 2 + p["mean"] ** 2) for w, p in pairs], axis=0)
        out: Stats = {
            "min": np.min([p["min"] for p in self.parts], axis=0),
            "max": np.max([p["max"] for p in self.parts], axis=0),
            "mean": mean,
            "std": np.sqrt(np.maximum(second - mean**2, 0.0)),
            "count": np.array([int(counts.sum())]),
        }
        for key in QUANTILE_KEYS:
            if all(key in p for p in self.parts):
                out[key] = weighted(key)
        return out


def to_json(stats: dict[str, Stats]) -> dict[str, dict[str, object]]:
    """Nested lists for meta/stats.json."""
    return {name: {k: v.tolist() for k, v in s.items()} for name, s in stats.items()}


def episode_columns(stats: dict[str, Stats], names: Sequence[str]) -> dict[str, object]:
    """One episode's `stats/<feature>/<stat>` values (nested lists), for meta/episodes."""
    return {
        f"stats/{name}/{key}": value.tolist()
        for name in names
        for key, value in stats[name].items()
    }
