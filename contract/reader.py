"""The shard reader: a shards folder's manifest and its episodes, read back as written.

The manifest is the commit point, so only the episodes it lists are read, each from its own row
group (one per episode): a training stage touches the files of its own tasks and replay
episodes only. `EpisodeRows.table` writes a row group; `read_rows` is its inverse.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from contract.errors import ContractError
from contract.layout import Layout
from contract.manifest import SKILLBASE_COPY, EpisodeRecord, Manifest, read_manifest
from contract.schema import IMAGE_PREFIX, image_column
from contract.writer import EpisodeRows
from skillbase import SkillBaseError
from skillbase import load as load_skillbase


@dataclass(frozen=True)
class Shards:
    """An opened shards folder: its root and its manifest."""

    root: Path
    manifest: Manifest

    @property
    def layout(self) -> Layout | None:
        return self.manifest.layout

    @property
    def task_order(self) -> tuple[str, ...]:
        return tuple(self.manifest.tasks)

    @property
    def episodes(self) -> tuple[EpisodeRecord, ...]:
        return tuple(self.manifest.episodes)

    @property
    def row_layout(self) -> Layout:
        """The layout, for a folder that holds episodes (`ContractError` for one without)."""
        if self.manifest.layout is None:
            raise ContractError(f"{self.root}: the shards hold no episodes (no layout yet)")
        return self.manifest.layout

    @property
    def state_names(self) -> tuple[str, ...]:
        return self.row_layout.state_names

    @property
    def action_dim(self) -> int:
        return self.row_layout.action_dim

    @property
    def cameras(self) -> tuple[str, ...]:
        return self.row_layout.cameras

    @property
    def skillbase_version(self) -> int:
        """The version of the skill base the rows' skill ids refer to (0: none yet)."""
        return self.manifest.skillbase.version if self.manifest.skillbase else 0

    def by_task(self, task: str) -> list[EpisodeRecord]:
        return self.manifest.by_task(task)

    def by_id(self) -> dict[str, EpisodeRecord]:
        return self.manifest.by_id()

    def skill_names(self) -> dict[int, str]:
        """Skill id -> name, from the skill base copy in the shards folder ({} without one)."""
        path = self.root / SKILLBASE_COPY
        try:
            base = load_skillbase(path)
        except SkillBaseError as err:
            raise ContractError(str(err)) from err
        return {skill.id: skill.name for skill in base.skills}

    def read(
        self, records: Sequence[EpisodeRecord], cameras: Sequence[str] | None = None
    ) -> list[EpisodeRows]:
        """The episodes of `records`, in that order (see `read_episodes`)."""
        return read_episodes(self.root, records, cameras, self.layout)


def open_shards(root: Path) -> Shards:
    """Open shards folder `root` by its manifest (`read_manifest`'s errors)."""
    return Shards(root=root, manifest=read_manifest(root))


def _row_group(parquet: pq.ParquetFile, row_start: int, path: Path) -> int:
    offset = 0
    for index in range(parquet.metadata.num_row_groups):
        if offset == row_start:
            return index
        offset += parquet.metadata.row_group(index).num_rows
    raise ContractError(f"{path}: no row group starts at row {row_start} (shards out of date?)")


def _fixed(table: pa.Table, name: str) -> np.ndarray:
    array = table.column(name).combine_chunks()
    # pyarrow is untyped (Any): the annotation is what the column holds
    values: np.ndarray = array.values.to_numpy(zero_copy_only=False).astype(np.float32)
    return values.reshape(len(array), array.type.list_size)


def _episode(table: pa.Table) -> EpisodeRows:
    column = table.column
    segment = column("segment_index").to_numpy()
    firsts = np.flatnonzero(np.r_[True, segment[1:] != segment[:-1]])
    ends = column("segment_end").to_numpy()
    boundary, skill = column("boundary").to_pylist(), column("skill").to_pylist()
    skill_id = column("skill_id").to_numpy()
    return EpisodeRows(
        episode_id=str(column("episode_id")[0].as_py()),
        episode_index=int(column("episode_index")[0].as_py()),
        task=str(column("task")[0].as_py()),
        task_index=int(column("task_index")[0].as_py()),
        instruction=str(column("instruction")[0].as_py()),
        timestamps=column("timestamp").to_numpy().astype(np.float64),
        state=_fixed(table, "observation.state"),
        action=_fixed(table, "action"),
        images={
            n[len(IMAGE_PREFIX) :]: column(n).to_pylist()
            for n in table.column_names
            if n.startswith(IMAGE_PREFIX)
        },
        segments=[(int(f), int(ends[f]), str(boundary[f])) for f in firsts],
        skills=[(int(skill_id[f]), str(skill[f])) for f in firsts],
    )


def _columns(parquet: pq.ParquetFile, cameras: Sequence[str] | None) -> list[str]:
    names = parquet.schema_arrow.names
    if cameras is None:
        return list(names)
    return [n for n in names if not n.startswith(IMAGE_PREFIX)] + [image_column(c) for c in cameras]


def _read(parquet: pq.ParquetFile, row_start: int, cameras: Sequence[str] | None,
          path: Path) -> EpisodeRows:
    group = _row_group(parquet, row_start, path)
    try:
        table = parquet.read_row_group(group, columns=_columns(parquet, cameras))
        return _episode(table)
    except (OSError, ValueError, KeyError, IndexError, pa.ArrowException) as err:
        raise ContractError(f"{path}: unreadable row group {group} ({err})") from err


def read_rows(path: Path, row_start: int, cameras: Sequence[str] | None = None) -> EpisodeRows:
    """The episode whose row group starts at row `row_start` of part `path`, as written.

    cameras: the image columns to read (None: all; () leaves the JPEG columns unread). Raises
    `ContractError` naming the part when it is unreadable or no row group starts there.
    """
    try:
        with pq.ParquetFile(path) as parquet:
            return _read(parquet, row_start, cameras, path)
    except (OSError, pa.ArrowException) as err:
        raise ContractError(f"{path}: unreadable part ({err})") from err


def read_episodes(
    root: Path,
    records: Sequence[EpisodeRecord],
    cameras: Sequence[str] | None = None,
    layout: Layout | None = None,
) -> list[EpisodeRows]:
    """The manifest episodes `records` of shards folder `root`, in that order; each part is
    opened once. Checks that the rows are the episodes the manifest says (id and length) and,
    given the folder's `layout`, that it has the `cameras` asked for."""
    if layout is not None and cameras is not None:
        missing = [c for c in cameras if c not in layout.cameras]
        if missing:
            raise ContractError(f"{root}: shards have no camera {', '.join(missing)}")
    by_file: dict[str, list[EpisodeRecord]] = {}
    for record in records:
        by_file.setdefault(record.file, []).append(record)
    loaded: dict[str, EpisodeRows] = {}
    for file, group in by_file.items():
        path = root / file
        try:
            with pq.ParquetFile(path) as parquet:
                for record in group:
                    rows = _read(parquet, record.row_start, cameras, path)
                    if rows.frames != record.frames or rows.episode_id != record.episode_id:
                        raise ContractError(
                            f"{path}: rows of {record.episode_id} do not match the manifest"
                        )
                    loaded[record.episode_id] = rows
        except (OSError, pa.ArrowException) as err:
            raise ContractError(f"{path}: unreadable part ({err})") from err
    return [loaded[r.episode_id] for r in records]
