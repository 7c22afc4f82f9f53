"""The check before a run on a folder that mixes formats: every difference the shard writer would
refuse ("its layout differs from the shards'") is found from the inputs' metadata and first
messages, before any work, on files the real writers made: the recorder's HDF5 (h5py), MCAP
(mcap_ros2) and rosbag2 (rosbags) writers, h5py edits of them, and LeRobot datasets."""

from __future__ import annotations

import dataclasses
import re
import shutil
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from annotate.cli import app
from annotate.config import AnnotateConfig
from annotate.layout_check import misfits
from annotate.prepare import demo_shape
from annotate.readers import get_reader
from annotate.readers.base import EpisodeShape, ReadOptions
from contract.layout import Layout, state_names
from tests.annotate.readers.hdf5.test_hdf5 import write_robomimic
from tests.annotate.readers.lerobot import fixtures as lerobot_fixtures
from tests.annotate.readers.ros import fixtures as fx

Messages = list[Any]
ACTION, JOINTS = fx.topics.ACTION_TOPIC, fx.topics.JOINT_STATES_TOPIC
CAMERAS = tuple(sorted(fx.CAMERAS))


def _narrow_action(message: Any) -> Any:
    """The action message with its last value left out (width 6)."""
    data = message.fields["data"][:-1]
    layout = {**message.fields["layout"], "dim": [{"label": "action", "size": 6, "stride": 6}]}
    return dataclasses.replace(message, fields={**message.fields, "data": data, "layout": layout})


def _one_arm_joint_less(message: Any) -> Any:
    fields = message.fields
    narrowed = {**fields, "name": list(fields["name"])[1:], "position": fields["position"][1:]}
    return dataclasses.replace(message, fields=narrowed)


def _with_objects(path: Path) -> Path:
    """Every demo of an HDF5 file gains robomimic's object observation (h5py)."""
    with h5py.File(path, "r+") as file:
        for demo in file["data"].values():
            frames = demo["actions"].shape[0]
            demo.create_dataset("obs/object", data=np.zeros((frames, 3)))
    return path


def _without_cameras(path: Path) -> Path:
    with h5py.File(path, "r+") as file:
        for demo in file["data"].values():
            for name in [n for n in demo["obs"] if n.endswith("_rgb")]:
                del demo["obs"][name]
    return path


@pytest.fixture(scope="module")
def hdf5(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The recorded Lift demo as the recorder writes HDF5: two cameras, 7 joints, action 7."""
    return fx.record(tmp_path_factory.mktemp("hdf5"), "hdf5")


def mixed(root: Path, hdf5: Path, *, edit_hdf5: Callable[[Path], Path] = lambda p: p,
          mcap: Messages | None = None, bag: Messages | None = None) -> dict[str, Path]:
    """A folder with the HDF5 demo, an MCAP and a rosbag2 bag of the same episode's stream."""
    root.mkdir()
    stream = fx.stream()
    return {
        "hdf5": edit_hdf5(Path(shutil.copy2(hdf5, root / "a_lift.hdf5"))),
        "mcap": fx.write_mcap(mcap or stream, root / "b_lift_000.mcap"),
        "rosbag2": fx.write_rosbag2(bag or stream, root / "c_lift_000"),
    }


def config(**pipeline: Any) -> AnnotateConfig:
    base = AnnotateConfig()
    return replace(base, pipeline=replace(base.pipeline, **pipeline))


def reasons(inputs: dict[str, Path], settings: AnnotateConfig,
            shards: Layout | None = None) -> dict[str, str]:
    """format -> the reason its input does not fit."""
    names = {str(path): fmt for fmt, path in inputs.items()}
    return {names[m.path]: m.reason for m in misfits(list(names), settings, shards)}


def test_shapes_are_those_of_the_demos_the_readers_yield(hdf5: Path, tmp_path: Path) -> None:
    """What the check reads without decoding frames is what reading the episodes gives, for
    every reader (one HDF5 file may hold demos of several shapes)."""
    robomimic = tmp_path / "robomimic.hdf5"
    write_robomimic(robomimic)
    with h5py.File(robomimic, "r+") as file:  # demo_1 (9 frames) of another arm: 6 joints
        del file["data/demo_1/obs/robot0_joint_pos"]
        file["data/demo_1/obs/robot0_joint_pos"] = np.zeros((9, 6))
    no_action = fx.write_mcap([m for m in fx.stream() if m.topic != ACTION],
                              tmp_path / "no_action.mcap")
    inputs: list[tuple[str, Path, ReadOptions]] = [
        ("hdf5", hdf5, ReadOptions()),
        ("hdf5", robomimic, ReadOptions()),
        ("mcap", fx.write_mcap(fx.stream(), tmp_path / "lift.mcap"), ReadOptions()),
        ("mcap", no_action, ReadOptions(derive_actions=True)),
        ("rosbag2", fx.write_rosbag2(fx.stream(), tmp_path / "bag"), ReadOptions()),
        ("rosbag1", fx.record(tmp_path / "ros1", "rosbag1"), ReadOptions()),
        ("lerobot", lerobot_fixtures.build(tmp_path / "lerobot").root, ReadOptions()),
    ]
    for fmt, path, options in inputs:
        reader = get_reader(fmt)
        read = tuple(dict.fromkeys(demo_shape(d) for d in reader.episodes(path, options)))
        assert reader.shapes(path, options) == read, (fmt, path)
    cameras, objects = ("agentview", "robot0_eye_in_hand"), tuple(f"object.{i}" for i in range(14))
    assert get_reader("hdf5").shapes(robomimic, ReadOptions()) == (
        EpisodeShape(cameras, 7, 7, objects), EpisodeShape(cameras, 6, 7, objects))
    assert get_reader("mcap").shapes(no_action, ReadOptions(derive_actions=True)) == (
        EpisodeShape(CAMERAS, 7, 7),)


def test_a_mixed_folder_whose_layouts_agree_passes(hdf5: Path, tmp_path: Path) -> None:
    assert reasons(mixed(tmp_path / "demos", hdf5), AnnotateConfig()) == {}


def test_joint_counts_differ(hdf5: Path, tmp_path: Path) -> None:
    inputs = mixed(tmp_path / "demos", hdf5,
                   mcap=fx.edit(fx.stream(), JOINTS, None, _one_arm_joint_less))
    (reason,) = reasons(inputs, AnnotateConfig()).values()
    assert reason.startswith(f"{inputs['mcap']}: its layout (cameras [agentview, eye_in_hand], "
                             "6 joints, action width 7) differs from most inputs' (cameras "
                             "[agentview, eye_in_hand], 7 joints, action width 7)")
    assert "--state eef" in reason and "--skip-bad" in reason and "\n" not in reason


def test_action_widths_differ(hdf5: Path, tmp_path: Path) -> None:
    """--state eef keeps the action, so the message does not offer it."""
    inputs = mixed(tmp_path / "demos", hdf5, bag=fx.edit(fx.stream(), ACTION, None,
                                                         _narrow_action))
    got = reasons(inputs, AnnotateConfig())
    assert list(got) == ["rosbag2"] and "action width 6) differs" in got["rosbag2"]
    assert "--state eef" not in got["rosbag2"] and "another --out" in got["rosbag2"]
    # Also where the layout leaves the joints out.
    assert list(reasons(inputs, config(state="eef", cameras=("agentview",)))) == ["rosbag2"]


def test_the_object_observation_is_missing(hdf5: Path, tmp_path: Path) -> None:
    inputs = mixed(tmp_path / "demos", hdf5, edit_hdf5=_with_objects)
    assert reasons(inputs, AnnotateConfig()) == {}  # "robot": the objects are not stored
    got = reasons(inputs, config(state="robot+objects"))
    assert sorted(got) == ["mcap", "rosbag2"]
    assert got["mcap"] == (f"{inputs['mcap']}: no object observation (obs/object) for "
                           "--state robot+objects")


def test_a_named_camera_is_missing(hdf5: Path, tmp_path: Path) -> None:
    inputs = mixed(tmp_path / "demos", hdf5, edit_hdf5=_without_cameras)
    got = reasons(inputs, AnnotateConfig())
    assert list(got) == ["hdf5"] and "cameras [none], 7 joints" in got["hdf5"]
    got = reasons(inputs, config(cameras=("agentview",)))
    assert got == {"hdf5": f"{inputs['hdf5']}: no camera ['agentview'] (has [])"}
    got = reasons(inputs, config(state="eef", cameras=("agentview",)))
    assert list(got) == ["hdf5"]
    assert reasons(inputs, config(state="eef")) == {}  # no camera asked for: one layout


def test_the_shards_layout_is_the_reference(hdf5: Path, tmp_path: Path) -> None:
    inputs = mixed(tmp_path / "demos", hdf5)
    shards = Layout(state_names(7), 7, CAMERAS)
    assert reasons(inputs, AnnotateConfig(), shards) == {}
    got = reasons(inputs, AnnotateConfig(), Layout(state_names(6), 7, CAMERAS))
    assert sorted(got) == ["hdf5", "mcap", "rosbag2"]
    assert all("differs from the shards' (cameras [agentview, eye_in_hand], 6 joints" in r
               for r in got.values())


def test_the_run_stops_before_any_work_or_skips_the_misfit(hdf5: Path, tmp_path: Path) -> None:
    """The bag comes last and is the misfit: nothing is read, grounded or written before the
    run stops; --skip-bad leaves it out before the others are read."""
    inputs = mixed(tmp_path / "demos", hdf5, bag=fx.edit(fx.stream(), ACTION, None,
                                                         _narrow_action))
    runner, out = CliRunner(), tmp_path / "shards"
    failed = runner.invoke(app, [str(tmp_path / "demos"), "--out", str(out), "--quiet"])
    assert failed.exit_code == 1
    (line,) = failed.stderr.strip().splitlines()
    assert str(inputs["rosbag2"]) in line and "action width 6" in line
    assert not out.exists()
    skipped = runner.invoke(app, [str(tmp_path / "demos"), "--out", str(out), "--quiet",
                                  "--skip-bad"])
    assert skipped.exit_code == 0, skipped.output
    assert re.search(r"^inputs skipped +1$", skipped.stdout, re.MULTILINE)
    assert re.search(r"^episodes +2$", skipped.stdout, re.MULTILINE)
    assert str(inputs["rosbag2"]) in skipped.stderr


def test_one_format_folder_with_two_action_widths_stops_without_offering_eef(
    tmp_path: Path,
) -> None:
    """Two bags of one format reach the run's own check (the early one covers mixed formats):
    its message, too, offers --state eef only where the action widths agree."""
    demos = tmp_path / "demos"
    demos.mkdir()
    fx.write_rosbag2(fx.stream(), demos / "a_lift_000")
    fx.write_rosbag2(fx.edit(fx.stream(), ACTION, None, _narrow_action), demos / "b_lift_001")
    result = CliRunner().invoke(app, [str(demos), "--out", str(tmp_path / "shards")])
    assert result.exit_code != 0
    assert "its layout differs from the shards' in action_dim" in result.output
    assert "--skip-bad" in result.output and "--state eef" not in result.output
