"""Every real recording in tests/data (copied from ../shared/data/real) is read or inspected."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from annotate.errors import BadInputError
from annotate.readers import ReadOptions, detect, get_reader

DATA = Path(__file__).resolve().parents[1] / "data"
HUMAN = sorted((DATA / "robosuite-human").glob("*.hdf5"))
BAGS = sorted((DATA / "ros1-pr2").glob("*.bag")) + sorted((DATA / "ros2-rosbag2-tests").iterdir())


def test_all_six_human_demo_files_are_here() -> None:
    assert len(HUMAN) == 6


@pytest.mark.parametrize("path", HUMAN, ids=lambda p: p.name)
def test_human_demos_read_with_gripper_and_pose(path: Path) -> None:
    demos = list(get_reader(detect(path)).episodes(path, ReadOptions()))
    assert demos
    for demo in demos:
        assert demo.length > 200
        assert np.ptp(demo.eef_pos, axis=0).max() > 0.05  # the arm moves
        np.testing.assert_allclose(np.linalg.norm(demo.eef_quat, axis=1), 1.0, atol=1e-3)
        assert demo.gripper.min() >= 0.0 and demo.gripper.max() <= 1.0
        # the gripper signal moves (door never closes fully, but still varies)
        assert np.ptp(demo.gripper) > 0.3
        assert demo.timestamps[0] == 0.0 and np.all(np.diff(demo.timestamps) > 0)
        assert demo.actions.shape == (demo.length, 7)


@pytest.mark.parametrize("path", BAGS, ids=lambda p: p.name)
def test_real_bags_inspect_and_say_what_is_missing(path: Path) -> None:
    fmt = detect(path)
    assert fmt in ("rosbag1", "rosbag2")
    report = get_reader(fmt).inspect(path, ReadOptions())
    assert report.streams or report.notes
    # none of these bags has an end-effector pose or an action stream
    assert {"eef_pose", "action"} & set(report.missing)
    with pytest.raises(BadInputError) as info:
        list(get_reader(fmt).episodes(path, ReadOptions()))
    assert "\n" not in str(info.value) and str(path) in str(info.value)


def test_pr2_bag_reports_its_joint_states() -> None:
    path = DATA / "ros1-pr2" / "pr1012_sensors_2013.bag"
    report = get_reader("rosbag1").inspect(path, ReadOptions())
    joint_states = [s for s in report.streams if s.topic == "/joint_states"]
    assert joint_states and joint_states[0].count == 1325
    assert joint_states[0].rate_hz > 1.0
