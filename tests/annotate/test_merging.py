"""Adjacent segments grounded to one skill merge: the function, and the shards it gives on a
real teleoperation demo (tests/data/robosuite-human, stub grounder, a few seconds)."""

from __future__ import annotations

import itertools
import json
import shutil
from collections import Counter
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from annotate.config import AnnotateConfig
from annotate.merging import merge_same_skill
from annotate.pipeline import annotate
from contract.schema import SCHEMA_VERSION

HUMAN = Path(__file__).resolve().parents[1] / "data" / "robosuite-human"


def test_runs_of_one_skill_become_one_segment() -> None:
    segments = [(0, 10, "start"), (10, 14, "motion"), (14, 20, "gripper"), (20, 31, "motion"),
                (31, 40, "motion"), (40, 45, "gripper")]
    skills = [(0, "reach"), (0, "reach"), (1, "grasp"), (2, "lift"), (2, "lift"), (0, "reach")]
    merged, names = merge_same_skill(segments, skills)
    assert merged == ((0, 14, "start"), (14, 20, "gripper"), (20, 40, "motion"),
                      (40, 45, "gripper"))
    assert names == ((0, "reach"), (1, "grasp"), (2, "lift"), (0, "reach"))
    # Nothing to merge: unchanged; a mismatch is a bug of the caller.
    assert merge_same_skill(merged, names) == (merged, names)
    with pytest.raises(ValueError):
        merge_same_skill(segments, skills[:-1])


def test_the_shards_of_a_real_demo_hold_skills_not_pauses(tmp_path: Path) -> None:
    demos = tmp_path / "demos"
    demos.mkdir()
    shutil.copy2(HUMAN / "rs101_panda_pick-place.hdf5", demos)
    out = tmp_path / "shards"
    summary = annotate(demos, out, AnnotateConfig(), progress=False)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["schema_version"] == SCHEMA_VERSION == 2
    (episode,) = manifest["episodes"]
    assert episode["gripper_source"] == "opening+command"
    assert episode["segments"] == summary.segments < episode["phase1_segments"]
    assert summary.gripper_sources == {"opening+command": 1}
    table = pq.read_table(out / episode["file"]).to_pydict()
    runs = sorted({(s, e, k, b) for s, e, k, b in zip(
        table["segment_start"], table["segment_end"], table["skill_id"], table["boundary"],
        strict=True)})
    assert [r[0] for r in runs[1:]] == [r[1] for r in runs[:-1]]  # contiguous
    assert all(a[2] != b[2] for a, b in itertools.pairwise(runs))  # no repeated skill
    assert sorted(set(table["segment_index"])) == list(range(len(runs))) == list(
        range(episode["segments"]))
    assert runs[0][3] == "start" and {r[3] for r in runs[1:]} <= {"gripper", "motion"}
    # Four pick-and-place cycles: four grasps and four releases, read as skills.
    sequence = summary.sequences[episode["task"]]
    assert sequence.count("grasp object") == 4 and sequence.count("release object") == 4
    assert all(a != b for a, b in itertools.pairwise(sequence))


def test_skill_counts_are_the_merged_segments_of_the_shards(tmp_path: Path) -> None:
    """The skill base counts, per skill, the segments the shards hold (after merging), in the
    skill and in its version's history; added + reused skills are the shards' segments."""
    demos = tmp_path / "demos"
    demos.mkdir()
    for name in ("rs101_panda_pick-place.hdf5", "rs141_panda_lift.hdf5"):
        shutil.copy2(HUMAN / name, demos)
    out = tmp_path / "shards"
    summary = annotate(demos, out, AnnotateConfig(), progress=False)
    assert summary.segments < summary.phase1_segments  # merging happened
    segments: set[tuple[str, int, int]] = set()
    for part in sorted(out.glob("data/*/*.parquet")):
        table = pq.read_table(part, columns=["episode_id", "segment_index", "skill_id"])
        segments |= set(zip(*table.to_pydict().values(), strict=True))
    in_shards = Counter(skill for _, _, skill in segments)
    assert sum(in_shards.values()) == summary.segments
    base = json.loads((out / "skillbase.json").read_text())
    assert {s["id"]: s["count"] for s in base["skills"]} == dict(in_shards)
    counted: Counter[int] = Counter()
    for entry in base["history"]:
        counted.update({int(k): v for k, v in entry["counted"].items()})
    assert counted == in_shards
    assert summary.skills_added == len(in_shards)
    assert summary.skills_added + summary.skills_reused == summary.segments
