"""The shard writer: annotated episodes as rows, and an append-only part writer.

zstd-compressed, one row group per episode. Parts are written under a temporary name and
renamed when complete; an existing part is never opened for writing again, so appending a run
leaves every earlier file byte-identical. `sce-annotate` is the only writer.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from contract import atomic
from contract.schema import IMAGE_PREFIX, REPEATED_STRINGS, image_column


@dataclass(frozen=True)
class EpisodeRows:
    """One annotated episode, as the writer takes it and the reader gives it back.

    state float32 (T, D); action float32 (T, A); images camera -> T JPEG byte strings;
    segments: (start, end exclusive, boundary) per segment; skills: (id, name) per segment.
    """

    episode_id: str
    episode_index: int
    task: str
    task_index: int
    instruction: str
    timestamps: np.ndarray
    state: np.ndarray
    action: np.ndarray
    images: dict[str, Sequence[bytes]]
    segments: Sequence[tuple[int, int, str]]
    skills: Sequence[tuple[int, str]]

    @property
    def frames(self) -> int:
        return int(self.timestamps.shape[0])

    def segment_index(self) -> np.ndarray:
        """int64 (T,): the segment of every frame (the per-frame columns derive from it)."""
        seg_of_frame = np.empty(self.frames, dtype=np.int64)
        for index, (start, end, _) in enumerate(self.segments):
            seg_of_frame[start:end] = index
        return seg_of_frame

    def segment_start(self) -> np.ndarray:
        """int64 (T,): the first frame of every frame's segment."""
        starts = np.array([s for s, _, _ in self.segments], dtype=np.int64)
        return np.take(starts, self.segment_index())

    def segment_end(self) -> np.ndarray:
        """int64 (T,): one past the last frame of every frame's segment."""
        ends = np.array([e for _, e, _ in self.segments], dtype=np.int64)
        return np.take(ends, self.segment_index())

    def boundary(self) -> list[str]:
        """Why every frame's segment starts ("start", "gripper", "motion")."""
        return [self.segments[i][2] for i in self.segment_index()]

    def skill_id(self) -> np.ndarray:
        """int64 (T,): every frame's skill id."""
        ids = np.array([sid for sid, _ in self.skills], dtype=np.int64)
        return np.take(ids, self.segment_index())

    def skill(self) -> list[str]:
        """Every frame's skill name."""
        return [self.skills[i][1] for i in self.segment_index()]

    def table(self, target: pa.Schema) -> pa.Table:
        frames = self.frames
        width = self.state.shape[1]
        columns: dict[str, pa.Array] = {
            "episode_id": pa.array([self.episode_id] * frames, pa.string()),
            "episode_index": pa.array(np.full(frames, self.episode_index, np.int64)),
            "task": pa.array([self.task] * frames, pa.string()),
            "task_index": pa.array(np.full(frames, self.task_index, np.int64)),
            "instruction": pa.array([self.instruction] * frames, pa.string()),
            "frame_index": pa.array(np.arange(frames, dtype=np.int64)),
            "timestamp": pa.array(self.timestamps.astype(np.float64)),
            **{
                image_column(cam): pa.array(list(jpegs), pa.binary())
                for cam, jpegs in self.images.items()
            },
            "observation.state": pa.FixedSizeListArray.from_arrays(
                pa.array(self.state.astype(np.float32).reshape(-1)), width
            ),
            "action": pa.FixedSizeListArray.from_arrays(
                pa.array(self.action.astype(np.float32).reshape(-1)), self.action.shape[1]
            ),
            "skill_id": pa.array(self.skill_id()),
            "skill": pa.array(self.skill(), pa.string()),
            "segment_index": pa.array(self.segment_index()),
            "segment_start": pa.array(self.segment_start()),
            "segment_end": pa.array(self.segment_end()),
            "boundary": pa.array(self.boundary(), pa.string()),
        }
        return pa.table([columns[f.name] for f in target], schema=target)


def write_part(path: Path, episodes: Sequence[EpisodeRows], target: pa.Schema) -> int:
    """Write one part (a row group per episode) atomically; returns the rows written."""
    rows = 0
    # JPEG bytes do not compress: zstd on them only costs CPU in the (serial) writer.
    compression = {f.name: "none" if f.name.startswith(IMAGE_PREFIX) else "zstd" for f in target}
    with atomic.atomic_path(path) as tmp, pq.ParquetWriter(
        tmp,
        target,
        compression=compression,
        use_dictionary=list(REPEATED_STRINGS),
    ) as writer:
        for episode in episodes:
            table = episode.table(target)
            writer.write_table(table, row_group_size=max(1, table.num_rows))
            rows += table.num_rows
    return rows
