"""`manifest.json` as typed records: a round trip keeps every key, and the version is checked."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from contract import ContractError
from contract.errors import NoManifestError
from contract.layout import Layout, state_names
from contract.manifest import (
    MANIFEST,
    TOOL_VERSION,
    EpisodeRecord,
    Manifest,
    PartRecord,
    RunRecord,
    SkillBaseRecord,
    SourceRecord,
    load_or_new,
    read_manifest,
    save_manifest,
)
from contract.schema import SCHEMA_VERSION


def manifest() -> Manifest:
    return Manifest(
        layout=Layout(state_names(7), 7, ("agentview",)),
        tasks=["lift"],
        episodes=[EpisodeRecord(
            episode_id="e0", task="lift", frames=30, file="data/task=lift/part-00000.parquet",
            rows=(0, 30), episode_index=0, task_index=0, instruction="lift it", segments=2,
            phase1_segments=3, skills=(0, 1), gripper_source="opening", action="recorded",
            source=SourceRecord("/x/lift_000.hdf5", "hdf5", "ab", "demo_0"),
            dropped_frames={}, sync_warnings=(), run="run-0000-00000000",
        )],
        parts={"data/task=lift/part-00000.parquet": PartRecord(30, 1, "cd", "run-0000-00000000")},
        runs=[RunRecord(run="run-0000-00000000", inputs="/x", config={"a": 1},
                        skillbase_path="skillbase.json", started="t0", finished=None)],
        skillbase=SkillBaseRecord(version=1, sha256="ef", skills=2),
    )


def test_a_saved_manifest_reads_back_equal_and_writes_the_same_bytes(tmp_path: Path) -> None:
    save_manifest(manifest(), tmp_path)
    data = json.loads((tmp_path / MANIFEST).read_text())
    assert data["schema_version"] == SCHEMA_VERSION and data["tool_version"] == TOOL_VERSION
    assert data["runs"][0]["finished"] is None  # an unfinished run is written as one
    assert "skipped" not in data["runs"][0]  # optional fields it does not hold are left out
    back = read_manifest(tmp_path)
    assert back == manifest()
    assert back.episodes[0].source_name == "lift_000.hdf5#demo_0"
    first = (tmp_path / MANIFEST).read_bytes()
    save_manifest(back, tmp_path)
    assert (tmp_path / MANIFEST).read_bytes() == first
    assert not list(tmp_path.glob(".*"))


def test_keys_this_code_does_not_know_survive_a_rewrite(tmp_path: Path) -> None:
    save_manifest(manifest(), tmp_path)
    data = json.loads((tmp_path / MANIFEST).read_text())
    data["episodes"][0]["future_field"] = [1, 2]
    (tmp_path / MANIFEST).write_text(json.dumps(data))
    save_manifest(read_manifest(tmp_path), tmp_path)
    assert json.loads((tmp_path / MANIFEST).read_text())["episodes"][0]["future_field"] == [1, 2]


def test_missing_damaged_and_unknown_versions_are_errors(tmp_path: Path) -> None:
    with pytest.raises(NoManifestError, match="no manifest"):
        read_manifest(tmp_path)
    assert load_or_new(tmp_path) == Manifest()
    save_manifest(manifest(), tmp_path)
    data = json.loads((tmp_path / MANIFEST).read_text())
    (tmp_path / MANIFEST).write_text(json.dumps({**data, "schema_version": SCHEMA_VERSION + 1}))
    with pytest.raises(ContractError, match="schema version"):
        read_manifest(tmp_path)
    del data["episodes"][0]["rows"]
    (tmp_path / MANIFEST).write_text(json.dumps(data))
    with pytest.raises(ContractError, match="damaged manifest"):
        read_manifest(tmp_path)
    (tmp_path / MANIFEST).write_text("{not json")
    with pytest.raises(ContractError, match="unreadable manifest"):
        read_manifest(tmp_path)
