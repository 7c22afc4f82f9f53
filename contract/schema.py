"""The Parquet schema of a shards part, its version, and where the parts live.

One row per timestep, Hive-partitioned by task (`data/task=<task>/part-NNNNN.parquet`), one row
group per episode, column names after LeRobot's where one exists (docs/DESIGN.md "Shards").
"""

from __future__ import annotations

import json
from pathlib import Path

import pyarrow as pa

from contract.layout import Layout

# 2: adjacent segments grounded to the same skill are merged (annotate.merging), so no two
# adjacent segments of an episode share a skill id; the columns are those of version 1.
SCHEMA_VERSION = 2
# The versions this code reads: version 1's columns are version 2's.
READABLE_VERSIONS = (1, 2)
DATA_DIR = "data"
BOUNDARIES = ("start", "gripper", "motion")
IMAGE_PREFIX = "observation.images."
IMAGE_FORMAT = "jpeg"
# The columns stored once per episode in every row (dictionary-encoded in the files).
REPEATED_STRINGS = ("episode_id", "task", "instruction", "skill", "boundary")


def image_column(camera: str) -> str:
    return f"{IMAGE_PREFIX}{camera}"


def schema(layout: Layout) -> pa.Schema:
    """The Arrow schema of every part; the layout travels in the schema metadata (`sce`)."""
    fields = [
        pa.field("episode_id", pa.string()),
        pa.field("episode_index", pa.int64()),
        pa.field("task", pa.string()),
        pa.field("task_index", pa.int64()),
        pa.field("instruction", pa.string()),
        pa.field("frame_index", pa.int64()),
        pa.field("timestamp", pa.float64()),
        *(pa.field(image_column(cam), pa.binary()) for cam in layout.cameras),
        pa.field("observation.state", pa.list_(pa.float32(), len(layout.state_names))),
        pa.field("action", pa.list_(pa.float32(), layout.action_dim)),
        pa.field("skill_id", pa.int64()),
        pa.field("skill", pa.string()),
        pa.field("segment_index", pa.int64()),
        pa.field("segment_start", pa.int64()),
        pa.field("segment_end", pa.int64()),
        pa.field("boundary", pa.string()),
    ]
    meta = {
        "schema_version": SCHEMA_VERSION,
        "image_format": IMAGE_FORMAT,
        **layout.to_json(),
    }
    return pa.schema(fields, metadata={b"sce": json.dumps(meta, sort_keys=True).encode()})


def part_path(root: Path, task: str, number: int) -> Path:
    """Deterministic part name: data/task=<task>/part-NNNNN.parquet."""
    return root / DATA_DIR / f"task={task}" / f"part-{number:05d}.parquet"


def part_prefix(task: str) -> str:
    """The relative name every part of `task` starts with (`part_path` minus the number)."""
    return f"{DATA_DIR}/task={task}/part-"
