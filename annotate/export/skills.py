"""The skill annotation inside a LeRobot dataset, in LeRobot's subtask convention.

LeRobot 0.4 and 0.5 (`docs/source/dataset_subtask.mdx`) carry subtask labels as a per-frame
`subtask_index` feature whose strings are in `meta/subtasks.parquet`; `LeRobotDataset` then
returns `item["subtask"]` beside `item["task"]`. A skill is a subtask here: `subtask_index` is
the skill's id in the skill base (ids are dense from 0, so the table is the base in id order).
What the convention has no place for rides along under names of our own:

- `segment_index` (per frame): which Phase 1 segment of the episode the frame is in, so two
  consecutive segments grounded in the same skill stay apart;
- `segments/from_frame`, `segments/to_frame` (exclusive), `segments/subtask_index`,
  `segments/boundary` (`start`, `gripper` or `motion`) in meta/episodes: one list entry per
  segment.

`read_skills` reads them back (the round-trip test and anyone re-importing an export).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq

from annotate.export.errors import ExportError
from annotate.export.lerobot_format import EPISODES_PATH, SUBTASKS_PATH, scalar
from contract.writer import EpisodeRows
from skillbase import SkillBase

SUBTASK_INDEX = "subtask_index"
SEGMENT_INDEX = "segment_index"
FROM_FRAME = "segments/from_frame"
TO_FRAME = "segments/to_frame"
SEGMENT_SUBTASK = "segments/subtask_index"
BOUNDARY = "segments/boundary"


def subtask_names(base: SkillBase, where: Path) -> list[str]:
    """The skill names in id order: row i of meta/subtasks.parquet is skill i."""
    ids = [s.id for s in base.skills]
    if ids != list(range(len(ids))):
        raise ExportError(f"{where}: skill ids are not dense from 0 ({ids[:8]}...)")
    return [s.name for s in base.skills]


def frame_features() -> dict[str, dict[str, Any]]:
    """The per-frame features in meta/info.json."""
    return {SUBTASK_INDEX: scalar("int64"), SEGMENT_INDEX: scalar("int64")}


def frame_columns(episode: EpisodeRows) -> dict[str, np.ndarray]:
    """Per-frame `subtask_index` and `segment_index` of one episode, int64 (T,)."""
    frames = int(episode.timestamps.shape[0])
    segment = np.empty(frames, dtype=np.int64)
    skill = np.empty(frames, dtype=np.int64)
    for index, ((start, end, _), (skill_id, _)) in enumerate(
        zip(episode.segments, episode.skills, strict=True)
    ):
        segment[start:end], skill[start:end] = index, skill_id
    return {SUBTASK_INDEX: skill, SEGMENT_INDEX: segment}


def episode_columns(episode: EpisodeRows) -> dict[str, list[Any]]:
    """The segment lists of one episode's meta/episodes row."""
    return {
        FROM_FRAME: [int(start) for start, _, _ in episode.segments],
        TO_FRAME: [int(end) for _, end, _ in episode.segments],
        SEGMENT_SUBTASK: [int(skill_id) for skill_id, _ in episode.skills],
        BOUNDARY: [str(boundary) for _, _, boundary in episode.segments],
    }


@dataclass(frozen=True)
class EpisodeSkills:
    """One exported episode's skill annotation, read back.

    subtask_index, segment_index: int64 (T,) per frame; segments: (from_frame, to_frame
    exclusive, boundary) per segment; skills: (skill id, name) per segment.
    """

    episode_index: int
    subtask_index: np.ndarray
    segment_index: np.ndarray
    segments: tuple[tuple[int, int, str], ...]
    skills: tuple[tuple[int, str], ...]


def read_skills(root: Path) -> list[EpisodeSkills]:
    """The skill annotation of every episode of an export, in episode_index order."""
    subtasks = pq.read_table(root / SUBTASKS_PATH)
    names = [str(n) for n in subtasks.column("__index_level_0__").to_pylist()]
    episodes = pq.read_table(
        root / EPISODES_PATH,
        columns=["episode_index", FROM_FRAME, TO_FRAME, SEGMENT_SUBTASK, BOUNDARY],
    ).to_pylist()
    frames: dict[int, tuple[list[int], list[int]]] = {}
    for file in sorted((root / "data").glob("*/*.parquet")):
        table = pq.read_table(file, columns=["episode_index", SUBTASK_INDEX, SEGMENT_INDEX])
        columns = [table.column(c).to_pylist() for c in table.column_names]
        for episode, subtask, segment in zip(*columns, strict=True):
            pair = frames.setdefault(int(episode), ([], []))
            pair[0].append(int(subtask))
            pair[1].append(int(segment))
    out = []
    for row in sorted(episodes, key=lambda r: int(r["episode_index"])):
        index = int(row["episode_index"])
        subtask, segment = frames.get(index, ([], []))
        out.append(
            EpisodeSkills(
                episode_index=index,
                subtask_index=np.array(subtask, dtype=np.int64),
                segment_index=np.array(segment, dtype=np.int64),
                segments=tuple(
                    (int(a), int(b), str(c))
                    for a, b, c in zip(row[FROM_FRAME], row[TO_FRAME], row[BOUNDARY], strict=True)
                ),
                skills=tuple((int(s), names[int(s)]) for s in row[SEGMENT_SUBTASK]),
            )
        )
    return out
