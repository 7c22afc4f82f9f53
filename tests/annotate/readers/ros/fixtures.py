"""Recordings for the ROS reader tests, made with the project's recorder and the real writers.

`recorded_episode()` records one 32 px Lift demo (once per test process); the rest write it, or
an edited copy of its ROS message stream (topics dropped, stamps moved, NaNs), with the
recorder's writers (sim.writers) or with the mcap/mcap_ros2/rosbags writers directly where a
test needs what the recorder never writes (small chunks, JSON channels, split bags).
"""

from __future__ import annotations

import base64
import dataclasses
import functools
import json
import shutil
import sqlite3
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml
from mcap.writer import Writer as JsonWriter
from mcap_ros2.writer import Writer as Ros2Writer
from rosbags import rosbag2
from rosbags.typesys import Stores, get_typestore

from sim import make_env
from sim.episode import RecordedEpisode
from sim.record import record_episode
from sim.writers import WriterOptions, output_name, topics, write_episode
from sim.writers.mcap import CHUNK_SIZE, _plain
from sim.writers.ros_messages import RosMessage, episode_messages
from sim.writers.rosbag import to_rosbags

SEED = 0
DATA = Path(__file__).resolve().parents[3] / "data"
CAMERAS = ("agentview", "eye_in_hand")
AGENTVIEW = "/camera/agentview/image_raw"
EYE_IN_HAND = "/camera/eye_in_hand/image_raw"


@functools.cache
def recorded_episode() -> RecordedEpisode:
    """One successful Lift demo at 32 px (recorded once per process, ~1-10 s)."""
    env = make_env("lift", cameras=CAMERAS, image_size=32)
    try:
        episode = record_episode(env, SEED)
    finally:
        env.close()
    assert episode is not None, "the Lift expert failed on the test seed"
    return episode


def camera_steps(episode: RecordedEpisode, stride: int = 2) -> np.ndarray:
    """The control steps the recorder publishes cameras on."""
    return np.arange(0, episode.length, stride)


def record(folder: Path, fmt: str, stem: str = "lift_000", **options: Any) -> Path:
    """The recorded episode written by the recorder's own writer."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / output_name(stem, fmt)
    return write_episode(recorded_episode(), path, fmt, WriterOptions(**options))


def stream(image_encoding: str = "raw") -> list[RosMessage]:
    """The recorder's ROS message stream of the episode (what every ROS writer publishes)."""
    options = WriterOptions(image_encoding=image_encoding)  # type: ignore[arg-type]
    return list(episode_messages(recorded_episode(), options))


def step_of(message: RosMessage) -> int:
    return round((message.log_time_ns - topics.BASE_TIME_NS) / 1e9 * 20)


def edit(
    messages: Iterable[RosMessage],
    topic: str,
    steps: Iterable[int] | None,
    change: Callable[[RosMessage], RosMessage | None],
) -> list[RosMessage]:
    """Apply `change` to `topic`'s messages at `steps` (None: all); None from it drops one."""
    chosen = None if steps is None else set(steps)
    out: list[RosMessage] = []
    for message in messages:
        if message.topic == topic and (chosen is None or step_of(message) in chosen):
            changed = change(message)
            if changed is not None:
                out.append(changed)
        else:
            out.append(message)
    return out


def drop(messages: Iterable[RosMessage], topic: str, steps: Iterable[int] | None = None):
    return edit(messages, topic, steps, lambda _: None)


def restamp(message: RosMessage, stamp_ns: int, log_too: bool = False) -> RosMessage:
    """A copy with another header stamp (and log time when `log_too`)."""
    sec, nanosec = divmod(stamp_ns, 1_000_000_000)
    header = {**message.fields["header"], "stamp": {"sec": sec, "nanosec": nanosec}}
    return dataclasses.replace(
        message,
        fields={**message.fields, "header": header},
        log_time_ns=stamp_ns if log_too else message.log_time_ns,
    )


def with_pose(message: RosMessage, x: float) -> RosMessage:
    pose = message.fields["pose"]
    position = {**pose["position"], "x": x}
    return dataclasses.replace(
        message, fields={**message.fields, "pose": {**pose, "position": position}}
    )


def write_mcap(messages: Sequence[RosMessage], path: Path, chunk_size: int = CHUNK_SIZE) -> Path:
    """ROS 2 CDR MCAP through mcap_ros2, as the recorder writes it but with any chunk size."""
    typestore = get_typestore(Stores.ROS2_HUMBLE)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("wb") as out:
        writer = Ros2Writer(out, chunk_size=chunk_size)
        schemas: dict[str, Any] = {}
        for message in messages:
            if message.msgtype not in schemas:
                text, _ = typestore.generate_msgdef(message.msgtype, ros_version=2)
                schemas[message.msgtype] = writer.register_msgdef(message.msgtype, text)
            writer.write_message(
                message.topic,
                schemas[message.msgtype],
                _plain(message.fields),
                log_time=message.log_time_ns,
                publish_time=message.log_time_ns,
            )
        writer.finish()
    return path


def write_rosbag2(
    messages: Sequence[RosMessage],
    path: Path,
    storage: str = "sqlite3",
    types: dict[str, str] | None = None,
) -> Path:
    """A rosbag2 folder through rosbags; `types` registers topics even without messages."""
    typestore = get_typestore(Stores.ROS2_HUMBLE)
    plugin = {"sqlite3": rosbag2.StoragePlugin.SQLITE3, "mcap": rosbag2.StoragePlugin.MCAP}
    types = types or {m.topic: m.msgtype for m in messages}
    with rosbag2.Writer(path, version=8, storage_plugin=plugin[storage]) as writer:
        connections = {
            topic: writer.add_connection(topic, msgtype, typestore=typestore)
            for topic, msgtype in types.items()
        }
        for message in messages:
            obj = to_rosbags(typestore, message.msgtype, message.fields)
            data = typestore.serialize_cdr(obj, message.msgtype)
            writer.write(connections[message.topic], message.log_time_ns, data)
    return path


def strip_definitions(bag: Path) -> Path:
    """Remove the message definitions a rosbags-written sqlite3 bag embeds (as old bags lack)."""
    for db in bag.glob("*.db3"):
        with sqlite3.connect(db) as connection:
            connection.execute("DELETE FROM message_definitions")
    return bag


def write_split_rosbag2(messages: Sequence[RosMessage], path: Path, split_step: int) -> Path:
    """A two-file sqlite3 bag (as `ros2 bag record --max-bag-size` leaves), split at a step."""
    types = {m.topic: m.msgtype for m in messages}
    parts = [
        [m for m in messages if step_of(m) < split_step],
        [m for m in messages if step_of(m) >= split_step],
    ]
    path.mkdir(parents=True)
    metas = []
    for index, part in enumerate(parts):
        tmp = path.parent / f".{path.name}_part{index}"
        write_rosbag2(part, tmp, types=types)
        shutil.move(tmp / f"{tmp.name}.db3", path / f"{path.name}_{index}.db3")
        metas.append(
            yaml.safe_load((tmp / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        )
        shutil.rmtree(tmp)
    merged = metas[0]
    merged["relative_file_paths"] = [f"{path.name}_{i}.db3" for i in range(len(parts))]
    merged["message_count"] = sum(m["message_count"] for m in metas)
    end = max(
        m["starting_time"]["nanoseconds_since_epoch"] + m["duration"]["nanoseconds"] for m in metas
    )
    merged["duration"]["nanoseconds"] = end - merged["starting_time"]["nanoseconds_since_epoch"]
    for i, entry in enumerate(merged["topics_with_message_count"]):
        entry["message_count"] = sum(
            m["topics_with_message_count"][i]["message_count"] for m in metas
        )
    merged["files"] = [
        {**f, "path": f"{path.name}_{i}.db3"} for i, m in enumerate(metas) for f in m["files"]
    ]
    text = yaml.safe_dump({"rosbag2_bagfile_information": merged}, sort_keys=False)
    (path / "metadata.yaml").write_text(text)
    return path


def _schema(title: str, properties: Sequence[str]) -> bytes:
    return json.dumps(
        {"title": title, "type": "object", "properties": {p: {} for p in properties}}
    ).encode()


def _b64(data: bytes) -> str:
    return base64.b64encode(data).decode("ascii")


def write_json_mcap(path: Path, generic_pose: bool = False) -> Path:
    """The episode as JSON channels: Foxglove RawImage, CompressedImage (png), PoseInFrame
    (or a generic {position, orientation} pose), and ROS-shaped JSON for the rest."""
    episode = recorded_episode()
    stamps = [topics.stamp_ns(t) for t in episode.timestamps]
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("wb") as out:
        writer = JsonWriter(out)
        writer.start(profile="", library="sce-tests")

        def channel(topic: str, title: str, properties: Sequence[str]) -> int:
            schema = writer.register_schema(title, "jsonschema", _schema(title, properties))
            return writer.register_channel(topic, "json", schema)

        pose_title = "custom.EefPose" if generic_pose else "foxglove.PoseInFrame"
        pose_props = ("timestamp", "position", "orientation") if generic_pose else ("pose",)
        ids = {
            "pose": channel("/robot/eef_pose", pose_title, pose_props),
            "raw": channel("/camera/agentview/image", "foxglove.RawImage", ("data",)),
            "png": channel(
                "/camera/eye_in_hand/image/compressed", "foxglove.CompressedImage", ("data",)
            ),
            "joints": channel("/robot/joint_states", "sensor_msgs/msg/JointState", ("name",)),
            "action": channel("/robot/action", "std_msgs/msg/Float64MultiArray", ("data",)),
            "text": channel("/task/instruction", "std_msgs/msg/String", ("data",)),
            "task": channel("/task/name", "std_msgs/msg/String", ("data",)),
        }

        def put(key: str, stamp: int, body: dict[str, Any]) -> None:
            data = json.dumps(body).encode()
            writer.add_message(ids[key], log_time=stamp, data=data, publish_time=stamp)

        put("text", stamps[0], {"data": episode.instruction})
        put("task", stamps[0], {"data": episode.task})
        for step, stamp in enumerate(stamps):
            sec, nsec = divmod(stamp, 1_000_000_000)
            when = {"sec": sec, "nsec": nsec}
            x, y, z = (float(v) for v in episode.eef_pos[step])
            qx, qy, qz, qw = (float(v) for v in episode.eef_quat[step])
            pose = {
                "position": {"x": x, "y": y, "z": z},
                "orientation": {"x": qx, "y": qy, "z": qz, "w": qw},
            }
            body = (
                {"timestamp": when, **pose}
                if generic_pose
                else {"timestamp": when, "frame_id": "world", "pose": pose}
            )
            put("pose", stamp, body)
            positions = np.concatenate([episode.joints[step], episode.gripper_qpos[step]])
            put(
                "joints",
                stamp,
                {
                    "header": {"stamp": {"sec": sec, "nanosec": nsec}, "frame_id": ""},
                    "name": list(topics.JOINT_NAMES),
                    "position": positions.tolist(),
                },
            )
            put(
                "action",
                stamp,
                {"layout": {"dim": [], "data_offset": 0}, "data": episode.actions[step].tolist()},
            )
            if step % 2 == 0:
                rgb = episode.images["agentview"][step]
                put(
                    "raw",
                    stamp,
                    {
                        "timestamp": when,
                        "frame_id": "agentview",
                        "encoding": "rgb8",
                        "width": rgb.shape[1],
                        "height": rgb.shape[0],
                        "step": 3 * rgb.shape[1],
                        "data": _b64(rgb.tobytes()),
                    },
                )
                bgr = cv2.cvtColor(episode.images["eye_in_hand"][step], cv2.COLOR_RGB2BGR)
                ok, png = cv2.imencode(".png", bgr)
                assert ok
                put(
                    "png",
                    stamp,
                    {
                        "timestamp": when,
                        "frame_id": "eye_in_hand",
                        "format": "png",
                        "data": _b64(png.tobytes()),
                    },
                )
        writer.finish()
    return path


def cut_points(size: int, count: int = 24) -> list[int]:
    """`count` truncation lengths spread over a file, plus the first and last bytes."""
    spread = np.linspace(1, size - 1, count).astype(int).tolist()
    return sorted({*spread, 4, 9, 13, 64, size - 16, size - 1})


def assert_matches_episode(
    demo: Any, steps: np.ndarray | None = None, images: bool = True, poses: bool = True
) -> None:
    """`demo` holds the recorded episode's values at `steps` (default: the camera steps)."""
    episode = recorded_episode()
    steps = camera_steps(episode) if steps is None else steps
    assert demo.length == len(steps)
    np.testing.assert_allclose(
        demo.timestamps, episode.timestamps[steps] - episode.timestamps[steps[0]], atol=1e-9
    )
    if poses:
        np.testing.assert_allclose(demo.eef_pos, episode.eef_pos[steps], atol=1e-6)
        np.testing.assert_allclose(demo.eef_quat, episode.eef_quat[steps], atol=1e-6)
    np.testing.assert_allclose(demo.joints, episode.joints[steps], atol=1e-6)
    np.testing.assert_allclose(demo.actions, episode.actions[steps], atol=1e-6)
    np.testing.assert_allclose(demo.gripper, episode.gripper[steps], atol=1e-6)
    if images:
        assert sorted(demo.images) == sorted(CAMERAS)
        for camera in CAMERAS:
            np.testing.assert_array_equal(demo.images[camera], episode.images[camera][steps])


def assert_same_demo(a: Any, b: Any, images: bool = True) -> None:
    """Two readings of one recording agree: frames, times, states (1e-6), images (exact)."""
    assert a.length == b.length
    assert (a.task, a.instruction) == (b.task, b.instruction)
    np.testing.assert_allclose(a.timestamps, b.timestamps, atol=1e-9)
    for name in ("eef_pos", "eef_quat", "gripper", "joints", "actions"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), atol=1e-6, err_msg=name)
    if images:
        assert sorted(a.images) == sorted(b.images)
        for camera in a.images:
            np.testing.assert_array_equal(a.images[camera], b.images[camera])
