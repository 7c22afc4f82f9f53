"""Topic map parsing: the documented schema, and one-line errors for every mistake."""

from __future__ import annotations

from pathlib import Path

import pytest

from annotate.errors import AnnotateError
from annotate.readers.gripper import GripperSpec
from annotate.readers.topic_map import RoleMap, TopicMap, load_topic_map, parse_topic_map

FULL = """\
reference: agentview
sync_rate: 10
staleness: {default: 0.2, /robot/action: 0.1}
cameras:
  agentview: {topic: /camera/agentview/image_raw}
  wrist: /camera/wrist/image_raw/compressed
eef_pose: {topic: /robot/eef_pose, field: pose}
joints: {topic: /robot/joint_states, names: [panda_joint1, panda_joint2]}
gripper: {topic: /robot/joint_states, names: [panda_finger_joint1], mode: fingers,
          range: [0.0, 0.08]}
action: {topic: /robot/action}
instruction: {text: open the drawer}
task: {text: open-drawer}
"""


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "topics.yaml"
    path.write_text(text, encoding="utf-8")
    return path


def test_the_documented_example_parses(tmp_path: Path) -> None:
    parsed = load_topic_map(write(tmp_path, FULL))
    assert parsed.reference == "agentview" and parsed.sync_rate == 10.0
    assert parsed.default_staleness == 0.2 and parsed.staleness == {"/robot/action": 0.1}
    assert parsed.cameras == {
        "agentview": RoleMap(topic="/camera/agentview/image_raw"),
        "wrist": RoleMap(topic="/camera/wrist/image_raw/compressed"),
    }
    assert parsed.eef_pose == RoleMap(topic="/robot/eef_pose", field="pose")
    assert parsed.joints is not None and parsed.joints.names == ("panda_joint1", "panda_joint2")
    assert parsed.gripper_spec == GripperSpec(mode="fingers", range=(0.0, 0.08))
    assert parsed.instruction == RoleMap(text="open the drawer")
    assert parsed.task is not None and parsed.task.text == "open-drawer"


def test_no_file_and_an_empty_file_mean_autodetect(tmp_path: Path) -> None:
    assert load_topic_map(None) == TopicMap()
    assert load_topic_map(write(tmp_path, "")) == TopicMap()
    assert parse_topic_map({"staleness": 0.3}).default_staleness == 0.3


@pytest.mark.parametrize(
    "text, words",
    [
        ("eef: /robot/eef_pose\n", "unknown keys"),
        ("cameras: [/a, /b]\n", "cameras must map"),
        ("eef_pose: 3\n", "eef_pose must be a topic name"),
        ("action: {topic: /a, colour: red}\n", "unknown keys"),
        ("action: {topic: /a, index: [1]}\n", "index must be [start, stop]"),
        ("gripper: {topic: /g, mode: squeeze}\n", "gripper.mode"),
        ("gripper: {topic: /g, range: [0.04, 0.04]}\n", "closed != open"),
        ("staleness: {default: fast}\n", "must be numbers"),
        ("staleness: {/a: -1}\n", "must be positive"),
        ("sync_rate: 0\n", "must be positive"),
        ("- just\n- a list\n", "must be a YAML mapping"),
        ("reference: [unclosed\n  cameras: {\n", "cannot read topic map"),
    ],
)
def test_mistakes_are_one_line_errors_naming_the_file(
    tmp_path: Path, text: str, words: str
) -> None:
    path = write(tmp_path, text)
    with pytest.raises(AnnotateError) as info:
        load_topic_map(path)
    message = str(info.value)
    assert "\n" not in message and message.startswith(str(path)) and words in message


def test_an_unreadable_file_is_a_one_line_error(tmp_path: Path) -> None:
    with pytest.raises(AnnotateError) as info:
        load_topic_map(tmp_path / "absent.yaml")
    assert "\n" not in str(info.value) and "cannot read topic map" in str(info.value)
