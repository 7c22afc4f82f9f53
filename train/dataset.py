"""Training samples of one stage: frames, normalised state, H-step action chunks, labels.

Chunks are cut here, at load time (DESIGN.md: they are not stored): the chunk of frame i is
actions i .. i+H-1, the episode's end padded with its last action and masked out of the loss.
Every batch is a pure function of (seed, stage, step), which is what makes `--resume` and the
DDP split reproduce an uninterrupted single-process run.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset

from contract import ContractError, frames
from train.episodes import Episode
from train.errors import TrainError
from train.model import Batch
from train.normalize import Normalizer
from train.registry import Registry


def step_rng(seed: int, stage: int, step: int, purpose: str) -> np.random.Generator:
    """The random generator of one (seed, stage, step, purpose): what makes every batch and
    augmentation reproducible after a resume, independent of what ran before."""
    digest = hashlib.sha256(f"{seed}/{stage}/{step}/{purpose}".encode()).digest()
    return np.random.default_rng(int.from_bytes(digest[:8], "little"))


def decode_jpeg(data: bytes, size: int | None) -> np.ndarray:
    """JPEG bytes -> uint8 (3, S, S) RGB."""
    try:
        image = frames.decode_jpeg(data, size)
    except ContractError as exc:
        raise TrainError(str(exc)) from exc
    return np.ascontiguousarray(image.transpose(2, 0, 1))


def skill_key(episode: Episode, frame: int, shared_skills: bool) -> str:
    """The skill a sample is labelled with: the skill base's (CSG) or, for "w/o CSG", a skill
    per task and segment position, so nothing is shared across tasks."""
    if shared_skills:
        return f"skill:{int(episode.skill_id[frame])}"
    return f"{episode.task}#{int(episode.segment_index[frame])}"


@dataclass
class StageSamples:
    """All samples of a stage as flat arrays (one row per frame)."""

    frames: np.ndarray | None  # uint8 (N, cameras, 3, S, S) when decoded up front
    jpegs: list[list[bytes]] | None  # per camera, per sample, otherwise
    image_size: int | None
    state: np.ndarray  # float32 (N, D) normalised
    actions: np.ndarray  # float32 (N, H, A) normalised
    mask: np.ndarray  # float32 (N, H)
    skill: np.ndarray  # int64 (N,)
    task: np.ndarray  # int64 (N,)
    instruction: np.ndarray  # int64 (N,) into `instructions`
    instructions: list[str]

    def __len__(self) -> int:
        return int(self.state.shape[0])

    def images(self, rows: np.ndarray) -> np.ndarray:
        """uint8 (len(rows), cameras, 3, S, S) frames of samples `rows`: from the
        decoded array, else decoded from the JPEGs now."""
        if self.frames is not None:
            return self.frames[rows]
        assert self.jpegs is not None
        return np.stack(
            [np.stack([decode_jpeg(cam[r], self.image_size) for cam in self.jpegs]) for r in rows]
        )


def build_samples(
    episodes: list[Episode],
    cameras: tuple[str, ...],
    chunk: int,
    normalizer: Normalizer,
    skills: Registry,
    tasks: Registry,
    shared_skills: bool,
    image_size: int | None,
    cache_mb: int,
) -> StageSamples:
    """Flatten episodes into samples; skills/tasks must already hold every key used here."""
    if not episodes:
        raise TrainError("a stage has no episodes to train on")
    states, actions, masks, skill_ids, task_ids, instr_ids = [], [], [], [], [], []
    instructions: list[str] = []
    for episode in episodes:
        frames = episode.frames
        if frames == 0:
            raise TrainError(f"episode {episode.episode_id} of {episode.task} is empty")
        index = np.minimum(np.arange(frames)[:, None] + np.arange(chunk)[None], frames - 1)
        actions.append(normalizer.action(episode.action)[index])
        masks.append(
            (np.arange(frames)[:, None] + np.arange(chunk)[None] < frames).astype(np.float32)
        )
        states.append(normalizer.state(episode.state))
        skill_ids.append(
            [skills.index(skill_key(episode, i, shared_skills)) for i in range(frames)]
        )
        task_ids.append(np.full(frames, tasks.index(episode.task)))
        if episode.instruction not in instructions:
            instructions.append(episode.instruction)
        instr_ids.append(np.full(frames, instructions.index(episode.instruction)))
    jpegs = [[b for e in episodes for b in e.images[c]] for c in cameras]
    total = len(jpegs[0]) if jpegs else 0
    probe = decode_jpeg(jpegs[0][0], image_size) if total else np.zeros((3, 1, 1), np.uint8)
    needed = total * len(cameras) * probe.nbytes
    frames_array = None
    if needed <= cache_mb * 2**20:
        frames_array = np.empty((total, len(cameras), *probe.shape), np.uint8)
        # cv2 releases the GIL while decoding, so threads decode in parallel.
        with ThreadPoolExecutor(max_workers=2) as pool:
            for c, cam in enumerate(jpegs):
                for row, image in enumerate(pool.map(lambda b: decode_jpeg(b, image_size), cam)):
                    frames_array[row, c] = image
    return StageSamples(
        frames=frames_array,
        jpegs=None if frames_array is not None else jpegs,
        image_size=probe.shape[1],
        state=np.concatenate(states).astype(np.float32),
        actions=np.concatenate(actions).astype(np.float32),
        mask=np.concatenate(masks),
        skill=np.concatenate([np.asarray(s, np.int64) for s in skill_ids]),
        task=np.concatenate(task_ids).astype(np.int64),
        instruction=np.concatenate(instr_ids).astype(np.int64),
        instructions=instructions,
    )


@dataclass(frozen=True)
class BatchKey:
    """Which rows of the global batch of `step` this process takes."""

    step: int
    rows: np.ndarray  # sample indices of the whole global batch
    positions: np.ndarray  # this rank's positions within it


def random_shift(images: np.ndarray, shifts: np.ndarray, pad: int) -> np.ndarray:
    """Shift each sample's images by (dy, dx) in [-pad, pad], replicating the border."""
    if pad == 0:
        return images
    size = images.shape[-1]
    padded = np.pad(images, ((0, 0), (0, 0), (0, 0), (pad, pad), (pad, pad)), mode="edge")
    out = np.empty_like(images)
    for i, (dy, dx) in enumerate(shifts):
        out[i] = padded[i, :, :, pad + dy : pad + dy + size, pad + dx : pad + dx + size]
    return out


class StageBatches(Dataset[Batch]):
    """Map-style over BatchKeys: a whole batch per item, so DataLoader workers decode batches."""

    def __init__(self, samples: StageSamples, seed: int, stage: int, shift: int) -> None:
        self.samples, self.seed, self.stage, self.shift = samples, seed, stage, shift

    def __len__(self) -> int:  # pragma: no cover - keys come from the sampler
        return 0

    def __getitem__(self, key: BatchKey) -> Batch:
        s = self.samples
        rows = key.rows[key.positions]
        shifts = step_rng(self.seed, self.stage, key.step, "shift").integers(
            -self.shift, self.shift + 1, size=(len(key.rows), 2)
        )[key.positions]
        images = random_shift(s.images(rows), shifts, self.shift)
        return Batch(
            images=torch.from_numpy(images).float().div_(255.0),
            state=torch.from_numpy(s.state[rows]),
            instructions=[s.instructions[i] for i in s.instruction[rows]],
            actions=torch.from_numpy(s.actions[rows]),
            mask=torch.from_numpy(s.mask[rows]),
            skill=torch.from_numpy(s.skill[rows]),
            task=torch.from_numpy(s.task[rows]),
        )


def batch_keys(
    samples: int,
    batch_size: int,
    seed: int,
    stage: int,
    start: int,
    stop: int,
    rank: int,
    world: int,
) -> Iterator[BatchKey]:
    """The batches of steps [start, stop) of a stage: `batch_size` rows drawn from (seed, stage,
    step), of which this rank takes every `world`-th position."""
    positions = np.arange(rank, batch_size, world)
    for step in range(start, stop):
        rows = step_rng(seed, stage, step, "rows").integers(0, samples, size=batch_size)
        yield BatchKey(step, rows, positions)


def _identity(batch: Any) -> Any:
    return batch


def stage_loader(
    samples: StageSamples,
    batch_size: int,
    seed: int,
    stage: int,
    start: int,
    stop: int,
    shift: int,
    workers: int,
    rank: int = 0,
    world: int = 1,
) -> Iterator[Batch]:
    """Batches for steps start .. stop-1 (this rank's share of each global batch)."""
    if batch_size % world:
        raise TrainError(f"optim.batch_size ({batch_size}) must divide by the {world} processes")
    dataset = StageBatches(samples, seed, stage, shift)
    keys = batch_keys(len(samples), batch_size, seed, stage, start, stop, rank, world)
    if workers == 0:
        return (dataset[k] for k in keys)
    loader = DataLoader(
        dataset,
        sampler=list(keys),
        batch_size=None,
        num_workers=workers,
        collate_fn=_identity,
        persistent_workers=False,
    )
    return iter(loader)
