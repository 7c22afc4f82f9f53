"""Feature statistics in LeRobot's layout: meta/stats.json and per-episode `stats/...` columns.

Numeric features get min, max, mean, std, count and the quantiles q01..q99 per dimension (what
LeRobot's normalisers read); cameras get per-channel min, max, mean and std of pixels scaled to
[0, 1], shaped (3, 1, 1), from at most `IMAGE_SAMPLES` frames per episode. The dataset's stats
aggregate the episodes' (quantiles as the frame-weighted mean of the episodes' quantiles, as
LeRobot aggregates them).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import cv2
import numpy as np

QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)
QUANTILE_KEYS = tuple(f"q{round(q * 100):02d}" for q in QUANTILES)
IMAGE_SAMPLES = 16  # frames per episode whose pixels enter a camera's stats

Stats = dict[str, np.ndarray]


def vector_stats(values: np.ndarray) -> Stats:
    """Stats of float (T, D) or integer (T,) values, each of shape (D,) or (1,)."""
    return columns_stats({"values": values})["values"]


def columns_stats(columns: Mapping[str, np.ndarray]) -> dict[str, Stats]:
    """`vector_stats` of each of an episode's columns, in their order.

    The quantiles of all columns come from one np.quantile call on the columns side by side:
    on episode-sized arrays numpy's per-call overhead, not the arithmetic, is what costs (an
    episode of the default demo: 1.0 ms of CPU in nine calls, 0.4 ms in one), and each
    column's quantiles are still computed from its own values alone, so they are the same
    numbers.
    """
    arrays = {}
    for name, values in columns.items():
        array = np.asarray(values, dtype=np.float64)
        arrays[name] = array.reshape(array.shape[0], -1)
    out: dict[str, Stats] = {
        name: {
            "min": array.min(axis=0),
            "max": array.max(axis=0),
            "mean": array.mean(axis=0),
            "std": array.std(axis=0),
            "count": np.array([array.shape[0]]),
        }
        for name, array in arrays.items()
    }
    if not arrays:
        return out
    quantiles = np.quantile(np.concatenate(list(arrays.values()), axis=1), QUANTILES, axis=0)
    start = 0
    for name, array in arrays.items():
        end = start + array.shape[1]
        for key, q in zip(QUANTILE_KEYS, quantiles[:, start:end], strict=True):
            out[name][key] = q
        start = end
    return out


def image_stats(frames: np.ndarray) -> Stats:
    """Per-channel stats of uint8 (T, H, W, 3) frames scaled to [0, 1], each (3, 1, 1).

    From at most IMAGE_SAMPLES frames spread over the episode, through a 256-bin histogram per
    channel: exact, and about ten times faster than reducing the pixels themselves.
    """
    step = max(1, -(-frames.shape[0] // IMAGE_SAMPLES))
    sample = frames[::step]
    levels = np.arange(256, dtype=np.float64)
    counts = _histograms(sample)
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


def _histograms(frames: np.ndarray) -> np.ndarray:
    """Pixel counts (3, 256) per channel of uint8 (N, H, W, 3) frames.

    OpenCV counts four times faster than np.bincount (which first widens every pixel to
    int64) but hands the counts back in float32, exact only below 2**24 pixels per frame set.
    """
    pixels = frames.shape[0] * frames.shape[1] * frames.shape[2]
    if pixels >= 2**24:
        return np.stack([np.bincount(frames[..., c].ravel(), minlength=256) for c in range(3)])
    image = np.ascontiguousarray(frames).reshape(-1, frames.shape[2], 3)  # frames stacked
    return np.stack([cv2.calcHist([image], [c], None, [256], [0, 256]).ravel() for c in range(3)]
                    ).astype(np.int64)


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
