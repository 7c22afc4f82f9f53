"""Message conversion, role assignment and demo assembly on hand-made messages (no files)."""

from __future__ import annotations

import base64
from collections.abc import Iterator
from typing import Any

import cv2
import numpy as np
import pytest

from annotate.demo import Source
from annotate.errors import BadInputError
from annotate.readers.base import ReadOptions
from annotate.readers.gripper import KNOWN_GAPS
from annotate.readers.ros.demo import TopicMessages, build_demo, task_from_stem
from annotate.readers.ros.messages import (
    Kind,
    MessageError,
    canonical_type,
    message_kind,
    stamp_ns,
    to_image,
    to_pose,
    to_vector,
)
from annotate.readers.ros.roles import (
    TopicInfo,
    assign_roles,
    camera_name,
    candidate_topics,
    read_topics,
    settle_roles,
)
from annotate.readers.topic_map import TopicMap, parse_topic_map

RNG = np.random.default_rng(0)
RGB = RNG.integers(0, 256, (4, 5, 3), dtype=np.uint8)


def raw(encoding: str, pixels: np.ndarray, pad: int = 0) -> dict[str, Any]:
    height, width = pixels.shape[:2]
    rows = pixels.reshape(height, -1)
    padded = np.concatenate([rows, np.zeros((height, pad), np.uint8)], axis=1)
    return {
        "encoding": encoding,
        "height": height,
        "width": width,
        "step": padded.shape[1],
        "data": padded.tobytes(),
    }


@pytest.mark.parametrize(
    "encoding, pixels",
    [
        ("rgb8", RGB),
        ("bgr8", RGB[..., ::-1]),
        ("rgba8", np.concatenate([RGB, np.full((4, 5, 1), 9, np.uint8)], axis=2)),
        ("bgra8", np.concatenate([RGB[..., ::-1], np.full((4, 5, 1), 9, np.uint8)], axis=2)),
    ],
)
def test_raw_encodings_become_rgb(encoding: str, pixels: np.ndarray) -> None:
    np.testing.assert_array_equal(to_image(raw(encoding, pixels), "sensor_msgs/msg/Image"), RGB)
    padded = raw(encoding, pixels, pad=3)  # rows padded to `step`
    np.testing.assert_array_equal(to_image(padded, "sensor_msgs/msg/Image"), RGB)


def test_mono_and_base64_json_images() -> None:
    gray = RGB[..., 0]
    image = to_image(raw("mono8", gray), "sensor_msgs/msg/Image")
    assert image.shape == (4, 5, 3) and np.all(image[..., 1] == gray)
    message = raw("rgb8", RGB)
    message["data"] = base64.b64encode(message["data"]).decode()
    np.testing.assert_array_equal(to_image(message, "foxglove.RawImage"), RGB)


def test_compressed_images_decode_to_rgb() -> None:
    ok, png = cv2.imencode(".png", cv2.cvtColor(RGB, cv2.COLOR_RGB2BGR))
    assert ok
    message = {"format": "png", "data": png.tobytes()}
    np.testing.assert_array_equal(to_image(message, "sensor_msgs/msg/CompressedImage"), RGB)
    with pytest.raises(MessageError):
        to_image({"format": "png", "data": b"not a png"}, "sensor_msgs/msg/CompressedImage")
    with pytest.raises(MessageError):
        to_image({"format": "16UC1; compressedDepth", "data": png.tobytes()}, "x")


@pytest.mark.parametrize(
    "message",
    [
        {"encoding": "16UC1", "height": 1, "width": 1, "step": 2, "data": b"\x00\x00"},
        {"encoding": "rgb8", "height": 2, "width": 2, "step": 6, "data": b"\x00" * 5},
        {"encoding": "rgb8", "height": 1, "width": 1, "step": 3, "data": "%%% not base64"},
    ],
)
def test_bad_raw_images_say_why(message: dict[str, Any]) -> None:
    with pytest.raises(MessageError):
        to_image(message, "sensor_msgs/msg/Image")


POSE = {"position": {"x": 1, "y": 2, "z": 3}, "orientation": {"x": 0, "y": 0, "z": 0, "w": 1}}
EXPECTED = [1, 2, 3, 0, 0, 0, 1]


@pytest.mark.parametrize(
    "message",
    [
        POSE,
        {"header": {}, "pose": POSE},
        {"pose": {"pose": POSE, "covariance": []}},
        {"transform": {"translation": POSE["position"], "rotation": POSE["orientation"]}},
        {"timestamp": {}, "poses": [POSE, {}]},
    ],
    ids=["Pose", "PoseStamped", "PoseWithCovarianceStamped", "TransformStamped", "PosesInFrame"],
)
def test_pose_shapes(message: dict[str, Any]) -> None:
    np.testing.assert_array_equal(to_pose(message), EXPECTED)


def test_vectors_stamps_and_kinds() -> None:
    twist = {"linear": {"x": 1, "y": 2, "z": 3}, "angular": {"x": 4, "y": 5, "z": 6}}
    np.testing.assert_array_equal(
        to_vector({"twist": twist}, "geometry_msgs/msg/TwistStamped"), [1, 2, 3, 4, 5, 6]
    )
    np.testing.assert_array_equal(to_vector({"data": 0.5}, "std_msgs/msg/Float32"), [0.5])
    multi = {"layout": {"dim": [], "data_offset": 1}, "data": [9, 1, 2]}
    np.testing.assert_array_equal(to_vector(multi, "std_msgs/msg/Float64MultiArray"), [1, 2])
    assert stamp_ns({"header": {"stamp": {"sec": 2, "nanosec": 5}}}, 7) == 2_000_000_005
    assert stamp_ns({"timestamp": {"sec": 2, "nsec": 5}}, 7) == 2_000_000_005  # Foxglove
    assert stamp_ns({"header": {"stamp": {"sec": 0, "nanosec": 0}}}, 7) == 7  # unstamped
    assert stamp_ns({"data": [1.0]}, 7) == 7
    assert canonical_type("sensor_msgs/Image") == "sensor_msgs/msg/Image"
    assert message_kind("tf2_msgs/msg/TFMessage") is None
    assert message_kind("my.Pose", frozenset({"position", "orientation"})) is Kind.POSE


@pytest.mark.parametrize(
    "topic, name",
    [
        ("/camera/agentview/image_raw", "agentview"),
        ("/camera/eye_in_hand/image_raw/compressed", "eye_in_hand"),
        ("/kinect_head/rgb/image_color", "kinect_head_rgb"),
        ("/image_raw", "camera"),
    ],
)
def test_camera_names_come_from_topics(topic: str, name: str) -> None:
    assert camera_name(topic) == name


def test_autodetection_prefers_meaningful_names_and_skips_ambiguity() -> None:
    listing = [
        TopicInfo("/cam/depth/image_raw", "sensor_msgs/msg/Image", 5),
        TopicInfo("/front/image_raw", "sensor_msgs/msg/Image", 5),
        TopicInfo("/base_pose", "geometry_msgs/msg/PoseStamped", 5),
        TopicInfo("/arm/eef_pose", "geometry_msgs/msg/PoseStamped", 5),
        TopicInfo("/joint_states", "sensor_msgs/JointState", 5),
        TopicInfo("/gripper/command", "std_msgs/msg/Float64MultiArray", 5),
        TopicInfo("/arm/command", "std_msgs/msg/Float64MultiArray", 5),
        TopicInfo("/chatter", "std_msgs/msg/String", 5),
        TopicInfo("/log", "std_msgs/msg/String", 5),
        TopicInfo("/empty/action", "std_msgs/msg/Float64MultiArray", 0),
    ]
    roles = assign_roles(listing, TopicMap(), {"/joint_states": ("j1", "j2", "left_finger")})
    assert roles.cameras == {"front": "/front/image_raw"}  # depth is not a camera
    assert roles.eef_pose == "/arm/eef_pose" and roles.joints == roles.gripper == "/joint_states"
    assert roles.action == "/arm/command" and roles.instruction is None
    assert any("String topics" in note for note in roles.notes)
    assert roles.missing() == ()
    arm_only = assign_roles(listing, TopicMap(), {"/joint_states": ("j1", "j2")})
    assert arm_only.gripper == "/gripper/command"  # a gripper-named vector instead
    mapped = assign_roles(listing, parse_topic_map({"action": "/nope", "instruction": "/log"}))
    assert (
        mapped.action is None and mapped.instruction == "/log" and mapped.missing() == ("action",)
    )


@pytest.mark.parametrize("names", [("j1", "left_finger"), ("j1",), ("left_finger",)])
def test_one_pass_settles_the_roles_on_the_first_joint_state(names: tuple[str, ...]) -> None:
    listing = [
        TopicInfo("/front/image_raw", "sensor_msgs/msg/Image", 2),
        TopicInfo("/arm/eef_pose", "geometry_msgs/msg/PoseStamped", 2),
        TopicInfo("/joint_states", "sensor_msgs/msg/JointState", 2),
        TopicInfo("/gripper/command", "std_msgs/msg/Float64MultiArray", 2),
        TopicInfo("/arm/command", "std_msgs/msg/Float64MultiArray", 2),
        TopicInfo("/cloud", "sensor_msgs/msg/PointCloud2", 2),
    ]
    # Whatever the names turn out to be, the candidates hold every topic the roles read.
    expected = assign_roles(listing, TopicMap(), {"/joint_states": names})
    candidates = candidate_topics(listing, TopicMap())
    assert read_topics(expected) <= candidates and "/cloud" not in candidates
    order = ["/front/image_raw", "/arm/eef_pose", "/joint_states", "/gripper/command"]
    order += ["/arm/command", "/front/image_raw", "/joint_states", "/arm/eef_pose"]
    pairs = [(topic, (topic, i)) for i, topic in enumerate(order)]
    consumed: list[str] = []
    seen: dict[str, Any] = {}

    def stream() -> Iterator[tuple[str, tuple[str, int]]]:
        for topic, message in pairs:
            consumed.append(topic)
            yield topic, message

    def names_of(first: dict[str, Any]) -> dict[str, tuple[str, ...]]:
        seen.update(first)
        return {"/joint_states": names}

    roles, rest = settle_roles(listing, TopicMap(), stream(), names_of)
    assert roles == expected and seen == {"/joint_states": ("/joint_states", 2)}
    assert len(consumed) == 3  # read up to the first JointState message, no further
    assert list(rest) == [pair for pair in pairs if pair[0] in read_topics(roles)]


def test_a_task_named_string_topic_is_the_task_not_the_instruction() -> None:
    base = [
        TopicInfo("/robot/eef_pose", "geometry_msgs/msg/PoseStamped", 5),
        TopicInfo("/robot/joint_states", "sensor_msgs/msg/JointState", 5),
        TopicInfo("/robot/action", "std_msgs/msg/Float64MultiArray", 5),
    ]
    string = "std_msgs/msg/String"
    recorder = [
        *base,
        TopicInfo("/task/instruction", string, 1),
        TopicInfo("/task/name", string, 1),
    ]
    roles = assign_roles(recorder, TopicMap())
    assert (roles.task, roles.instruction) == ("/task/name", "/task/instruction")
    assert roles.topic_roles()["/task/name"] == "task" and roles.missing() == ()
    assert "/task/name" not in roles.stream_topics()
    # Alone, the task topic is still no instruction.
    alone = assign_roles([*base, TopicInfo("/task/name", string, 1)], TopicMap())
    assert (alone.task, alone.instruction) == ("/task/name", None)
    # A task-named topic is never an instruction candidate, even with the task mapped
    # (/meta/task_id would sort first among the instruction-named topics).
    other = [*base, TopicInfo("/meta/task_id", string, 1), TopicInfo("/robot/prompt", string, 1)]
    for topic_map in (TopicMap(), parse_topic_map({"task": {"text": "lift"}})):
        assert assign_roles(other, topic_map).instruction == "/robot/prompt"
    mapped = assign_roles(other, parse_topic_map({"task": {"text": "lift"}}))
    assert mapped.task is None and mapped.task_text == "lift"
    chosen = assign_roles(recorder, parse_topic_map({"task": "/task/instruction"}))
    assert chosen.task == "/task/instruction" and chosen.instruction is None


def messages(topic: str, msgtype: str, stamps: list[int], values: list[Any]) -> TopicMessages:
    return TopicMessages(topic, msgtype, np.array(stamps, dtype=np.int64), values)


def assemble(
    joint_names: tuple[str, ...],
    fingers: list[list[float]],
    topic_map: TopicMap | None = None,
    extra: dict[str, list[Any]] | None = None,
    **options: Any,
):
    count = len(fingers)
    stamps = [1_000_000_000 + i * 50_000_000 for i in range(count)]
    arm = [n for n in joint_names if "finger" not in n]
    topics = {
        "/pose": messages("/pose", "geometry_msgs/msg/Pose", stamps, [POSE] * count),
        "/js": messages(
            "/js",
            "sensor_msgs/msg/JointState",
            stamps,
            [{"name": list(joint_names), "position": [0.1] * len(arm) + f} for f in fingers],
        ),
        "/action": messages("/action", "std_msgs/msg/Float32", stamps, [{"data": 1.0}] * count),
    }
    for topic, values in (extra or {}).items():  # String topics, published at the first stamp
        topics[topic] = messages(topic, "std_msgs/msg/String", stamps[:1] * len(values), values)
    listing = [TopicInfo(t.topic, t.type, count) for t in topics.values()]
    roles = assign_roles(listing, topic_map or TopicMap(), {"/js": joint_names})
    source = Source("/data/robot_007.bag", "rosbag1", "0" * 64, "robot_007.bag")
    return build_demo(source, roles, topics, TopicMap(), ReadOptions(**options))


def test_panda_fingers_use_the_known_gap_others_the_observed_range() -> None:
    fingers = [[0.01, -0.01], [0.02, -0.02], [0.03, -0.03]]
    panda = assemble(("panda_joint1", "panda_finger_joint1", "panda_finger_joint2"), fingers)
    np.testing.assert_allclose(panda.gripper, np.array([0.02, 0.04, 0.06]) / KNOWN_GAPS["panda"][1])
    other = assemble(("shoulder", "left_finger", "right_finger"), fingers)
    np.testing.assert_allclose(other.gripper, [0.0, 0.5, 1.0], atol=1e-6)
    assert other.task == "robot" and other.instruction == "" and other.images == {}
    assert other.joints is not None and other.joints.shape == (3, 1)
    assert any("no language instruction" in w for w in other.sync.warnings)
    assert task_from_stem("lift_012") == "lift" and task_from_stem("017") == "017"


def test_task_comes_from_the_task_topic_then_the_instruction_then_the_file() -> None:
    def texts(task: str | None, instruction: str | None = "Pick up the red cube"):
        extra = {}
        if instruction is not None:
            extra["/task/instruction"] = [{"data": instruction}]
        if task is not None:
            extra["/task/name"] = [{"data": task}]
        demo = assemble(("panda_joint1", "panda_finger_joint1"), [[0.01]] * 3, extra=extra)
        return demo.task, demo.instruction

    assert texts("Nut Assembly Round") == ("nut-assembly-round", "Pick up the red cube")
    assert texts("lift") == ("lift", "Pick up the red cube")
    assert texts("  ") == ("pick-up-the-red-cube", "Pick up the red cube")  # blank: the slug
    assert texts(None) == ("pick-up-the-red-cube", "Pick up the red cube")
    assert texts("lift", None) == ("lift", "")
    assert texts(None, None) == ("robot", "")  # robot_007.bag


def test_assembly_errors_name_the_file_and_topic() -> None:
    with pytest.raises(BadInputError) as info:
        assemble(("shoulder", "elbow"), [[], []])
    assert "missing required roles: gripper" in info.value.reason
    with pytest.raises(BadInputError) as info:  # mapped, but it has no finger joints
        assemble(("shoulder", "elbow"), [[], []], parse_topic_map({"gripper": "/js"}))
    assert info.value.topic == "/js" and str(info.value).startswith("/data/robot_007.bag")
