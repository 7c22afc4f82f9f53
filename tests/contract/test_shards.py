"""The shard writer and reader are inverses, and the reader checks rows against the manifest."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from contract import ContractError
from contract.layout import Layout, state_names
from contract.manifest import EpisodeRecord
from contract.reader import read_episodes, read_rows
from contract.schema import part_path, schema
from contract.writer import EpisodeRows, write_part

LAYOUT = Layout(state_names=state_names(2), action_dim=3, cameras=("front",))


def episode(episode_id: str, frames: int, index: int = 0) -> EpisodeRows:
    rng = np.random.default_rng(index)
    cut = frames // 2
    return EpisodeRows(
        episode_id=episode_id, episode_index=index, task="lift", task_index=0,
        instruction="pick up the cube", timestamps=np.arange(frames) / 20.0,
        state=rng.normal(size=(frames, len(LAYOUT.state_names))).astype(np.float32),
        action=rng.normal(size=(frames, 3)).astype(np.float32),
        images={"front": [bytes([i]) * 5 for i in range(frames)]},
        segments=[(0, cut, "start"), (cut, frames, "gripper")],
        skills=[(0, "reach cube"), (1, "grasp cube")],
    )


def test_read_rows_gives_back_what_write_part_wrote(tmp_path: Path) -> None:
    path = part_path(tmp_path, "lift", 0)
    written = [episode("a", 7), episode("b", 5, index=1)]
    assert write_part(path, written, schema(LAYOUT)) == 12
    assert not list(path.parent.glob(".*"))  # no temporary file survives
    back = read_rows(path, 7)
    original = written[1]
    assert back.episode_id == "b"
    assert (back.segments, back.skills) == (original.segments, original.skills)
    np.testing.assert_array_equal(back.state, original.state)
    np.testing.assert_array_equal(back.action, original.action)
    assert back.images == original.images
    np.testing.assert_array_equal(back.segment_start(), [0, 0, 2, 2, 2])
    assert read_rows(path, 0, cameras=()).images == {}


def test_the_reader_names_the_part_when_rows_are_not_the_manifests(tmp_path: Path) -> None:
    path = part_path(tmp_path, "lift", 0)
    write_part(path, [episode("a", 7)], schema(LAYOUT))
    file = str(path.relative_to(tmp_path))
    good = EpisodeRecord(episode_id="a", task="lift", frames=7, file=file, rows=(0, 7))
    (rows,) = read_episodes(tmp_path, [good], ("front",), LAYOUT)
    assert rows.frames == 7
    with pytest.raises(ContractError, match="do not match the manifest"):
        read_episodes(tmp_path, [EpisodeRecord("b", "lift", 7, file, (0, 7))])
    with pytest.raises(ContractError, match="no row group starts at row 3"):
        read_episodes(tmp_path, [EpisodeRecord("a", "lift", 4, file, (3, 7))])
    with pytest.raises(ContractError, match="no camera side"):
        read_episodes(tmp_path, [good], ("side",), LAYOUT)
    with pytest.raises(ContractError, match="unreadable part"):
        read_rows(tmp_path / "missing.parquet", 0)
