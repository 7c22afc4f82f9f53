"""The stage plan: held-out and replay choices, stages files."""

from __future__ import annotations

from pathlib import Path

import pytest

from train.episodes import open_shards
from train.errors import TrainError
from train.stream import default_groups, plan_stages, read_stages_file


def test_default_stream_is_one_task_per_stage_in_manifest_order(shards: Path) -> None:
    index = open_shards(shards)
    assert default_groups(index, multitask=False) == [[t] for t in index.task_order]
    assert default_groups(index, multitask=True) == [list(index.task_order)]


def test_replay_is_reproducible_whole_demos_of_earlier_tasks_only(shards: Path) -> None:
    index = open_shards(shards)
    groups = default_groups(index, multitask=False)
    stages, heldout = plan_stages(index, groups, replay_per_task=1, heldout_per_task=1, seed=3)
    again, _ = plan_stages(index, groups, replay_per_task=1, heldout_per_task=1, seed=3)
    other, _ = plan_stages(index, groups, replay_per_task=1, heldout_per_task=1, seed=4)
    assert stages == again
    assert stages != other or len(index.episodes) <= 3
    task_of = {e.episode_id: e.task for e in index.episodes}
    for stage in stages:
        earlier = {t for s in stages[: stage.index] for t in s.tasks}
        assert {task_of[i] for i in stage.replay} == earlier
        assert {task_of[i] for i in stage.train} == set(stage.tasks)
        for task in stage.tasks:
            assert len(heldout[task]) == 1 and heldout[task][0] not in stage.train
    # replay comes from an earlier stage's training demos, never from its held-out ones
    for stage in stages:
        for episode in stage.replay:
            assert episode not in {i for ids in heldout.values() for i in ids}


def test_appending_a_task_keeps_the_earlier_choices(shards: Path) -> None:
    index = open_shards(shards)
    tasks = list(index.task_order)
    two, held_two = plan_stages(index, [[t] for t in tasks[:2]], 1, 1, seed=0)
    three, held_three = plan_stages(index, [[t] for t in tasks], 1, 1, seed=0, done=two)
    assert three[:2] == two
    assert all(held_three[t] == held_two[t] for t in tasks[:2])


def test_stages_file_groups_tasks_and_rejects_bad_files(tmp_path: Path, shards: Path) -> None:
    good = tmp_path / "stages.yaml"
    good.write_text("stages:\n  - lift\n  - [stack, pick-place-can]\n")
    assert read_stages_file(good) == [["lift"], ["stack", "pick-place-can"]]
    twice = tmp_path / "twice.yaml"
    twice.write_text("[lift, [lift, stack]]\n")
    with pytest.raises(TrainError, match="more than one stage"):
        read_stages_file(twice)
    empty = tmp_path / "empty.yaml"
    empty.write_text("{}\n")
    with pytest.raises(TrainError, match=str(empty)):
        read_stages_file(empty)
    with pytest.raises(TrainError, match="not in the shards"):
        plan_stages(open_shards(shards), [["door"]], 1, 1, seed=0)
