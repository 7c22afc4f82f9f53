"""`sce-sim record` end to end: files read back by the real libraries, same trajectories in
every format, resume after an interruption."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from typer.testing import CliRunner

from sim.cli import app
from sim.experts import PHASES

TOPICS = {
    "/camera/agentview/image_raw",
    "/camera/eye_in_hand/image_raw",
    "/robot/eef_pose",
    "/robot/joint_states",
    "/robot/action",
    "/task/instruction",
    "/task/name",
}
FORMATS = ("hdf5", "mcap", "rosbag1", "rosbag2")
runner = CliRunner()


def record(out: Path, fmt: str, demos: int = 3, tasks: str = "lift,stack", *extra: str) -> None:
    args = ["record", "--tasks", tasks, "--demos-per-task", str(demos), "--format", fmt]
    args += ["--out", str(out), "--image-size", "32", *extra]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output


@pytest.fixture(scope="module")
def recordings(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("demos")
    for fmt in FORMATS:
        record(root / fmt, fmt)
    return {fmt: root / fmt for fmt in FORMATS}


def demo_paths(out: Path) -> list[Path]:
    index = json.loads((out / "recording.json").read_text())
    return [out / demo["path"] for demo in index["demos"]]


def eef_and_actions(path: Path, fmt: str) -> tuple[np.ndarray, np.ndarray]:
    """End-effector positions (T, 3) and actions (T, 7) decoded with the format's library."""
    if fmt == "hdf5":
        with h5py.File(path, "r") as f:
            demo = f["data/demo_0"]
            return demo["obs/ee_pos"][()], demo["actions"][()]
    poses: list[list[float]] = []
    actions: list[list[float]] = []
    if fmt == "mcap":
        with open(path, "rb") as handle:
            reader = make_reader(handle, decoder_factories=[DecoderFactory()])
            for _, channel, _, msg in reader.iter_decoded_messages(log_time_order=True):
                if channel.topic == "/robot/eef_pose":
                    p = msg.pose.position
                    poses.append([p.x, p.y, p.z])
                elif channel.topic == "/robot/action":
                    actions.append(list(msg.data))
    else:
        with AnyReader([path]) as reader:
            for conn, _, raw in reader.messages():
                if conn.topic == "/robot/eef_pose":
                    p = reader.deserialize(raw, conn.msgtype).pose.position
                    poses.append([p.x, p.y, p.z])
                elif conn.topic == "/robot/action":
                    actions.append(list(reader.deserialize(raw, conn.msgtype).data))
    return np.array(poses), np.array(actions)


@pytest.mark.parametrize("fmt", FORMATS)
def test_record_writes_six_demos_that_the_library_reads_with_every_topic(
    recordings: dict[str, Path], fmt: str
) -> None:
    out = recordings[fmt]
    paths = demo_paths(out)
    assert len(paths) == 6
    assert sorted(p.parent.name for p in paths) == ["lift"] * 3 + ["stack"] * 3
    for path in paths:
        assert path.exists()
        sidecar = json.loads(path.with_name(path.name.split(".")[0] + ".phases.json").read_text())
        frames = sidecar["frames"]
        assert sum(s["end"] - s["start"] for s in sidecar["phases"]) == frames
        assert {s["phase"] for s in sidecar["phases"]} <= set(PHASES)
        if fmt == "hdf5":
            with h5py.File(path, "r") as f:
                obs = f["data/demo_0/obs"]
                assert set(obs) >= {
                    "agentview_rgb",
                    "eye_in_hand_rgb",
                    "ee_pos",
                    "ee_ori",
                    "ee_states",
                    "gripper_states",
                    "joint_states",
                }
                assert obs["agentview_rgb"].shape == (frames, 32, 32, 3)
                assert json.loads(f["data"].attrs["problem_info"])["language_instruction"]
        elif fmt == "mcap":
            with open(path, "rb") as handle:
                summary = make_reader(handle).get_summary()
            counts = {
                summary.channels[cid].topic: n
                for cid, n in summary.statistics.channel_message_counts.items()
            }
            assert set(counts) == TOPICS
            assert counts["/robot/eef_pose"] == frames
            # cameras at half the state rate: a truly multi-rate file
            assert counts["/camera/agentview/image_raw"] == (frames + 1) // 2
        else:
            with AnyReader([path]) as reader:
                topics = {c.topic: c.msgcount for c in reader.connections}
            assert set(topics) == TOPICS
            assert topics["/robot/joint_states"] == frames


def test_the_four_formats_hold_the_same_trajectories(recordings: dict[str, Path]) -> None:
    reference = None
    for fmt in FORMATS:
        trajectories = [eef_and_actions(p, fmt) for p in demo_paths(recordings[fmt])]
        if reference is None:
            reference = trajectories
            continue
        for (pos, act), (ref_pos, ref_act) in zip(trajectories, reference, strict=True):
            np.testing.assert_allclose(pos, ref_pos, atol=1e-6)
            np.testing.assert_allclose(act, ref_act, atol=1e-6)


def test_rerun_resumes_and_keeps_finished_demos(tmp_path: Path) -> None:
    fresh, resumed = tmp_path / "fresh", tmp_path / "resumed"
    record(fresh, "mcap", 3, "lift")
    record(resumed, "mcap", 2, "lift")
    first = (resumed / "lift" / "lift_000.mcap").read_bytes()
    # a crash between writing a demo and its sidecar: that demo is recorded again
    (resumed / "lift" / "lift_001.phases.json").unlink()
    record(resumed, "mcap", 3, "lift")
    assert (resumed / "lift" / "lift_000.mcap").read_bytes() == first
    for i in range(3):
        name = f"lift_{i:03d}.mcap"
        assert (resumed / "lift" / name).read_bytes() == (fresh / "lift" / name).read_bytes()
    assert not [p for p in (resumed / "lift").iterdir() if ".tmp" in p.name]


def test_rerun_with_other_settings_is_refused_in_one_line(tmp_path: Path) -> None:
    record(tmp_path, "mcap", 1, "lift")
    args = ["record", "--tasks", "lift", "--demos-per-task", "1", "--format", "mcap"]
    result = runner.invoke(app, [*args, "--out", str(tmp_path), "--image-size", "48"])
    assert result.exit_code == 1
    assert "other settings" in result.output and result.output.count("\n") == 1


@pytest.mark.parametrize(
    "args",
    [
        ["--tasks", "nope"],
        ["--format", "avi"],
        ["--demos-per-task", "0"],
        ["--render", "x"],
        ["--tasks", "lift,libero-goal:0"],  # one suite per recording
        ["--tasks", "libero-goal:0", "--format", "mcap"],  # LIBERO's layout is HDF5
        ["--first-state", "3"],  # LIBERO only
    ],
)
def test_bad_arguments_fail_with_one_line(tmp_path: Path, args: list[str]) -> None:
    result = runner.invoke(app, ["record", "--out", str(tmp_path), *args])
    assert result.exit_code == 1
    assert result.output.startswith("sce-sim: error:") and result.output.count("\n") == 1


def test_help_explains_every_flag() -> None:
    result = runner.invoke(app, ["record", "--help"], terminal_width=200)
    assert result.exit_code == 0
    for flag in (
        "--tasks",
        "--demos-per-task",
        "--format",
        "--out",
        "--seed",
        "--cameras",
        "--image-size",
        "--image-encoding",
        "--camera-stride",
        "--rosbag2-storage",
        "--render",
        "--first-state",
        "--state",
    ):
        assert flag in result.output
