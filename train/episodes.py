"""The trainer's episodes, read through the contract's shard reader (`contract.reader`).

The trainer must not import `annotate/`: the shards folder is the whole interface. An episode is
read from its own row group (one per episode), so a stage touches the files of its own tasks and
replay episodes only, never a later stage's rows.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from contract import ContractError
from contract.manifest import MANIFEST, EpisodeRecord
from contract.reader import Shards
from contract.reader import open_shards as open_contract_shards
from train.errors import TrainError


@dataclass
class Episode:
    """One episode in memory: JPEG frames (decoded lazily) and the per-frame arrays."""

    episode_id: str
    task: str
    instruction: str
    images: dict[str, list[bytes]]
    state: np.ndarray  # float32 (T, D)
    action: np.ndarray  # float32 (T, A)
    skill_id: np.ndarray  # int64 (T,)
    skill: list[str]
    segment_index: np.ndarray  # int64 (T,)
    segment_start: np.ndarray  # int64 (T,)

    @property
    def frames(self) -> int:
        """The episode's length T in frames."""
        return int(self.state.shape[0])


def open_shards(root: Path) -> Shards:
    """Open a shards folder that holds episodes; a clear error when it is not one."""
    try:
        shards = open_contract_shards(root)
    except ContractError as exc:  # no manifest, an unreadable one, or an unknown version
        raise TrainError(str(exc)) from exc
    if shards.layout is None or not shards.episodes:
        raise TrainError(f"{root / MANIFEST}: the shards hold no episodes")
    return shards


def _finite(array: np.ndarray, name: str, path: Path) -> np.ndarray:
    if not np.isfinite(array).all():
        raise TrainError(f"{path}: {name} holds NaN or infinite values")
    return array


def read_episodes(
    index: Shards, refs: Sequence[EpisodeRecord], cameras: tuple[str, ...]
) -> list[Episode]:
    """Load whole episodes (each part opened once) with the frames of `cameras`."""
    try:
        rows = index.read(refs, cameras)
    except ContractError as exc:
        raise TrainError(str(exc)) from exc
    episodes = []
    for ref, row in zip(refs, rows, strict=True):
        path = index.root / ref.file
        episodes.append(
            Episode(
                episode_id=ref.episode_id,
                task=ref.task,
                instruction=row.instruction,
                images={c: list(row.images[c]) for c in cameras},
                state=_finite(row.state, "observation.state", path),
                action=_finite(row.action, "action", path),
                skill_id=row.skill_id(),
                skill=row.skill(),
                segment_index=row.segment_index(),
                segment_start=row.segment_start(),
            )
        )
    return episodes
