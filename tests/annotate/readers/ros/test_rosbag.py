"""RosbagReader on recorder-written ROS 1 and ROS 2 bags, real bags and damaged bags; and the
cross-format check: one recorded demo reads the same from mcap, rosbag1 and both rosbag2
storages."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from annotate.demo import Demo
from annotate.errors import BadInputError
from annotate.readers.base import ReadOptions
from annotate.readers.ros.mcap import McapReader
from annotate.readers.ros.rosbag import RosbagReader
from tests.annotate.readers.ros import fixtures as fx

ROSBAG1 = RosbagReader("rosbag1")
ROSBAG2 = RosbagReader("rosbag2")
HUMBLE = ReadOptions(typestore="ros2_humble")


def read(reader: RosbagReader, path: Path, options: ReadOptions | None = None) -> Demo:
    demos = list(reader.episodes(path, options or ReadOptions()))
    assert len(demos) == 1
    return demos[0]


def bad(reader: RosbagReader, path: Path, options: ReadOptions | None = None) -> BadInputError:
    with pytest.raises(BadInputError) as info:
        list(reader.episodes(path, options or ReadOptions()))
    assert "\n" not in str(info.value) and str(info.value).startswith(str(path))
    return info.value


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("bags")


@pytest.fixture(scope="module")
def bags(folder: Path) -> dict[str, Path]:
    """The recorded episode in every ROS format, raw images."""
    return {
        "mcap": fx.record(folder / "mcap", "mcap"),
        "rosbag1": fx.record(folder / "rosbag1", "rosbag1"),
        "rosbag2-sqlite3": fx.record(folder / "sqlite3", "rosbag2", rosbag2_storage="sqlite3"),
        "rosbag2-mcap": fx.record(folder / "r2mcap", "rosbag2", rosbag2_storage="mcap"),
    }


def read_any(name: str, path: Path, options: ReadOptions | None = None) -> Demo:
    if name == "mcap":
        return next(iter(McapReader().episodes(path, options or ReadOptions())))
    return read(ROSBAG1 if name == "rosbag1" else ROSBAG2, path, options)


def test_every_ros_format_gives_the_same_demo(bags: dict[str, Path]) -> None:
    demos = {name: read_any(name, path) for name, path in bags.items()}
    reference = demos["mcap"]
    fx.assert_matches_episode(reference)
    for name, demo in demos.items():
        fx.assert_same_demo(demo, reference)
        assert demo.sync.dropped == {} and demo.source.format == name.split("-")[0]
    assert demos["rosbag2-sqlite3"].source.key == "lift_000"
    # The task is the recorder's task id from /task/name, as the HDF5 reader gives it.
    assert demos["rosbag1"].task == reference.task == fx.recorded_episode().task == "lift"


@pytest.mark.parametrize("fmt", ["rosbag1", "rosbag2"])
def test_png_compressed_images_are_lossless(folder: Path, bags: dict[str, Path], fmt: str) -> None:
    png = fx.record(folder / f"png_{fmt}", fmt, image_encoding="png")
    fx.assert_same_demo(
        read(ROSBAG1 if fmt == "rosbag1" else ROSBAG2, png), read_any("mcap", bags["mcap"])
    )


@pytest.mark.parametrize("name", ["rosbag1", "rosbag2-sqlite3", "rosbag2-mcap"])
def test_inspect_recorded_bags(bags: dict[str, Path], name: str) -> None:
    reader = ROSBAG1 if name == "rosbag1" else ROSBAG2
    report = reader.inspect(bags[name], ReadOptions())
    streams = {s.topic: s for s in report.streams}
    assert report.missing == () and len(streams) == 7
    frames = len(fx.camera_steps(fx.recorded_episode()))
    assert streams[fx.AGENTVIEW].count == frames
    assert streams[fx.AGENTVIEW].rate_hz == pytest.approx(10)
    assert streams["/robot/eef_pose"].type == "geometry_msgs/msg/PoseStamped"
    assert streams["/robot/eef_pose"].role == "eef_pose"
    assert streams["/robot/joint_states"].role == "joints+gripper"
    assert streams["/robot/action"].rate_hz == pytest.approx(20)
    assert streams["/task/instruction"].role == "instruction"
    assert streams["/task/name"].role == "task" and streams["/task/name"].count == 1


@pytest.mark.parametrize(
    "name, member",
    [
        ("rosbag1", None),
        ("rosbag2-sqlite3", "lift_000.db3"),
        ("rosbag2-mcap", "lift_000.mcap"),
    ],
)
def test_truncated_bags_are_refused(
    bags: dict[str, Path], tmp_path: Path, name: str, member: str | None
) -> None:
    source = bags[name]
    reader = ROSBAG1 if name == "rosbag1" else ROSBAG2
    data = (source / member if member else source).read_bytes()
    for size in fx.cut_points(len(data)):
        target = tmp_path / f"cut{size}" / source.name
        if member:
            shutil.copytree(source, target)
            (target / member).write_bytes(data[:size])
        else:
            target.parent.mkdir()
            target.write_bytes(data[:size])
        message = str(bad(reader, target))
        assert "index looks damaged" not in message  # rosbags' words, translated
        with pytest.raises(BadInputError):
            reader.inspect(target, ReadOptions())
        shutil.rmtree(target.parent)


def test_split_bag_reads_as_one_episode(folder: Path, bags: dict[str, Path]) -> None:
    split = fx.write_split_rosbag2(fx.stream(), folder / "split" / "lift_000", split_step=15)
    assert len(list(split.glob("*.db3"))) == 2
    fx.assert_same_demo(read(ROSBAG2, split), read_any("mcap", bags["mcap"]))
    counts = {s.topic: s.count for s in ROSBAG2.inspect(split, ReadOptions()).streams}
    episode = fx.recorded_episode()
    assert counts[fx.AGENTVIEW] == len(fx.camera_steps(episode))
    assert counts["/robot/eef_pose"] == episode.length


def test_bag_without_definitions_needs_a_typestore(folder: Path, bags: dict[str, Path]) -> None:
    bare = folder / "bare" / "lift_000"
    shutil.copytree(bags["rosbag2-sqlite3"], bare)
    fx.strip_definitions(bare)
    error = bad(ROSBAG2, bare)
    assert "--typestore" in error.reason
    fx.assert_same_demo(read(ROSBAG2, bare, HUMBLE), read_any("mcap", bags["mcap"]))
    report = ROSBAG2.inspect(bare, ReadOptions())  # lists without decoding, says why
    assert len(report.streams) == 7 and any("--typestore" in n for n in report.notes)
    assert {s.topic: s.role for s in report.streams}["/task/name"] == "task"
    assert "unknown typestore" in bad(ROSBAG2, bare, ReadOptions(typestore="ros9")).reason


def test_storage_file_path_means_its_bag(bags: dict[str, Path]) -> None:
    inner = bags["rosbag2-sqlite3"] / "lift_000.db3"
    assert ROSBAG2.probe(inner) and ROSBAG2.probe(bags["rosbag2-sqlite3"])
    assert read(ROSBAG2, inner).source.path == str(bags["rosbag2-sqlite3"])
    assert ROSBAG1.probe(bags["rosbag1"]) and not ROSBAG1.probe(bags["rosbag2-sqlite3"])


def test_empty_garbage_and_broken_bags(bags: dict[str, Path], tmp_path: Path) -> None:
    empty = tmp_path / "empty.bag"
    empty.write_bytes(b"")
    assert "empty file" in bad(ROSBAG1, empty).reason
    noise = np.random.default_rng(1).integers(0, 256, 4000, dtype=np.uint8).tobytes()
    garbage = tmp_path / "garbage.bag"
    garbage.write_bytes(noise)
    bad(ROSBAG1, garbage)
    headed = tmp_path / "headed.bag"
    headed.write_bytes(b"#ROSBAG V2.0\n" + noise)
    bad(ROSBAG1, headed)
    folder = tmp_path / "broken"
    shutil.copytree(bags["rosbag2-sqlite3"], folder)
    (folder / "lift_000.db3").write_bytes(noise)
    bad(ROSBAG2, folder)
    (folder / "lift_000.db3").unlink()
    assert "missing" in bad(ROSBAG2, folder).reason
    (folder / "metadata.yaml").write_text("rosbag2_bagfile_information: [: oops")
    bad(ROSBAG2, folder)
    (folder / "metadata.yaml").write_text("just text\n")
    bad(ROSBAG2, folder)


def test_missing_topic_and_zero_messages(folder: Path) -> None:
    types = {m.topic: m.msgtype for m in fx.stream()}
    no_action = fx.write_rosbag2(fx.drop(fx.stream(), "/robot/action"), folder / "noaction")
    assert "missing required roles: action" in bad(ROSBAG2, no_action).reason
    assert ROSBAG2.inspect(no_action, ReadOptions()).missing == ("action",)
    nothing = fx.write_rosbag2([], folder / "nothing", types=types)
    assert "zero-length demo: no messages (7 topics)" in bad(ROSBAG2, nothing).reason
    report = ROSBAG2.inspect(nothing, ReadOptions())
    assert len(report.streams) == 7 and all(s.count == 0 for s in report.streams)


def test_nan_and_stale_bags(folder: Path) -> None:
    pose = "/robot/eef_pose"
    nan = fx.edit(fx.stream(), pose, [4], lambda m: fx.with_pose(m, float("inf")))
    error = bad(ROSBAG2, fx.write_rosbag2(nan, folder / "nan"))
    assert error.topic == pose and "infinite" in error.reason
    late = fx.edit(fx.stream(), pose, None, lambda m: fx.restamp(m, m.log_time_ns + 10**10))
    assert "stale" in bad(ROSBAG2, fx.write_rosbag2(late, folder / "late")).reason


PR2 = fx.DATA / "ros1-pr2"
ROS2 = fx.DATA / "ros2-rosbag2-tests"


def test_real_pr2_bags_inspect_and_refuse_cleanly() -> None:
    sensors = ROSBAG1.inspect(PR2 / "pr1012_sensors_2013.bag", ReadOptions())
    streams = {s.topic: s for s in sensors.streams}
    assert streams["/joint_states"].count == 1325
    assert streams["/joint_states"].role == "joints+gripper"  # PR2 *_gripper_* joints
    assert streams["/tf"].count == 3734  # ten publishers' connections merged into one topic
    assert streams["/base_odometry/odom"].role is None  # a base pose is not the eef pose
    assert sensors.missing == ("eef_pose", "action")
    error = bad(ROSBAG1, PR2 / "pr1012_sensors_2013.bag")
    assert "eef_pose, action" in error.reason and "/joint_states" in error.reason
    cameras = ROSBAG1.inspect(PR2 / "pr1040_camera_info.bag", ReadOptions())
    assert len(cameras.streams) == 9 and all(s.role is None for s in cameras.streams)
    assert cameras.missing == ("eef_pose", "gripper", "action")


@pytest.mark.parametrize(
    "name, streams",
    [
        ("rosbag2_py_test_resources_mcap_talker", 3),
        ("rosbag2_py_test_resources_sqlite3_wbag", 8),
        ("rosbag2_tests_resources_mcap_bag_with_topics_and_service_events", 5),
        ("rosbag2_tests_resources_mcap_cdr_test", 2),
        ("rosbag2_tests_resources_sqlite3_cdr_test", 2),
    ],
)
def test_real_ros2_bags_inspect_and_refuse_cleanly(name: str, streams: int) -> None:
    bag = ROS2 / name
    for options in (ReadOptions(), HUMBLE):
        report = ROSBAG2.inspect(bag, options)
        assert len(report.streams) == streams and set(report.missing) >= {"eef_pose", "action"}
        assert all(s.count >= 0 and s.type for s in report.streams)
    assert "missing required roles" in bad(ROSBAG2, bag).reason
    assert "missing required roles" in bad(ROSBAG2, bag, HUMBLE).reason


def test_real_bag_quirks() -> None:
    # The talker bag's .mcap carries other QoS than its metadata.yaml: read through the file.
    talker = {
        s.topic: s
        for s in ROSBAG2.inspect(
            ROS2 / "rosbag2_py_test_resources_mcap_talker", ReadOptions()
        ).streams
    }
    assert talker["/topic"].role == "instruction" and talker["/topic"].rate_hz == pytest.approx(
        2, rel=0.01
    )
    # A split bag (5 .db3) without definitions: listed from metadata.yaml, decoded with a store.
    wbag = ROS2 / "rosbag2_py_test_resources_sqlite3_wbag"
    plain = ROSBAG2.inspect(wbag, ReadOptions())
    assert sum(s.count for s in plain.streams) == 6074
    assert any("--typestore" in n for n in plain.notes)
    assert not any("--typestore" in n for n in ROSBAG2.inspect(wbag, HUMBLE).notes)
    # rosbags cannot parse service-event definitions; the bag is still listed.
    services = ROS2 / "rosbag2_tests_resources_mcap_bag_with_topics_and_service_events"
    report = ROSBAG2.inspect(services, ReadOptions())
    assert any("not decoded" in n for n in report.notes)
    assert all(len(n) < 400 for n in report.notes)


@pytest.mark.parametrize("name", ["mcap", "rosbag1", "rosbag2-sqlite3", "rosbag2-mcap"])
def test_flipped_bytes_give_a_demo_or_a_one_line_error(
    bags: dict[str, Path], tmp_path: Path, name: str
) -> None:
    """Damage anywhere (bit rot, a bad copy) never escapes as another exception type."""
    source = bags[name]
    member = {"rosbag2-sqlite3": "lift_000.db3", "rosbag2-mcap": "lift_000.mcap"}.get(name)
    data = (source / member if member else source).read_bytes()
    rng = np.random.default_rng(7)
    for trial in range(10):
        damaged = bytearray(data)
        for position in rng.integers(0, len(data), 8):
            damaged[position] = int(rng.integers(0, 256))
        target = tmp_path / str(trial) / source.name
        if member:
            shutil.copytree(source, target)
            (target / member).write_bytes(bytes(damaged))
        else:
            target.parent.mkdir()
            target.write_bytes(bytes(damaged))
        for salvage in (False, True):
            try:
                read_any(name, target, ReadOptions(salvage=salvage))
            except BadInputError as err:
                assert "\n" not in str(err)


def test_duplicate_and_out_of_order_header_stamps_are_reported(folder: Path) -> None:
    """As the MCAP reader does: a repeated and a swapped pose stamp, sorted with warnings."""
    pose, base = "/robot/eef_pose", fx.topics.BASE_TIME_NS
    messages = fx.edit(fx.stream(), pose, [5], lambda m: fx.restamp(m, base + 6 * 50_000_000))
    messages = fx.edit(messages, pose, [10], lambda m: fx.restamp(m, base + 11 * 50_000_000))
    messages = fx.edit(messages, pose, [11], lambda m: fx.restamp(m, base + 10 * 50_000_000))
    odd = read(ROSBAG2, fx.write_rosbag2(messages, folder / "odd_stamps" / "lift_000"))
    warnings = " ".join(odd.sync.warnings)
    assert f"{pose}: 1 out-of-order stamps" in warnings and f"{pose}: 1 duplicate" in warnings
    assert np.all(np.diff(odd.timestamps) > 0)
