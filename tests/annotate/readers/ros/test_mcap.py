"""McapReader on recorder-written MCAP files, JSON/Foxglove channels and damaged files."""

from __future__ import annotations

import dataclasses
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from mcap.writer import Writer

from annotate.demo import Demo
from annotate.errors import BadInputError
from annotate.readers import get_reader
from annotate.readers.base import ReadOptions
from annotate.readers.ros.mcap import McapReader
from sim import make_env
from sim.record import record_episode
from sim.writers import WriterOptions, write_episode
from tests.annotate.readers.ros import fixtures as fx

READER = McapReader()
POSE = "/robot/eef_pose"
ACTION = "/robot/action"
TASK = "/task/name"


def read(path: Path, options: ReadOptions | None = None) -> Demo:
    demos = list(READER.episodes(path, options or ReadOptions()))
    assert len(demos) == 1
    return demos[0]


def bad(path: Path, options: ReadOptions | None = None) -> BadInputError:
    with pytest.raises(BadInputError) as info:
        list(READER.episodes(path, options or ReadOptions()))
    message = str(info.value)
    assert "\n" not in message and message.startswith(str(path))
    return info.value


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("mcap")


@pytest.fixture(scope="module")
def recorded(folder: Path) -> Path:
    return fx.record(folder / "raw", "mcap")


@pytest.fixture(scope="module")
def demo(recorded: Path) -> Demo:
    return read(recorded)


def test_recorded_mcap_holds_the_episode_at_the_camera_frames(demo: Demo, recorded: Path) -> None:
    fx.assert_matches_episode(demo)
    assert demo.instruction == fx.recorded_episode().instruction
    assert demo.task == "lift"  # from the /task/name topic
    assert demo.source.format == "mcap" and demo.source.key == "lift_000.mcap"
    assert demo.sync.reference == fx.AGENTVIEW and demo.sync.kept == demo.length
    assert demo.sync.dropped == {} and demo.sync.warnings == ()
    assert read(recorded).episode_id == demo.episode_id  # stable across runs


def test_without_the_task_topic_the_task_is_the_instruction_slug(folder: Path, demo: Demo) -> None:
    # As recordings made before the recorder wrote /task/name, and other tools' bags.
    path = fx.write_mcap(fx.drop(fx.stream(), TASK), folder / "notask" / "lift_000.mcap")
    old = read(path)
    assert old.task == "pick-up-the-red-cube" and old.instruction == demo.instruction
    fx.assert_same_demo(dataclasses.replace(old, task=demo.task), demo)
    roles = {s.topic: s.role for s in READER.inspect(path, ReadOptions()).streams}
    assert TASK not in roles and roles["/task/instruction"] == "instruction"


def test_png_is_lossless_and_jpeg_close(folder: Path, demo: Demo) -> None:
    png = read(fx.record(folder / "png", "mcap", image_encoding="png"))
    fx.assert_same_demo(png, demo)
    jpeg = read(fx.record(folder / "jpeg", "mcap", image_encoding="jpeg"))
    fx.assert_same_demo(jpeg, demo, images=False)
    for camera, frames in demo.images.items():
        error = np.abs(jpeg.images[camera].astype(int) - frames.astype(int)).mean()
        assert error < 12, camera


def test_inspect_lists_streams_counts_rates_and_roles(recorded: Path) -> None:
    report = READER.inspect(recorded, ReadOptions())
    streams = {s.topic: s for s in report.streams}
    assert report.format == "mcap" and report.episodes == 1 and report.missing == ()
    assert streams[fx.AGENTVIEW].role == "camera:agentview"
    steps = fx.recorded_episode().length
    frames = len(fx.camera_steps(fx.recorded_episode()))
    assert streams[fx.AGENTVIEW].count == frames
    assert streams[fx.AGENTVIEW].rate_hz == pytest.approx(10)
    assert streams["/robot/joint_states"].role == "joints+gripper"
    assert streams[POSE].count == steps and streams[POSE].rate_hz == pytest.approx(20)
    assert streams[POSE].end - streams[POSE].start == pytest.approx((steps - 1) / 20)
    assert streams["/task/instruction"].role == "instruction"
    assert streams[TASK].role == "task" and streams[TASK].count == 1
    assert streams[ACTION].type == "std_msgs/msg/Float64MultiArray"


@pytest.mark.parametrize("generic", [False, True], ids=["foxglove", "generic-pose"])
def test_json_foxglove_channels_read_like_cdr(folder: Path, demo: Demo, generic: bool) -> None:
    path = fx.write_json_mcap(folder / f"json_{generic}" / "lift_000.mcap", generic_pose=generic)
    json_demo = read(path)
    fx.assert_same_demo(json_demo, demo)  # RawImage rgb8 and CompressedImage png: exact
    roles = {s.topic: s.role for s in READER.inspect(path, ReadOptions()).streams}
    assert roles[POSE] == "eef_pose"
    assert roles["/camera/eye_in_hand/image/compressed"] == "camera:eye_in_hand"
    assert roles[TASK] == "task" and roles["/task/instruction"] == "instruction"


def test_truncated_mcap_fails_with_a_salvage_hint(recorded: Path, tmp_path: Path) -> None:
    """Every cut gives a message a person can act on: --salvage exactly where it reads a demo
    (and how many frames), else that it cannot help; never the parser's internal numbers."""
    data = recorded.read_bytes()
    cut = tmp_path / "lift_000.mcap"
    hinted = hopeless = 0
    for size in fx.cut_points(len(data)):
        cut.write_bytes(data[:size])
        message = str(bad(cut))
        assert not re.search(r"\d{12}", message), message  # no garbage lengths, no offsets
        if size < 8:
            assert "truncated" in message, size
            continue
        frames = re.search(r"rerun with --salvage to read the (\d+) frames", message)
        if frames:
            hinted += 1
            assert read(cut, ReadOptions(salvage=True)).length == int(frames.group(1)), size
        else:
            hopeless += 1
            assert "--salvage cannot repair it" in message, message
            bad(cut, ReadOptions(salvage=True))
        with pytest.raises(BadInputError):
            READER.inspect(cut, ReadOptions())
    assert hinted and hopeless  # the recorder's file holds several chunks


def test_salvage_keeps_the_complete_chunks_of_a_truncated_mcap(
    folder: Path, demo: Demo, tmp_path: Path
) -> None:
    whole = fx.write_mcap(fx.stream(), folder / "chunks" / "lift_000.mcap", chunk_size=4096)
    assert read(whole, ReadOptions(salvage=True)).sync.warnings == ()  # nothing to salvage
    data = whole.read_bytes()
    cut = tmp_path / "lift_000.mcap"
    lengths = []
    for size in fx.cut_points(len(data)):
        cut.write_bytes(data[:size])
        try:
            salvaged = read(cut, ReadOptions(salvage=True))
        except BadInputError as err:
            assert "\n" not in str(err)
            continue
        assert any("salvaged" in w for w in salvaged.sync.warnings)
        lengths.append(salvaged.length)
        # What is salvaged is a prefix of the whole demo. A camera without any frame yet is
        # left out; a cut between the two cameras of the last step leaves eye_in_hand as of
        # the step before there (inside the staleness window).
        prefix = _prefix(demo, salvaged.length)
        fx.assert_same_demo(salvaged, prefix, images=False)
        assert set(salvaged.images) <= set(demo.images)
        for camera, frames in salvaged.images.items():
            np.testing.assert_array_equal(frames[:-1], prefix.images[camera][:-1])
    assert lengths and max(lengths) >= demo.length - 1 and min(lengths) < demo.length // 2


def test_recorded_64px_mcap_cut_at_60_percent_salvages_a_prefix(tmp_path: Path) -> None:
    """The recorder's chunks are small enough that a short demo's cut file keeps some."""
    env = make_env("lift", image_size=64)
    try:
        episode = record_episode(env, fx.SEED)
    finally:
        env.close()
    assert episode is not None, "the Lift expert failed on the test seed"
    (tmp_path / "whole").mkdir()
    whole = write_episode(episode, tmp_path / "whole" / "lift_000.mcap", "mcap", WriterOptions())
    reader = get_reader("mcap")
    (full,) = reader.episodes(whole, ReadOptions())
    data = whole.read_bytes()
    cut = tmp_path / "cut" / "lift_000.mcap"
    cut.parent.mkdir()
    cut.write_bytes(data[: len(data) * 60 // 100])
    with pytest.raises(BadInputError, match="--salvage"):
        list(reader.episodes(cut, ReadOptions()))
    (salvaged,) = reader.episodes(cut, ReadOptions(salvage=True))
    assert any("salvaged" in w for w in salvaged.sync.warnings)
    assert 0 < salvaged.length < full.length
    assert (full.task, full.instruction) == ("lift", episode.instruction)
    assert (salvaged.task, salvaged.instruction) == (full.task, full.instruction)
    prefix = _prefix(full, salvaged.length)
    fx.assert_same_demo(salvaged, prefix, images=False)
    assert set(salvaged.images) <= set(full.images)
    for camera, frames in salvaged.images.items():
        np.testing.assert_array_equal(frames[:-1], prefix.images[camera][:-1])


def _prefix(demo: Demo, length: int) -> Demo:
    return dataclasses.replace(
        demo,
        timestamps=demo.timestamps[:length],
        images={c: f[:length] for c, f in demo.images.items()},
        eef_pos=demo.eef_pos[:length],
        eef_quat=demo.eef_quat[:length],
        gripper=demo.gripper[:length],
        joints=None if demo.joints is None else demo.joints[:length],
        actions=demo.actions[:length],
    )


def test_empty_and_garbage_files(recorded: Path, tmp_path: Path) -> None:
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    assert "empty file" in str(bad(empty))
    noise = np.random.default_rng(0).integers(0, 256, 5000, dtype=np.uint8).tobytes()
    garbage = tmp_path / "garbage.mcap"
    garbage.write_bytes(noise)
    bad(garbage)
    headed = tmp_path / "headed.mcap"
    headed.write_bytes(recorded.read_bytes()[:8] + noise)
    bad(headed)
    bad(headed, ReadOptions(salvage=True))
    # Damage inside the chunk of a complete file: the chunk CRC catches it.
    data = bytearray(recorded.read_bytes())
    data[len(data) // 2 : len(data) // 2 + 64] = noise[:64]
    flipped = tmp_path / "flipped.mcap"
    flipped.write_bytes(bytes(data))
    bad(flipped)


def test_missing_required_topic_names_the_role(folder: Path) -> None:
    path = fx.write_mcap(fx.drop(fx.stream(), ACTION), folder / "noaction" / "lift_000.mcap")
    error = bad(path)
    assert "missing required roles: action" in error.reason
    report = READER.inspect(path, ReadOptions())
    assert report.missing == ("action",) and len(report.streams) == 6


def test_zero_messages_is_a_zero_length_demo(folder: Path) -> None:
    messages = fx.stream()
    # The text topics published, nothing on the state topics after them.
    texts = [m for m in messages if m.topic in ("/task/instruction", TASK)]
    path = fx.write_mcap(texts, folder / "z.mcap")
    assert "missing required roles" in bad(path).reason
    empty = fx.write_mcap([], folder / "nothing.mcap")
    assert "zero-length demo" in bad(empty).reason
    assert READER.inspect(empty, ReadOptions()).streams == ()


def test_nan_values_name_the_topic(folder: Path) -> None:
    messages = fx.edit(fx.stream(), POSE, [6], lambda m: fx.with_pose(m, float("nan")))
    error = bad(fx.write_mcap(messages, folder / "nan" / "lift_000.mcap"))
    assert error.topic == POSE and "NaN or infinite value in message 6" in error.reason


def test_camera_gap_drops_and_counts_stale_frames(folder: Path) -> None:
    messages = fx.drop(fx.stream(), fx.EYE_IN_HAND, range(10, 21))
    messages = fx.drop(messages, POSE, range(5, 9))
    gap = read(fx.write_mcap(messages, folder / "gap" / "lift_000.mcap"))
    # eye_in_hand: frames 12..20 are > 0.15 s past its frame 8; pose: frame 8 past pose 4.
    assert gap.sync.dropped == {fx.EYE_IN_HAND: 5, POSE: 1}
    camera = fx.camera_steps(fx.recorded_episode())
    kept = np.array([s for s in camera if s not in (8, 12, 14, 16, 18, 20)])
    assert gap.length == len(kept)
    np.testing.assert_allclose(gap.timestamps, kept / 20)
    episode = fx.recorded_episode()
    np.testing.assert_array_equal(gap.images["agentview"], episode.images["agentview"][kept])
    # At frame 10 eye_in_hand is as of frame 8 (0.1 s old, inside the window).
    np.testing.assert_array_equal(gap.images["eye_in_hand"][4], episode.images["eye_in_hand"][8])
    wider = read(
        fx.write_mcap(messages, folder / "gap2" / "lift_000.mcap"), ReadOptions(staleness=1)
    )
    assert wider.length == len(camera) and wider.sync.dropped == {}


def test_duplicate_and_out_of_order_stamps_are_sorted_with_warnings(folder: Path) -> None:
    base = fx.topics.BASE_TIME_NS
    messages = fx.edit(fx.stream(), POSE, [5], lambda m: fx.restamp(m, base + 6 * 50_000_000))
    # Header stamps of steps 10 and 11 swapped: the pose stream goes back in time once.
    messages = fx.edit(messages, POSE, [10], lambda m: fx.restamp(m, base + 11 * 50_000_000))
    messages = fx.edit(messages, POSE, [11], lambda m: fx.restamp(m, base + 10 * 50_000_000))
    odd = read(fx.write_mcap(messages, folder / "odd" / "lift_000.mcap"))
    warnings = " ".join(odd.sync.warnings)
    assert "out-of-order" in warnings and "duplicate" in warnings
    assert odd.length == len(fx.camera_steps(fx.recorded_episode()))
    assert np.all(np.diff(odd.timestamps) > 0)
    # Header stamps rule: the pose stamped at step 10 is the one recorded at step 11; the
    # duplicate stamp of step 6 keeps the message written last (step 6's own).
    steps = fx.camera_steps(fx.recorded_episode()).copy()
    steps[5] = 11
    np.testing.assert_allclose(odd.eef_pos, fx.recorded_episode().eef_pos[steps], atol=1e-6)
    fx.assert_matches_episode(odd, images=False, poses=False)


def test_all_frames_stale_is_an_error(folder: Path) -> None:
    late = 10 * 1_000_000_000
    messages = fx.edit(fx.stream(), POSE, None, lambda m: fx.restamp(m, m.log_time_ns + late))
    error = bad(fx.write_mcap(messages, folder / "late" / "lift_000.mcap"))
    assert "stale" in error.reason


def test_without_cameras_the_pose_sets_the_clock(folder: Path) -> None:
    messages = fx.drop(fx.drop(fx.stream(), fx.AGENTVIEW), fx.EYE_IN_HAND)
    blind = read(fx.write_mcap(messages, folder / "blind" / "lift_000.mcap"))
    assert blind.sync.reference == POSE and blind.images == {}
    fx.assert_matches_episode(blind, np.arange(fx.recorded_episode().length), images=False)


def test_sync_rate_resamples_onto_a_fixed_clock(recorded: Path) -> None:
    slow = read(recorded, ReadOptions(sync_rate=5))
    every_fourth = np.arange(0, fx.recorded_episode().length, 4)  # 20 Hz steps onto 5 Hz
    assert slow.sync.reference == "clock@5Hz" and slow.length == len(every_fourth)
    np.testing.assert_allclose(slow.timestamps, np.arange(slow.length) * 0.2, atol=1e-9)
    fx.assert_matches_episode(slow, every_fourth)


def test_topic_map_sets_reference_text_and_staleness(recorded: Path, tmp_path: Path) -> None:
    topic_map = tmp_path / "map.yaml"
    topic_map.write_text(
        "reference: eye_in_hand\n"
        "staleness: {default: 0.01, /robot/action: 0.2}\n"
        "instruction: {text: lift the cube}\n"
        "task: {text: lift}\n"
        "gripper: {topic: /robot/joint_states, names: [panda_finger_joint1, panda_finger_joint2],"
        " range: [0.0, 0.08]}\n"
    )
    mapped = read(recorded, ReadOptions(topic_map=topic_map))
    assert mapped.sync.reference == fx.EYE_IN_HAND
    assert (mapped.task, mapped.instruction) == ("lift", "lift the cube")
    fx.assert_matches_episode(mapped)
    topic_map.write_text("eef_pose: /no/such/topic\n")
    error = bad(recorded, ReadOptions(topic_map=topic_map))
    assert "eef_pose" in error.reason and "/no/such/topic" in error.reason


def test_unsupported_channel_is_listed_not_fatal(folder: Path) -> None:
    path = folder / "mixed.mcap"
    with path.open("wb") as out:
        writer = Writer(out)
        writer.start()
        schema = writer.register_schema("pkg/Thing", "protobuf", b"\x00")
        channel = writer.register_channel("/thing", "protobuf", schema)
        writer.add_message(channel, log_time=1, data=b"\x01", publish_time=1)
        writer.finish()
    report = READER.inspect(path, ReadOptions())
    assert [s.topic for s in report.streams] == ["/thing"] and report.streams[0].role is None
    assert any("unsupported" in n for n in report.notes)
    assert set(report.missing) == {"eef_pose", "gripper", "action"}


REAL = fx.DATA / "ros2-rosbag2-tests"


@pytest.mark.parametrize(
    "name",
    [
        "rosbag2_py_test_resources_mcap_talker/talker.mcap",
        "rosbag2_tests_resources_mcap_cdr_test/cdr_test_0.mcap",
        "rosbag2_tests_resources_mcap_bag_with_topics_and_service_events/"
        "bag_with_topics_and_service_events.mcap",
    ],
)
def test_real_ros2_mcap_files_inspect_and_refuse_cleanly(name: str, tmp_path: Path) -> None:
    path = REAL / name
    report = READER.inspect(path, ReadOptions())
    assert report.streams and set(report.missing) >= {"eef_pose", "action"}
    assert all(
        s.topic.startswith("/") and s.type and s.role is None
        for s in report.streams
        if s.topic != "/topic"
    )
    copy = tmp_path / path.name
    shutil.copy(path, copy)
    assert "missing required roles" in bad(copy).reason
