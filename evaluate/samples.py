"""Demo frames from a shards folder, for the feature-drift and alpha analyses.

Read through the contract's shard reader (`contract.reader`; `annotate/` is never imported):
only the episodes the manifest lists, each from its own row group.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from contract import ContractError
from contract.errors import NoManifestError
from contract.frames import decode_jpeg
from contract.manifest import EpisodeRecord
from contract.reader import open_shards, read_episodes
from evaluate.errors import EvaluateError


@dataclass(frozen=True)
class DemoEpisode:
    """One annotated demo. images: camera -> uint8 (T, H, W, 3) RGB, top row first; state
    float32 (T, D) in `sim.STATE_NAMES` layout; segment_start (T,) the first frame of each
    frame's segment; boundary (T,) why that segment starts ("start", "gripper", "motion")."""

    episode_id: str
    task: str
    instruction: str
    frame_index: np.ndarray
    images: dict[str, np.ndarray]
    state: np.ndarray
    segment_start: np.ndarray
    boundary: tuple[str, ...]
    skill_id: np.ndarray

    @property
    def length(self) -> int:
        return int(self.frame_index.shape[0])


def manifest_episodes(shards: Path) -> list[EpisodeRecord]:
    """The manifest's episodes, in annotation order."""
    try:
        return list(open_shards(shards).episodes)
    except NoManifestError:
        raise EvaluateError(f"{shards}: no manifest.json (not a shards folder?)") from None
    except ContractError as error:
        raise EvaluateError(str(error)) from error


def read_episode(
    shards: Path, entry: EpisodeRecord, cameras: tuple[str, ...], image_size: int | None = None
) -> DemoEpisode:
    """The frames of manifest episode `entry`, images resized to `image_size` when given."""
    try:
        (rows,) = read_episodes(shards, [entry], cameras)
        images = {
            cam: np.stack([decode_jpeg(j, image_size) for j in rows.images[cam]])
            for cam in cameras
        }
    except ContractError as error:
        raise EvaluateError(f"{error} (cameras asked: {list(cameras)})") from error
    return DemoEpisode(
        episode_id=entry.episode_id,
        task=rows.task,
        instruction=rows.instruction,
        frame_index=np.arange(rows.frames, dtype=np.int64),
        images=images,
        state=rows.state,
        segment_start=rows.segment_start(),
        boundary=tuple(rows.boundary()),
        skill_id=rows.skill_id(),
    )


def task_episodes(
    shards: Path,
    task: str,
    episode_ids: tuple[str, ...] | None,
    cameras: tuple[str, ...],
    image_size: int | None = None,
    limit: int | None = None,
) -> list[DemoEpisode]:
    """Up to `limit` demos of `task`: those named in `episode_ids` (the held-out ones, in that
    order), or every demo of the task when None."""
    entries = [e for e in manifest_episodes(shards) if e.task == task]
    if episode_ids is not None:
        by_id = {e.episode_id: e for e in entries}
        missing = [i for i in episode_ids if i not in by_id]
        if missing:
            raise EvaluateError(f"{shards}: held-out episode(s) {missing} of {task} not found")
        entries = [by_id[i] for i in episode_ids]
    if not entries:
        raise EvaluateError(f"{shards}: no demos of task {task!r}")
    return [read_episode(shards, e, cameras, image_size) for e in entries[:limit]]
