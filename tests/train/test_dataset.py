"""Samples: chunks cut at load time with a padding mask, reproducible batches, DDP shares."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from train.dataset import batch_keys, build_samples, stage_loader
from train.episodes import open_shards, read_episodes
from train.normalize import Normalizer
from train.registry import Registry


def _samples(shards: Path, chunk: int = 4, cache_mb: int = 64):  # type: ignore[no-untyped-def]
    index = open_shards(shards)
    episodes = read_episodes(index, list(index.by_task("lift")), index.cameras)
    skills, tasks = Registry(), Registry()
    skills.add([f"skill:{int(s)}" for e in episodes for s in e.skill_id])
    tasks.add(["lift"])
    norm = Normalizer.from_episodes(episodes)
    samples = build_samples(
        episodes, index.cameras, chunk, norm, skills, tasks, True, None, cache_mb
    )
    return episodes, norm, samples


def test_chunks_are_cut_at_load_time_and_padded_with_a_mask(shards: Path) -> None:
    episodes, norm, samples = _samples(shards, chunk=4)
    first = episodes[0]
    frames = first.frames
    assert len(samples) == sum(e.frames for e in episodes)
    np.testing.assert_allclose(samples.actions[0], norm.action(first.action[:4]), rtol=1e-6)
    last = frames - 1  # the final frame: one real action, three padded and masked
    assert samples.mask[last].tolist() == [1, 0, 0, 0]
    padded = np.repeat(samples.actions[last][:1], 3, 0)
    np.testing.assert_allclose(samples.actions[last][1:], padded)
    assert samples.frames is not None and samples.frames.shape[1:] == (2, 3, 32, 32)


def test_frames_decode_lazily_when_they_do_not_fit_the_cache(shards: Path) -> None:
    _, _, lazy = _samples(shards, cache_mb=0)
    _, _, cached = _samples(shards)
    assert lazy.frames is None
    rows = np.array([0, 5, 9])
    assert np.array_equal(lazy.images(rows), cached.images(rows))


def test_batches_depend_only_on_seed_stage_and_step(shards: Path) -> None:
    _, _, samples = _samples(shards)
    a = list(stage_loader(samples, 8, seed=1, stage=2, start=0, stop=4, shift=2, workers=0))
    b = list(stage_loader(samples, 8, seed=1, stage=2, start=2, stop=4, shift=2, workers=0))
    for x, y in zip(a[2:], b, strict=True):
        assert np.array_equal(x.images.numpy(), y.images.numpy())
        assert np.array_equal(x.actions.numpy(), y.actions.numpy())
    w = list(stage_loader(samples, 8, seed=1, stage=2, start=0, stop=4, shift=2, workers=1))
    for x, y in zip(a, w, strict=True):
        assert np.array_equal(x.images.numpy(), y.images.numpy())


def test_ranks_split_each_global_batch_exactly(shards: Path) -> None:
    whole = list(batch_keys(100, 8, seed=0, stage=0, start=0, stop=3, rank=0, world=1))
    parts = [list(batch_keys(100, 8, 0, 0, 0, 3, rank, 2)) for rank in (0, 1)]
    for step, key in enumerate(whole):
        taken = sorted(np.concatenate([p[step].positions for p in parts]).tolist())
        assert taken == list(range(8))
        assert all(np.array_equal(p[step].rows, key.rows) for p in parts)
