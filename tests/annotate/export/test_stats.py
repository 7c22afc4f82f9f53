"""LeRobot-layout stats: per-episode values and their aggregate equal numpy's on all frames."""

from __future__ import annotations

import numpy as np

from annotate.export.stats import IMAGE_SAMPLES, StatsAccumulator, image_stats, vector_stats


def test_episode_stats_aggregate_to_the_dataset_stats() -> None:
    rng = np.random.default_rng(0)
    episodes = [rng.normal(loc=k, size=(n, 4)) for k, n in enumerate((30, 55, 12))]
    total = StatsAccumulator([])
    for values in episodes:
        total.add(vector_stats(values))
    got, every = total.result(), np.concatenate(episodes)
    np.testing.assert_allclose(got["mean"], every.mean(0))
    np.testing.assert_allclose(got["std"], every.std(0))
    np.testing.assert_array_equal(got["min"], every.min(0))
    np.testing.assert_array_equal(got["max"], every.max(0))
    assert got["count"].tolist() == [97] and got["q50"].shape == (4,)


def test_image_stats_are_exact_on_the_sampled_frames() -> None:
    frames = np.random.default_rng(1).integers(3, 250, (3 * IMAGE_SAMPLES, 8, 8, 3), np.uint8)
    stats = image_stats(frames)
    sample = frames[::3].reshape(-1, 3) / 255.0
    for key, expected in [("mean", sample.mean(0)), ("std", sample.std(0)),
                          ("min", sample.min(0)), ("max", sample.max(0))]:
        assert stats[key].shape == (3, 1, 1)
        np.testing.assert_allclose(stats[key].ravel(), expected)
    assert stats["count"].tolist() == [3 * IMAGE_SAMPLES]
