"""The LeRobot reader on real v2.1 and v3.0 datasets written by `fixtures`."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from annotate.demo import Demo
from annotate.errors import BadInputError
from annotate.readers.base import ReadOptions
from annotate.readers.lerobot.reader import LeRobotReader, RowCursor
from annotate.readers.lerobot.roles import rpy_to_quat
from tests.annotate.readers.lerobot.fixtures import (
    GRIPPER_OPEN,
    Built,
    Damage,
    build,
    read_pattern,
)

REPO = Path(__file__).resolve().parents[4]
READER = LeRobotReader()

VARIANTS = [
    pytest.param("v2.1", "video", None, id="v2.1-video"),
    pytest.param("v2.1", "image", None, id="v2.1-png"),
    pytest.param("v3.0", "video", None, id="v3.0-video-one-file"),
    pytest.param("v3.0", "video", 2, id="v3.0-video-two-files"),
    pytest.param("v3.0", "image", None, id="v3.0-png"),
]


def read(root: Path, **options: object) -> list[Demo]:
    return list(READER.episodes(root, ReadOptions(**options)))  # type: ignore[arg-type]


def dataset_range(built: Built) -> tuple[float, float]:
    gaps = np.concatenate([s[:, 7] for s in built.states])
    return float(gaps.min()), float(gaps.max())


@pytest.mark.parametrize(("version", "images", "per_file"), VARIANTS)
def test_reads_every_episode_as_written(
    tmp_path: Path, version: str, images: str, per_file: int | None
) -> None:
    built = build(tmp_path / "ds", version, images=images, per_file=per_file)  # type: ignore[arg-type]
    demos = read(built.root)
    assert [d.source.key for d in demos] == ["episode_000000", "episode_000001", "episode_000002"]
    closed, opened = dataset_range(built)
    for index, demo in enumerate(demos):
        state = built.states[index]
        assert demo.length == built.lengths[index]
        np.testing.assert_array_equal(demo.eef_pos, state[:, :3])
        np.testing.assert_array_equal(demo.eef_quat, state[:, 3:7])
        np.testing.assert_array_equal(demo.actions, built.actions[index])
        assert demo.eef_pos.dtype == demo.eef_quat.dtype == demo.actions.dtype == np.float32
        # Width mode over the dataset's own extremes (from the recorded per-episode stats).
        expected = (state[:, 7].astype(np.float64) - closed) / (opened - closed)
        np.testing.assert_allclose(demo.gripper, expected, atol=1e-6)
        assert demo.joints is None
        assert demo.instruction == built.tasks[index]
        assert demo.task == built.tasks[index].replace(" ", "-")
        np.testing.assert_allclose(demo.timestamps, np.arange(demo.length) / built.fps, atol=1e-6)
        assert demo.source.path == str(built.root) and demo.source.format == "lerobot"
        frames = demo.images["front"]
        assert frames.dtype == np.uint8 and frames.shape == built.frames[index].shape
        error = np.abs(frames.astype(int) - built.frames[index].astype(int)).mean()
        if images == "image":
            assert error == 0.0  # PNG is lossless
        else:
            assert error < 12.0  # mp4 is lossy; a channel swap or flip gives > 100
        # Each decoded frame is the one written for its row: right episode, right frame.
        assert [read_pattern(f) for f in frames] == [(index, k) for k in range(demo.length)]
    assert gripper_extremes(demos) == (0.0, 1.0)
    assert len({d.episode_id for d in demos}) == 3
    assert [d.episode_id for d in read(built.root)] == [d.episode_id for d in demos]


def gripper_extremes(demos: list[Demo]) -> tuple[float, float]:
    values = np.concatenate([d.gripper for d in demos])
    return round(float(values.min()), 6), round(float(values.max()), 6)


def test_v3_spans_across_row_groups_and_files(tmp_path: Path) -> None:
    """Row groups of 7 rows cut through episodes; two files; unequal lengths."""
    built = build(
        tmp_path / "ds", "v3.0", lengths=(21, 9, 26, 12, 30), per_file=3, row_group_size=7
    )
    assert pq.ParquetFile(built.root / built.files["data"][0]).num_row_groups > 3
    demos = read(built.root)
    assert [d.length for d in demos] == list(built.lengths)
    for index, demo in enumerate(demos):
        np.testing.assert_array_equal(demo.eef_pos, built.states[index][:, :3])
        assert [read_pattern(f) for f in demo.images["front"]] == [
            (index, k) for k in range(demo.length)
        ]


def test_cursor_hands_out_exact_rows_forward_and_back(tmp_path: Path) -> None:
    built = build(tmp_path / "ds", "v3.0", lengths=(30, 30, 30), images="image", row_group_size=20)
    cursor = RowCursor(built.root, ["index"])
    file = built.files["data"][0]
    try:
        for offset, length in [(0, 30), (30, 30), (75, 15), (5, 3), (89, 1), (85, 10)]:
            rows = cursor.take(file, offset, length, "k").column("index").to_pylist()
            assert rows == list(range(offset, min(offset + length, 90)))
    finally:
        cursor.close()


def test_topic_map_slices_unnamed_state(tmp_path: Path) -> None:
    built = build(tmp_path / "ds", "v2.1")
    info_path = built.root / "meta" / "info.json"
    info = json.loads(info_path.read_text())
    info["features"]["observation.state"]["names"] = None
    info_path.write_text(json.dumps(info))
    with pytest.raises(BadInputError, match="pass a topic map") as caught:
        read(built.root)
    assert "eef_pose" in str(caught.value) and "gripper" in str(caught.value)
    missing = READER.inspect(built.root, ReadOptions()).missing
    assert set(missing) == {"eef_pose", "gripper"}

    topic_map = tmp_path / "map.yaml"
    topic_map.write_text(
        textwrap.dedent(f"""\
        eef_pose: {{topic: observation.state, index: [0, 7]}}
        gripper: {{topic: observation.state, index: [7, 8], mode: width,
                   range: [0.0, {GRIPPER_OPEN}]}}
        joints: {{topic: observation.state, index: [0, 3]}}
        cameras:
          wrist: {{topic: observation.images.front}}
        task: {{text: custom-task}}
        """)
    )
    demos = read(built.root, topic_map=topic_map)
    for index, demo in enumerate(demos):
        state = built.states[index]
        np.testing.assert_array_equal(demo.eef_quat, state[:, 3:7])
        np.testing.assert_allclose(demo.gripper, state[:, 7] / GRIPPER_OPEN, atol=1e-6)
        np.testing.assert_array_equal(demo.joints, state[:, :3])
        assert list(demo.images) == ["wrist"] and demo.task == "custom-task"
    inspection = READER.inspect(built.root, ReadOptions(topic_map=topic_map))
    assert inspection.missing == ()
    assert "gripper mode width, range [0, 0.08]" in inspection.notes


def test_names_with_roll_pitch_yaw_and_two_fingers(tmp_path: Path) -> None:
    built = build(tmp_path / "ds", "v3.0", images="image")
    info_path = built.root / "meta" / "info.json"
    info = json.loads(info_path.read_text())
    names = [
        "eef_pos_x",
        "eef_pos_y",
        "eef_pos_z",
        "roll",
        "pitch",
        "yaw",
        "finger_left",
        "finger_right",
    ]
    info["features"]["observation.state"]["names"] = {"motors": names}
    info_path.write_text(json.dumps(info))
    roles = {s.topic: s.role for s in READER.inspect(built.root, ReadOptions()).streams}
    assert roles["observation.state"] == "eef_pos[0:3] eef_rot[3:6] gripper[6:8]"
    demo = read(built.root)[0]
    np.testing.assert_allclose(np.linalg.norm(demo.eef_quat, axis=1), 1.0, atol=1e-6)
    assert demo.gripper.min() == 0.0 and demo.gripper.max() == 1.0  # fingers: episode extremes


def test_rpy_to_quat() -> None:
    quat = rpy_to_quat(np.array([[0.0, 0.0, np.pi / 2], [np.pi, 0.0, 0.0]]))
    s = np.sqrt(0.5)
    np.testing.assert_allclose(quat, [[0, 0, s, s], [1, 0, 0, 0]], atol=1e-12)


def test_inspect_lists_features_roles_and_counts(tmp_path: Path) -> None:
    built = build(tmp_path / "ds", "v3.0")
    inspection = READER.inspect(built.root, ReadOptions())
    streams = {s.topic: s for s in inspection.streams}
    assert inspection.format == "lerobot" and inspection.episodes == 3
    assert inspection.missing == ()
    state = streams["observation.state"]
    assert (state.type, state.count, state.rate_hz) == ("float32[8]", 75, 10.0)
    assert (state.start, state.end) == (0.0, 7.5)
    assert state.role == "eef_pos[0:3] eef_rot[3:7] gripper[7:8]"
    assert streams["observation.images.front"].role == "camera:front"
    assert streams["action"].role == "action[0:7]"
    assert streams["timestamp"].role is None
    assert "LeRobot codebase_version v3.0" in inspection.notes


def test_probe(tmp_path: Path) -> None:
    built = build(tmp_path / "ds", "v2.1", images="image")
    assert READER.probe(built.root)
    assert not READER.probe(tmp_path)
    assert not READER.probe(built.root / "meta" / "info.json")


# ---- bad input ------------------------------------------------------------------------------


def _edit_info(key: str, value: object | None) -> Callable[[Built], None]:
    def edit(built: Built) -> None:
        path = built.root / "meta" / "info.json"
        info = json.loads(path.read_text())
        if value is None:
            del info[key]
        else:
            info[key] = value
        path.write_text(json.dumps(info))

    return edit


def _truncate(kind: str, index: int) -> Callable[[Built], None]:
    def cut(built: Built) -> None:
        path = built.root / built.files[kind][index]
        data = path.read_bytes()
        path.write_bytes(data[: len(data) // 2])

    return cut


def _delete(kind: str, index: int) -> Callable[[Built], None]:
    return lambda built: (built.root / built.files[kind][index]).unlink()


def _garble_info(built: Built) -> None:
    (built.root / "meta" / "info.json").write_text("{not json")


# (damage while building, edit after building, episode named in the error or None, reason)
BAD_CASES = {
    "missing-fps": (Damage(), _edit_info("fps", None), None, "lacks keys ['fps']"),
    "missing-data-path": (Damage(), _edit_info("data_path", None), None, "lacks keys"),
    "unknown-version": (Damage(), _edit_info("codebase_version", "v9.9"), None, "unsupported"),
    "garbled-info": (Damage(), _garble_info, None, "cannot read meta/info.json"),
    "missing-parquet": (Damage(), _delete("data", -1), "episode_000002", "missing data file"),
    "truncated-parquet": (Damage(), _truncate("data", -1), "episode_000002", "cannot read"),
    "missing-mp4": (Damage(), _delete("video", -1), "episode_000002", "video file is missing"),
    "truncated-mp4": (Damage(), _truncate("video", -1), "episode_000002", "cannot open video"),
    "nan-state": (Damage(nan_state=1), None, "episode_000001", "NaN"),
    "zero-length": (Damage(zero_length=1), None, "episode_000001", "zero-length"),
    "short-video": (Damage(short_video=2), None, "episode_000002", "fewer video frames than rows"),
}


@pytest.mark.parametrize("version", ["v2.1", "v3.0"])
@pytest.mark.parametrize("case", list(BAD_CASES))
def test_bad_input_is_one_line(tmp_path: Path, version: str, case: str) -> None:
    damage, edit, episode, reason = BAD_CASES[case]
    # Per-episode files in v2.1 damage only the last episode; v3.0 holds all in one file.
    built = build(tmp_path / "ds", version, lengths=(20, 22, 24), damage=damage)  # type: ignore[arg-type]
    if edit is not None:
        edit(built)
    good: list[Demo] = []
    with pytest.raises(BadInputError) as caught:
        good.extend(READER.episodes(built.root, ReadOptions()))
    message = str(caught.value)
    assert "\n" not in message and message.startswith(str(built.root))
    assert reason in message, message
    if episode is not None:
        shared = version == "v3.0" and case.startswith(("missing-", "truncated-"))
        expected = "episode_000000" if shared else episode
        assert f"episode {expected}" in message, message
        assert len(good) == int(expected[-1])  # the episodes before the bad one were read


@pytest.mark.parametrize("version", ["v2.1", "v3.0"])
@pytest.mark.parametrize("images", ["image", "video"])
def test_a_stamp_going_back_is_sorted_with_warnings(
    tmp_path: Path, version: str, images: str
) -> None:
    """Episode 1's frame 5 repeats frame 3's stamp: like the ROS readers, the rows go in stamp
    order with their images, the repeated stamp keeps its last row, and the demo's sync
    warnings say so; the other episodes are untouched."""
    built = build(tmp_path / "ds", version, images=images,  # type: ignore[arg-type]
                  lengths=(20, 22, 24), damage=Damage(backwards_time=1))
    first, demo, last = read(built.root)
    assert first.sync.warnings == last.sync.warnings == ()
    assert demo.sync.warnings == ("timestamp: 1 out-of-order stamps, sorted",
                                  "timestamp: 1 duplicate stamps, kept the last")
    order = [0, 1, 2, 5, 4, *range(6, 22)]  # frame 3 gives way to frame 5, its later repeat
    assert demo.length == demo.sync.kept == 21 and np.all(np.diff(demo.timestamps) > 0)
    np.testing.assert_array_equal(demo.eef_pos, built.states[1][order, :3])
    np.testing.assert_array_equal(demo.actions, built.actions[1][order])
    # A stored image moves with its row; a video frame is the one at the row's stamp.
    shown = [read_pattern(image)[1] for image in demo.images["front"]]
    assert shown == (order if images == "image" else [0, 1, 2, 3, 4, *range(6, 22)])


def test_metadata_disagreeing_with_rows(tmp_path: Path) -> None:
    built = build(tmp_path / "ds", "v2.1", images="image")
    lines = (built.root / "meta" / "episodes.jsonl").read_text().splitlines()
    entry = json.loads(lines[1])
    entry["length"] += 4
    lines[1] = json.dumps(entry)
    (built.root / "meta" / "episodes.jsonl").write_text("\n".join(lines))
    with pytest.raises(BadInputError, match=r"episode_000001.*found 25 rows"):
        read(built.root)


# ---- memory -----------------------------------------------------------------------------------

MEASURE = """
import json, os, sys, tracemalloc
import pyarrow as pa, pyarrow.parquet as pq
from annotate.readers.base import ReadOptions
from annotate.readers.lerobot.reader import LeRobotReader

pools = []  # a pool must outlive every buffer it handed out: keep them all

def peaks(run):
    pool = pa.proxy_memory_pool(pa.default_memory_pool())
    pools.append(pool)
    pa.set_memory_pool(pool)
    tracemalloc.start()
    run()
    numpy_peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return pool.max_memory(), numpy_peak

def iterate(root):
    for demo in LeRobotReader().episodes(root, ReadOptions()):
        del demo

small, large, data = sys.argv[1:]
iterate(small)  # warm up: first-use allocations (imports, codecs) are not the reader's
out = {"small": peaks(lambda: iterate(small)), "large": peaks(lambda: iterate(large)),
       "whole_file": peaks(lambda: pq.read_table(data))}
print(json.dumps(out), flush=True)
os._exit(0)  # buffers of the proxy pools are still alive: skip the teardown that frees them
"""


def test_memory_does_not_grow_with_the_number_of_episodes(tmp_path: Path) -> None:
    """Peak Arrow and numpy memory for 40 episodes stays within 1.5x of that for 10.

    One v3 file, one row group, incompressible 64x64 PNGs (~12 KB a row): a reader that loads
    the file (or keeps earlier episodes) needs 4x more for 40 episodes than for 10. Both files
    exceed the reader's fixed working set (a 1 MiB parquet page, its buffer, a 64-row batch):
    with only 3 episodes the file is smaller than that and the ratio would measure the file.
    """
    options = {"lengths": (20,) * 10, "images": "image", "size": 64, "noise": True}
    small = build(tmp_path / "small", "v3.0", **options)  # type: ignore[arg-type]
    options["lengths"] = (20,) * 40
    large = build(tmp_path / "large", "v3.0", **options)  # type: ignore[arg-type]
    data = large.root / large.files["data"][0]
    assert pq.ParquetFile(data).num_row_groups == 1
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    result = subprocess.run(
        [sys.executable, "-c", MEASURE, str(small.root), str(large.root), str(data)],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
        check=True,
    )
    peaks = json.loads(result.stdout.strip().splitlines()[-1])
    (arrow_small, numpy_small), (arrow_large, numpy_large) = peaks["small"], peaks["large"]
    assert arrow_large <= 1.5 * arrow_small, peaks
    assert numpy_large <= 1.5 * numpy_small, peaks
    # The measure can tell: reading the whole file needs far more than one episode at a time.
    assert peaks["whole_file"][0] > 3 * arrow_large, peaks


def test_data_files_are_never_read_whole(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    built = build(tmp_path / "ds", "v3.0", lengths=(20,) * 6, images="image", per_file=3)
    real = pq.read_table
    opened: list[str] = []

    def spy(source: object, *args: object, **kwargs: object) -> object:
        opened.append(str(source))
        return real(source, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(pq, "read_table", spy)
    assert len(read(built.root)) == 6
    assert opened and not [p for p in opened if "/data/" in p]  # only meta/ tables
