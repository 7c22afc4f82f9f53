"""Demo writers, checked by reading each format back with its own library (h5py, mcap, rosbags)."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import pickle
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import cv2
import h5py
import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader

from sim import SimError, make_env
from sim.episode import RecordedEpisode
from sim.observation import ARM_JOINTS, FINGER_JOINTS
from sim.record import record_episode
from sim.writers import FORMATS, WriterOptions, output_name, topics, write_episode
from sim.writers import mcap as mcap_writer
from sim.writers import rosbag as rosbag_writer
from sim.writers.ros_messages import RosMessage

SEED = 0

# name -> (format, options) for every ROS recording flavour.
ROS_CASES: dict[str, tuple[str, WriterOptions]] = {
    "mcap": ("mcap", WriterOptions()),
    "rosbag1": ("rosbag1", WriterOptions()),
    "rosbag2-sqlite3": ("rosbag2", WriterOptions(rosbag2_storage="sqlite3")),
    "rosbag2-mcap": ("rosbag2", WriterOptions(rosbag2_storage="mcap")),
}

# Decoded messages of one recording: topic -> [(log time ns, msgtype, message object)].
Recording = dict[str, list[tuple[int, str, Any]]]


@pytest.fixture(scope="module")
def episode() -> Iterator[RecordedEpisode]:
    env = make_env("lift", image_size=32)
    try:
        recorded = record_episode(env, SEED)
    finally:
        env.close()
    assert recorded is not None, "the Lift expert failed on the test seed"
    yield recorded


def _write(episode: RecordedEpisode, folder: Path, fmt: str, options: WriterOptions) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    return write_episode(episode, folder / output_name("demo", fmt), fmt, options)


def read_recording(path: Path, fmt: str) -> Recording:
    recording: Recording = {}
    if fmt == "mcap":
        with path.open("rb") as stream:
            reader = make_reader(stream, decoder_factories=[DecoderFactory()])
            assert reader.get_header().profile == "ros2"
            for schema, channel, message, decoded in reader.iter_decoded_messages():
                assert channel.message_encoding == "cdr"
                assert message.publish_time == message.log_time
                entry = (message.log_time, schema.name, decoded)
                recording.setdefault(channel.topic, []).append(entry)
    else:
        with AnyReader([path]) as reader:
            for connection, timestamp, raw in reader.messages():
                decoded = reader.deserialize(raw, connection.msgtype)
                entry = (timestamp, connection.msgtype, decoded)
                recording.setdefault(connection.topic, []).append(entry)
    return recording


def _stamp(message: Any) -> int:
    return int(message.header.stamp.sec) * 1_000_000_000 + int(message.header.stamp.nanosec)


def _rgb(message: Any, encoding: str) -> np.ndarray:
    data = np.frombuffer(bytes(message.data), dtype=np.uint8)
    if encoding == "raw":
        assert message.encoding == "rgb8" and message.is_bigendian == 0
        assert message.step == 3 * message.width
        return data.reshape(message.height, message.width, 3)
    assert message.format == encoding
    return cv2.cvtColor(cv2.imdecode(data, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)


def ros_trajectory(recording: Recording) -> dict[str, np.ndarray]:
    poses = [m for _, _, m in recording[topics.EEF_POSE_TOPIC]]
    joints = [m for _, _, m in recording[topics.JOINT_STATES_TOPIC]]
    actions = [m for _, _, m in recording[topics.ACTION_TOPIC]]
    return {
        "eef_pos": np.array(
            [[p.pose.position.x, p.pose.position.y, p.pose.position.z] for p in poses]
        ),
        "eef_quat": np.array(
            [
                [
                    p.pose.orientation.x,
                    p.pose.orientation.y,
                    p.pose.orientation.z,
                    p.pose.orientation.w,
                ]
                for p in poses
            ]
        ),
        "joints": np.array([list(j.position)[:7] for j in joints]),
        "gripper_qpos": np.array([list(j.position)[7:] for j in joints]),
        "actions": np.array([list(a.data) for a in actions]),
        "timestamps": np.array([topics.episode_time(_stamp(p)) for p in poses]),
    }


def axis_angle_to_quat(axis_angle: np.ndarray) -> np.ndarray:
    angle = np.linalg.norm(axis_angle, axis=1, keepdims=True)
    axis = np.divide(axis_angle, angle, out=np.zeros_like(axis_angle), where=angle > 0)
    return np.concatenate([axis * np.sin(angle / 2), np.cos(angle / 2)], axis=1)


def hdf5_trajectory(path: Path) -> dict[str, np.ndarray]:
    with h5py.File(path, "r") as file:
        demo = file["data/demo_0"]
        control_freq = json.loads(file["data"].attrs["env_args"])["env_kwargs"]["control_freq"]
        return {
            "eef_pos": demo["obs/ee_pos"][()],
            "eef_quat": axis_angle_to_quat(demo["obs/ee_ori"][()]),
            "joints": demo["obs/joint_states"][()],
            "gripper_qpos": demo["obs/gripper_states"][()],
            "actions": demo["actions"][()],
            "timestamps": np.arange(demo.attrs["num_samples"]) / control_freq,
        }


def assert_same_quats(actual: np.ndarray, expected: np.ndarray, atol: float) -> None:
    """q and -q are the same rotation."""
    sign = np.where(np.sum(actual * expected, axis=1, keepdims=True) < 0, -1.0, 1.0)
    np.testing.assert_allclose(actual * sign, expected, atol=atol)


def _files(folder: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()
    }


# ---------------------------------------------------------------------------------------------
# Registry and options


def test_registry_and_output_names() -> None:
    assert set(FORMATS) == {"hdf5", "mcap", "rosbag1", "rosbag2"}
    assert output_name("ep", "hdf5") == "ep.hdf5"
    assert output_name("ep", "mcap") == "ep.mcap"
    assert output_name("ep", "rosbag1") == "ep.bag"
    assert output_name("ep", "rosbag2") == "ep"
    with pytest.raises(SimError, match="unknown demo format"):
        output_name("ep", "parquet")


@pytest.mark.parametrize(
    "kwargs",
    [
        {"image_encoding": "bmp"},
        {"camera_stride": 0},
        {"camera_stride": True},
        {"rosbag2_storage": "db"},
    ],
)
def test_bad_options_are_refused(kwargs: dict[str, Any]) -> None:
    with pytest.raises(SimError):
        WriterOptions(**kwargs)


def test_unknown_format_writes_nothing(episode: RecordedEpisode, tmp_path: Path) -> None:
    with pytest.raises(SimError, match="unknown demo format"):
        write_episode(episode, tmp_path / "demo.x", "parquet", WriterOptions())
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------------------------------------
# HDF5 (LIBERO layout)


def test_hdf5_libero_layout(episode: RecordedEpisode, tmp_path: Path) -> None:
    path = _write(episode, tmp_path, "hdf5", WriterOptions())
    length = episode.length
    with h5py.File(path, "r") as file:
        data = file["data"]
        assert json.loads(data.attrs["problem_info"]) == {
            "problem_name": episode.task,
            "domain_name": "sce-sim",
            "language_instruction": episode.instruction,
        }
        assert json.loads(data.attrs["env_args"]) == {
            "type": 1,
            "env_name": episode.env_name,
            "env_kwargs": episode.env_kwargs,
        }
        assert data.attrs["num_demos"] == 1
        assert data.attrs["total"] == length
        assert data.attrs["macros_image_convention"] == "opengl"
        assert data.attrs["sce_task"] == episode.task
        assert data.attrs["sce_seed"] == episode.seed
        assert list(data) == ["demo_0"]

        demo = data["demo_0"]
        assert demo.attrs["num_samples"] == length
        assert demo.attrs["model_file"] == episode.model_xml
        np.testing.assert_array_equal(demo.attrs["init_state"], episode.states[0])
        for name, expected, dtype in [
            ("actions", episode.actions, np.float64),
            ("states", episode.states, np.float64),
            ("rewards", episode.rewards, episode.rewards.dtype),
            ("dones", episode.dones, np.uint8),
        ]:
            assert demo[name].dtype == dtype, name
            np.testing.assert_array_equal(demo[name][()], expected, err_msg=name)
        assert demo["dones"][-1] == 1

        obs = demo["obs"]
        for camera, frames in episode.images.items():
            images = obs[f"{camera}_rgb"]
            assert images.dtype == np.uint8 and images.shape == frames.shape
            assert images.attrs["image_convention"] == "opengl"
            assert images.chunks == (1, *frames.shape[1:])
            # Stored bottom-row-first: flipping back gives the episode's top-row-first frames.
            np.testing.assert_array_equal(images[()][:, ::-1], frames)
        np.testing.assert_array_equal(obs["ee_pos"][()], episode.eef_pos)
        np.testing.assert_array_equal(obs["gripper_states"][()], episode.gripper_qpos)
        np.testing.assert_array_equal(obs["joint_states"][()], episode.joints)
        ee_ori = obs["ee_ori"][()]
        assert ee_ori.shape == (length, 3) and obs["ee_states"].shape == (length, 6)
        np.testing.assert_array_equal(obs["ee_states"][()], np.hstack([episode.eef_pos, ee_ori]))
        assert_same_quats(axis_angle_to_quat(ee_ori), episode.eef_quat, atol=1e-6)


def test_hdf5_axis_angle_matches_robosuite(episode: RecordedEpisode, tmp_path: Path) -> None:
    from robosuite.utils.transform_utils import quat2axisangle

    path = _write(episode, tmp_path, "hdf5", WriterOptions())
    with h5py.File(path, "r") as file:
        ee_ori = file["data/demo_0/obs/ee_ori"][()]
    expected = np.stack([quat2axisangle(q.copy()) for q in episode.eef_quat])
    np.testing.assert_allclose(ee_ori, expected, atol=1e-12)


# ---------------------------------------------------------------------------------------------
# MCAP, rosbag1, rosbag2


@pytest.mark.parametrize("encoding", ["raw", "png", "jpeg"])
@pytest.mark.parametrize("case", list(ROS_CASES))
def test_ros_recording_round_trip(
    episode: RecordedEpisode, tmp_path: Path, case: str, encoding: str
) -> None:
    fmt, base = ROS_CASES[case]
    options = dataclasses.replace(base, image_encoding=encoding)
    recording = read_recording(_write(episode, tmp_path, fmt, options), fmt)
    length, stride = episode.length, options.camera_stride
    stamps = [topics.stamp_ns(t) for t in episode.timestamps]

    expected_types = topics.topic_types(tuple(episode.images), encoding)
    assert set(recording) == set(expected_types)
    assert len(expected_types) == 7
    for topic, messages in recording.items():
        assert {msgtype for _, msgtype, _ in messages} == {expected_types[topic]}, topic
        log_times = [log_time for log_time, _, _ in messages]
        assert log_times == sorted(log_times), topic

    ((log_time, _, instruction),) = recording[topics.INSTRUCTION_TOPIC]
    assert instruction.data == episode.instruction and log_time == stamps[0]
    ((log_time, _, task),) = recording[topics.TASK_TOPIC]
    assert task.data == episode.task == "lift" and log_time == stamps[0]

    for topic in (topics.EEF_POSE_TOPIC, topics.JOINT_STATES_TOPIC, topics.ACTION_TOPIC):
        assert [t for t, _, _ in recording[topic]] == stamps, topic
    for index, ((log_time, _, pose), (_, _, joint_state)) in enumerate(
        zip(recording[topics.EEF_POSE_TOPIC], recording[topics.JOINT_STATES_TOPIC], strict=True)
    ):
        assert _stamp(pose) == log_time and _stamp(joint_state) == log_time
        if fmt == "rosbag1":
            assert pose.header.seq == index and joint_state.header.seq == index
        assert pose.header.frame_id == "world"
        assert list(joint_state.name) == [*ARM_JOINTS, *FINGER_JOINTS]
        assert len(joint_state.velocity) == 0 and len(joint_state.effort) == 0
    for _, _, action in recording[topics.ACTION_TOPIC]:
        (dim,) = action.layout.dim
        assert (dim.label, dim.size, dim.stride) == ("action", 7, 7)

    trajectory = ros_trajectory(recording)
    np.testing.assert_allclose(trajectory["eef_pos"], episode.eef_pos, rtol=0, atol=1e-9)
    np.testing.assert_allclose(trajectory["eef_quat"], episode.eef_quat, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(trajectory["joints"], episode.joints)
    np.testing.assert_array_equal(trajectory["gripper_qpos"], episode.gripper_qpos)
    np.testing.assert_array_equal(trajectory["actions"], episode.actions)
    np.testing.assert_allclose(trajectory["timestamps"], episode.timestamps, atol=1e-9)

    for camera, frames in episode.images.items():
        messages = recording[topics.camera_topic(camera, encoding)]
        assert len(messages) == math.ceil(length / stride) == len(frames[::stride])
        assert [t for t, _, _ in messages] == stamps[::stride]
        for (log_time, _, image), expected in zip(messages, frames[::stride], strict=True):
            assert _stamp(image) == log_time
            assert image.header.frame_id == f"{camera}_optical_frame"
            decoded = _rgb(image, encoding)
            assert decoded.shape == expected.shape
            if encoding == "jpeg":
                # Lossy; a flipped or channel-swapped frame would be far further off.
                assert np.abs(decoded.astype(int) - expected).mean() < 8
            else:
                np.testing.assert_array_equal(decoded, expected)


@pytest.mark.parametrize("stride", [1, 3])
def test_camera_stride(episode: RecordedEpisode, tmp_path: Path, stride: int) -> None:
    options = WriterOptions(camera_stride=stride)
    recording = read_recording(_write(episode, tmp_path, "mcap", options), "mcap")
    stamps = [topics.stamp_ns(t) for t in episode.timestamps]
    for camera in episode.images:
        messages = recording[topics.camera_topic(camera, "raw")]
        assert [t for t, _, _ in messages] == stamps[::stride]
    assert len(recording[topics.EEF_POSE_TOPIC]) == episode.length


def test_all_formats_decode_to_the_same_trajectory(
    episode: RecordedEpisode, tmp_path: Path
) -> None:
    hdf5 = hdf5_trajectory(_write(episode, tmp_path / "hdf5", "hdf5", WriterOptions()))
    for case, (fmt, options) in ROS_CASES.items():
        ros = ros_trajectory(read_recording(_write(episode, tmp_path / case, fmt, options), fmt))
        for key in ("eef_pos", "joints", "gripper_qpos", "actions", "timestamps"):
            np.testing.assert_allclose(
                ros[key], hdf5[key], rtol=0, atol=1e-6, err_msg=f"{case} {key}"
            )
        assert_same_quats(ros["eef_quat"], hdf5["eef_quat"], atol=1e-6)


def test_mcap_and_rosbag2_carry_identical_cdr(episode: RecordedEpisode, tmp_path: Path) -> None:
    """mcap_ros2's encoder and rosbags' serializer agree byte for byte on every message."""
    mcap_path = _write(episode, tmp_path / "a", "mcap", WriterOptions())
    with mcap_path.open("rb") as stream:
        from_mcap = [
            (channel.topic, message.log_time, message.data)
            for _, channel, message in make_reader(stream).iter_messages(log_time_order=True)
        ]
    bag = _write(episode, tmp_path / "b", "rosbag2", WriterOptions())
    with AnyReader([bag]) as reader:
        from_bag = [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()]
    assert sorted(from_mcap) == sorted(from_bag)


# ---------------------------------------------------------------------------------------------
# Reproducibility


WRITE_CASES: dict[str, tuple[str, WriterOptions]] = {
    "hdf5": ("hdf5", WriterOptions()),
    "mcap-png": ("mcap", WriterOptions(image_encoding="png")),
    **ROS_CASES,
}


def _write_all(episode: RecordedEpisode, folder: Path) -> dict[str, bytes]:
    for case, (fmt, options) in WRITE_CASES.items():
        _write(episode, folder / case, fmt, options)
    return _files(folder)


def test_writes_are_byte_reproducible(episode: RecordedEpisode, tmp_path: Path) -> None:
    first = _write_all(episode, tmp_path / "first")
    second = _write_all(episode, tmp_path / "second")
    assert len(first) == 8  # 4 single files + 2 rosbag2 folders of (storage file, metadata.yaml)
    for name, data in first.items():
        assert second[name] == data, f"{name} differs between two writes"


def test_writes_are_byte_reproducible_across_processes(
    episode: RecordedEpisode, tmp_path: Path
) -> None:
    """A fresh interpreter (another hash seed, later wall clock) writes the same bytes."""
    pickled = tmp_path / "episode.pkl"
    pickled.write_bytes(pickle.dumps(episode))
    script = (
        "import pickle, sys\n"
        "from pathlib import Path\n"
        "from tests.sim.test_writers import _write_all\n"
        "_write_all(pickle.loads(Path(sys.argv[1]).read_bytes()), Path(sys.argv[2]))\n"
    )
    env = {**os.environ, "PYTHONHASHSEED": "12345"}
    subprocess.run(
        [sys.executable, "-c", script, str(pickled), str(tmp_path / "child")],
        check=True,
        env=env,
        cwd=Path(__file__).resolve().parents[2],
    )
    here = _write_all(episode, tmp_path / "parent")
    child = _files(tmp_path / "child")
    assert {k: hashlib.sha256(v).hexdigest() for k, v in child.items()} == {
        k: hashlib.sha256(v).hexdigest() for k, v in here.items()
    }


# ---------------------------------------------------------------------------------------------
# Failures leave nothing behind


@pytest.mark.parametrize("fmt", list(FORMATS))
def test_bad_path_leaves_nothing(episode: RecordedEpisode, tmp_path: Path, fmt: str) -> None:
    target = tmp_path / "missing" / output_name("demo", fmt)
    with pytest.raises(SimError, match="missing") as raised:
        write_episode(episode, target, fmt, WriterOptions())
    assert "\n" not in str(raised.value) and str(target) in str(raised.value)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("fmt", list(FORMATS))
def test_mismatched_lengths_leave_nothing(
    episode: RecordedEpisode, tmp_path: Path, fmt: str
) -> None:
    broken = dataclasses.replace(episode, eef_pos=episode.eef_pos[:-1])
    with pytest.raises(SimError, match="eef_pos"):
        write_episode(broken, tmp_path / output_name("demo", fmt), fmt, WriterOptions())
    assert list(tmp_path.iterdir()) == []


def _failing_after(count: int, error: BaseException) -> Any:
    """An `episode_messages` stand-in that fails part-way through the stream."""
    from sim.writers.ros_messages import episode_messages

    def messages(episode: RecordedEpisode, options: WriterOptions) -> Iterator[RosMessage]:
        for index, message in enumerate(episode_messages(episode, options)):
            if index == count:
                raise error
            yield message

    return messages


@pytest.mark.parametrize(
    ("fmt", "storage"),
    [("mcap", "sqlite3"), ("rosbag1", "sqlite3"), ("rosbag2", "sqlite3"), ("rosbag2", "mcap")],
)
def test_failure_mid_write_leaves_nothing(
    episode: RecordedEpisode,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    fmt: str,
    storage: str,
) -> None:
    module = mcap_writer if fmt == "mcap" else rosbag_writer
    monkeypatch.setattr(module, "episode_messages", _failing_after(40, OSError("disk full")))
    target = tmp_path / output_name("demo", fmt)
    with pytest.raises(SimError, match="disk full") as raised:
        write_episode(episode, target, fmt, WriterOptions(rosbag2_storage=storage))
    assert str(target) in str(raised.value)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("fmt", ["mcap", "rosbag2"])
def test_interrupt_mid_write_propagates_and_leaves_nothing(
    episode: RecordedEpisode, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, fmt: str
) -> None:
    module = mcap_writer if fmt == "mcap" else rosbag_writer
    monkeypatch.setattr(module, "episode_messages", _failing_after(10, KeyboardInterrupt()))
    with pytest.raises(KeyboardInterrupt):
        write_episode(episode, tmp_path / output_name("demo", fmt), fmt, WriterOptions())
    assert list(tmp_path.iterdir()) == []


def test_hdf5_library_error_mid_write_leaves_nothing(
    episode: RecordedEpisode, tmp_path: Path
) -> None:
    # Not JSON-serializable: fails after the HDF5 file has been created.
    broken = dataclasses.replace(episode, env_kwargs={"controller": object()})
    target = tmp_path / "demo.hdf5"
    with pytest.raises(SimError, match=r"demo\.hdf5"):
        write_episode(broken, target, "hdf5", WriterOptions())
    assert list(tmp_path.iterdir()) == []


def test_existing_outputs_are_replaced(episode: RecordedEpisode, tmp_path: Path) -> None:
    """Files and rosbag2 folders are replaced whole, as a resumed recording run needs."""
    target = tmp_path / "demo.mcap"
    target.write_bytes(b"old")
    write_episode(episode, target, "mcap", WriterOptions())
    assert target.read_bytes()[1:5] == b"MCAP"

    folder = _write(episode, tmp_path, "rosbag2", WriterOptions(rosbag2_storage="mcap"))
    (folder / "stale.txt").write_text("from an older bag")
    write_episode(episode, folder, "rosbag2", WriterOptions(rosbag2_storage="sqlite3"))
    assert sorted(p.name for p in folder.iterdir()) == ["demo.db3", "metadata.yaml"]
    assert len(read_recording(folder, "rosbag2")[topics.EEF_POSE_TOPIC]) == episode.length
    assert sorted(p.name for p in tmp_path.iterdir()) == ["demo", "demo.mcap"]


def test_unrelated_folder_is_not_replaced(episode: RecordedEpisode, tmp_path: Path) -> None:
    folder = tmp_path / "demo"
    folder.mkdir()
    (folder / "notes.txt").write_text("mine")
    with pytest.raises(SimError, match="not replacing"):
        write_episode(episode, folder, "rosbag2", WriterOptions())
    assert _files(tmp_path) == {"demo/notes.txt": b"mine"}
