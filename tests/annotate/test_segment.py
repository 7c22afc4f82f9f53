"""Phase 1 segmentation: hand-made trajectories, the real human demos, the simulated suite.

The simulated checks compare boundaries with the recorder's hidden phase labels
(`<stem>.phases.json`), which only tests and benches read; bench/bench_segmentation.py holds
the scoring used here and prints the full per-task table.
"""

from __future__ import annotations

import importlib.util
import itertools
import sys
from dataclasses import replace
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from annotate.demo import Demo, Source
from annotate.errors import AnnotateError
from annotate.readers import ReadOptions, get_reader
from annotate.segment import Segment, SegmentConfig, SegmentResult, segment

ROOT = Path(__file__).resolve().parents[2]
HUMAN = sorted((ROOT / "tests" / "data" / "robosuite-human").glob("*.hdf5"))
RATE = 20.0  # Hz, the control rate of every demo here


def _bench() -> ModuleType:
    path = ROOT / "bench" / "bench_segmentation.py"
    # A bench script imports its neighbours (bench/results_file.py) as Python does for a script
    # run from its own folder.
    if str(path.parent) not in sys.path:
        sys.path.insert(0, str(path.parent))
    spec = importlib.util.spec_from_file_location("bench_segmentation", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def make_demo(
    velocity: np.ndarray, opening: np.ndarray, command: np.ndarray | None = None
) -> Demo:
    """A demo at 20 Hz whose eef moves with `velocity` (T, 3) m/s: row t is action t's motion.

    actions: (T, 7) with the command (-1 open, +1 close) last, or (T, 6) without one.
    """
    t = velocity.shape[0]
    pos = np.zeros((t, 3))
    pos[1:] = np.cumsum(velocity[:-1] / RATE, axis=0)
    quat = np.tile([0.0, 0.0, 0.0, 1.0], (t, 1))
    actions = np.hstack([velocity / 0.5, np.zeros((t, 3))])  # OSC-like deltas, no rotation
    if command is not None:
        actions = np.hstack([actions, command[:, None]])
    return Demo(
        episode_id="synthetic",
        task="synthetic",
        instruction="",
        timestamps=np.arange(t) / RATE,
        images={},
        eef_pos=pos.astype(np.float32),
        eef_quat=quat.astype(np.float32),
        gripper=np.clip(opening, 0.0, 1.0).astype(np.float32),
        joints=None,
        actions=actions.astype(np.float32),
        source=Source("synthetic", "synthetic", "0" * 64, "0"),
    )


# The clean pick: approach, stop, close, lift, carry, lower, stop, open, rest (frames).
PICK_LENGTH = 92
CLOSE_AT, OPEN_AT = 25, 82
PICK_EXPECTED = [
    (20, "motion"),  # the arm stops over the cube
    (25, "gripper"),  # close
    (31, "motion"),  # lift starts
    (45, "motion"),  # carry: turns 90 degrees
    (65, "motion"),  # lower: turns again
    (77, "motion"),  # stops
    (82, "gripper"),  # open
]


def clean_pick(opening_noise: float = 0.0, with_command: bool = True, seed: int = 0) -> Demo:
    velocity = np.zeros((PICK_LENGTH, 3))
    velocity[0:20] = [0.15, 0.0, -0.1]  # approach, 0.18 m/s
    velocity[31:45] = [0.0, 0.0, 0.15]  # lift
    velocity[45:65] = [0.15, 0.0, 0.0]  # carry: a 90 degree turn without stopping
    velocity[65:77] = [0.0, 0.0, -0.15]  # lower: another turn
    opening = np.ones(PICK_LENGTH)
    opening[CLOSE_AT + 1 : CLOSE_AT + 6] = np.linspace(0.9, 0.5, 5)  # fingers close on the cube
    opening[CLOSE_AT + 6 : OPEN_AT + 1] = 0.5
    opening[OPEN_AT + 1 : OPEN_AT + 6] = np.linspace(0.6, 1.0, 5)
    opening += np.random.default_rng(seed).normal(0.0, opening_noise, PICK_LENGTH)
    frames = np.arange(PICK_LENGTH)
    command = np.where((frames >= CLOSE_AT) & (frames < OPEN_AT), 1.0, -1.0)
    return make_demo(velocity, opening, command if with_command else None)


def starts(result: SegmentResult) -> list[tuple[int, str]]:
    return [(s.start, s.boundary) for s in result.segments[1:]]


def assert_near(
    found: list[tuple[int, str]], expected: list[tuple[int, str]], tol: int = 2
) -> None:
    assert len(found) == len(expected), (found, expected)
    for (frame, kind), (want, want_kind) in zip(found, expected, strict=True):
        assert abs(frame - want) <= tol and kind == want_kind, (found, expected)


def assert_valid(result: SegmentResult, length: int) -> None:
    """Contiguous segments covering [0, length), indexed in order, the first one a "start"."""
    segs = result.segments
    assert segs[0].start == 0 and segs[-1].end == length and segs[0].boundary == "start"
    assert [s.index for s in segs] == list(range(len(segs)))
    assert all(a.end == b.start for a, b in itertools.pairwise(segs))
    assert all(s.boundary in ("gripper", "motion") for s in segs[1:])
    if length >= result.min_frames:
        assert min(s.length for s in segs) >= result.min_frames
    assert result.speed.shape == (length,) and result.gripper.shape == (length,)


# --- hand-made trajectories -------------------------------------------------------------------


@pytest.mark.parametrize("with_command", [True, False], ids=["opening+command", "opening"])
def test_clean_pick_gives_the_expected_boundaries(with_command: bool) -> None:
    result = segment(clean_pick(with_command=with_command))
    assert_valid(result, PICK_LENGTH)
    assert result.gripper_source == ("opening+command" if with_command else "opening")
    assert_near(starts(result), PICK_EXPECTED)
    # Rule 1 boundaries sit on the frame of the command (the last one at the old opening).
    assert [f for f, k in starts(result) if k == "gripper"] == [CLOSE_AT, OPEN_AT]


@pytest.mark.parametrize("seed", range(5))
def test_finger_jitter_makes_no_boundary(seed: int) -> None:
    noisy = segment(clean_pick(opening_noise=0.02, with_command=False, seed=seed))
    assert_near(starts(noisy), PICK_EXPECTED)
    # A gripper that stays open but jitters (contact, sensor noise): no Rule 1 boundary at all.
    rng = np.random.default_rng(seed)
    jitter = 0.97 + rng.normal(0.0, 0.02, 60)
    still = segment(make_demo(np.zeros((60, 3)), jitter, -np.ones(60)))
    assert [s.boundary for s in still.segments] == ["start"]


def test_a_finger_bounce_while_holding_is_debounced() -> None:
    demo = clean_pick(with_command=False)
    opening = demo.gripper.copy()
    opening[50:52] = 1.0  # the fingers spring open for 2 frames while the cube is held
    result = segment(replace(demo, gripper=opening))
    assert_near(starts(result), PICK_EXPECTED)
    # ... and so is a command flicker shorter than the debounce (the real nut-assembly demo).
    command = clean_pick().actions[:, -1].copy()
    command[55:58] = -1.0
    flicker = segment(make_demo(np.zeros((PICK_LENGTH, 3)), np.ones(PICK_LENGTH), command))
    assert flicker.gripper_source == "command"
    assert starts(flicker) == [(CLOSE_AT, "gripper"), (OPEN_AT, "gripper")]


def sliver_pick() -> Demo:
    """The arm stops 2 frames (0.1 s) before the fingers close, lifts 0.9 s later."""
    velocity = np.zeros((60, 3))
    velocity[:20] = [0.2, 0.0, 0.0]
    velocity[40:] = [0.0, 0.0, 0.2]
    opening = np.ones(60)
    opening[23:28] = np.linspace(0.9, 0.5, 5)
    opening[28:] = 0.5
    return make_demo(velocity, opening, np.where(np.arange(60) >= 22, 1.0, -1.0))


def test_a_sliver_is_merged_keeping_the_gripper_boundary() -> None:
    # The 2-frame segment between the stop and the close is merged away.
    result = segment(sliver_pick())
    assert_valid(result, 60)
    assert_near(starts(result), [(22, "gripper"), (40, "motion")], tol=1)
    # A larger minimum merges the pick's short stops and keeps its gripper boundaries.
    coarse = segment(clean_pick(), SegmentConfig(min_segment_seconds=0.4))  # 8 frames
    assert_valid(coarse, PICK_LENGTH)
    assert_near(starts(coarse), [(25, "gripper"), (45, "motion"), (65, "motion"), (82, "gripper")])


def test_a_static_demo_is_one_segment() -> None:
    for length in (1, 2, 50):
        result = segment(make_demo(np.zeros((length, 3)), np.ones(length), -np.ones(length)))
        assert result.segments == (Segment(0, 0, length, "start"),)
        assert result.gripper_source == "command"  # the opening never moves
    none = segment(make_demo(np.zeros((30, 3)), np.ones(30)))
    assert none.gripper_source == "none" and len(none.segments) == 1


@pytest.mark.parametrize("seed", range(12))
def test_segments_always_cover_the_demo_and_are_deterministic(seed: int) -> None:
    rng = np.random.default_rng(seed)
    length = int(rng.integers(5, 300))
    # Random moves and pauses, random grasps: whatever comes out must be a valid partition.
    velocity = rng.normal(0.0, 0.15, (length, 3)) * (rng.random((length, 1)) < 0.7)
    opening = np.repeat(rng.random(length // 5 + 1) > 0.5, 5)[:length] * 0.6 + 0.4
    command = np.where(opening < 0.7, 1.0, -1.0)
    config = SegmentConfig(min_segment_seconds=int(rng.integers(1, 8)) / RATE)
    demo = make_demo(velocity, opening + rng.normal(0.0, 0.03, length), command)
    first, second = segment(demo, config), segment(demo, config)
    assert_valid(first, length)
    assert first.segments == second.segments
    assert not first.speed.flags.writeable


def test_config_is_validated() -> None:
    bad = [
        {"closed_below": 0.9},
        {"gripper_signal": "fingers"},
        {"moving_above": 0.01},
        {"smooth_frames": 4},
        {"min_segment_seconds": -0.1},
        {"pause_seconds": float("nan")},
        {"gripper_debounce": 1.5},
        {"rotation_radius": -0.1},
        {"turn_degrees": 200.0},
    ]
    for fields in bad:
        with pytest.raises(AnnotateError, match="SegmentConfig"):
            SegmentConfig(**fields)  # type: ignore[arg-type]


# --- Rule 1 on the real human demos -----------------------------------------------------------


def human_demos() -> list[tuple[str, Demo]]:
    return [
        (f"{path.stem}#{k}", demo)
        for path in HUMAN
        for k, demo in enumerate(get_reader("hdf5").episodes(path, ReadOptions()))
    ]


def test_every_command_flip_of_the_real_demos_is_a_boundary() -> None:
    assert len(HUMAN) == 6
    config = SegmentConfig()
    flips_total = 0
    for name, demo in human_demos():
        result = segment(demo, config)
        assert_valid(result, demo.length)
        flips = _bench().command_flips(demo.actions[:, -1], config.gripper_debounce)
        flips_total += len(flips)
        for flip in flips:
            near = [b for b in result.boundaries if abs(b - flip) <= 2]
            assert near, f"{name}: command flip at {flip} is no boundary ({result.boundaries})"
        assert min(s.length for s in result.segments) >= result.min_frames, name
    assert flips_total == 18  # 1 + 1 + 4 + 8 + 2 + 3 x 1, the nut-assembly flicker debounced


# --- the simulated suite against the experts' phase labels --------------------------------------

FAST_TASKS = ("lift", "stack", "door", "pick-place-can")


def _record(out: Path, tasks: tuple[str, ...], per_task: int) -> Path:
    recording = pytest.importorskip("sim.recording")
    recording.record_demos(recording.RecordConfig(tasks, per_task, "hdf5", out, 0, ()))
    return out


def _check(table: dict, tasks: tuple[str, ...]) -> None:
    assert set(table) == set(tasks)
    for task, row in table.items():
        # Precision counts every boundary found; recall leaves out the phase starts the robot
        # state does not show (bench UNSEEN, and phases shorter than the minimum segment).
        assert row["precision"] >= 0.8, (task, row)
        assert row["seen_precision"] >= 0.8 and row["seen_recall"] >= 0.8, (task, row)


def test_boundaries_match_the_phase_labels_of_a_few_simulated_demos(tmp_path: Path) -> None:
    demos = _record(tmp_path / "demos", FAST_TASKS, 2)
    table = _bench().evaluate(demos, list(FAST_TASKS), SegmentConfig(), 3)
    _check(table, FAST_TASKS)
    for task in ("stack", "door", "pick-place-can"):  # every phase start there shows
        assert table[task]["recall"] >= 0.8, (task, table[task])


@pytest.mark.slow
def test_boundaries_match_the_phase_labels_of_the_whole_suite(tmp_path: Path) -> None:
    tasks = tuple(pytest.importorskip("sim.tasks").TASKS)
    assert len(tasks) == 9
    demos = _record(tmp_path / "demos", tasks, 5)
    _check(_bench().evaluate(demos, list(tasks), SegmentConfig(), 3), tasks)


# --- gripper command conventions, finger twitches, pauses, rates ---------------------------------


def lagging_pick(lag: int = 3) -> Demo:
    """The clean pick whose fingers follow the command `lag` frames late (a real Panda lags)."""
    demo = clean_pick()
    opening = np.ones(PICK_LENGTH)
    opening[lag:] = demo.gripper[:-lag]
    return replace(demo, gripper=opening.astype(np.float32))


def with_command(demo: Demo, command: np.ndarray) -> Demo:
    actions = demo.actions.copy()
    actions[:, -1] = command
    return replace(demo, actions=actions.astype(np.float32))


CONVENTIONS = {
    "plus-minus-one": (-1.0, 1.0),  # robosuite
    "minus-one-zero": (-1.0, 0.0),  # older robosuite human demos
    "zero-one": (0.0, 1.0),
    "one-zero": (1.0, 0.0),  # 1 = open (a LeRobot-style gripper target)
}


@pytest.mark.parametrize("convention", [*CONVENTIONS, "continuous"])
def test_every_two_level_gripper_command_times_the_boundaries(convention: str) -> None:
    demo = lagging_pick()
    closed = demo.actions[:, -1] > 0
    if convention == "continuous":  # a trigger: two noisy clusters and a ramp between them
        noise = np.random.default_rng(0).normal(0.0, 0.02, PICK_LENGTH)
        command = np.where(closed, 0.8, 0.05) + noise
        command[CLOSE_AT - 1] = 0.4
    else:
        open_level, closed_level = CONVENTIONS[convention]
        command = np.where(closed, closed_level, open_level)
    result = segment(with_command(demo, command))
    assert result.gripper_source == "opening+command"
    assert [f for f, k in starts(result) if k == "gripper"] == [CLOSE_AT, OPEN_AT]
    # Without the command the same fingers put the boundaries 3 frames late.
    late = segment(demo, SegmentConfig(gripper_signal="opening"))
    assert [f for f, k in starts(late) if k == "gripper"] == [CLOSE_AT + 3, OPEN_AT + 3]
    # The command alone (the opening never moves) gives the same frames.
    still = segment(replace(with_command(demo, command), gripper=np.ones(PICK_LENGTH, np.float32)))
    assert still.gripper_source == "command"
    assert [f for f, k in starts(still) if k == "gripper"] == [CLOSE_AT, OPEN_AT]


def test_a_minus_one_zero_command_on_a_real_demo_gives_the_plus_minus_one_boundaries() -> None:
    name, demo = human_demos()[1]
    assert "lift" in name
    original = segment(demo)
    older = with_command(demo, np.where(demo.actions[:, -1] > 0, 0.0, -1.0))
    assert segment(older).segments == original.segments
    assert segment(older).gripper_source == original.gripper_source == "opening+command"


def test_a_column_that_is_no_command_is_not_read_as_one() -> None:
    demo = clean_pick()
    spikes = np.zeros(PICK_LENGTH)
    spikes[[10, 50]] = 0.3  # a motion column: nearly always 0, two spikes
    ramp = np.linspace(-1.0, 1.0, PICK_LENGTH)  # continuous, no clusters
    for column in (spikes, ramp, np.zeros(PICK_LENGTH)):
        assert segment(with_command(demo, column)).gripper_source == "opening"


def twitching_pick(command: bool) -> Demo:
    """The clean pick whose fingers close halfway and reopen in frames 2-9 (a Sawyer after
    reset) while the command stays "open"."""
    demo = clean_pick(with_command=command)
    opening = demo.gripper.copy()
    opening[2:10] = [0.7, 0.5, 0.5, 0.5, 0.5, 0.5, 0.7, 0.9]
    return replace(demo, gripper=opening)


@pytest.mark.parametrize("command", [True, False], ids=["command", "opening-only"])
def test_a_start_up_twitch_makes_no_grasp(command: bool) -> None:
    result = segment(twitching_pick(command))
    assert_near(starts(result), PICK_EXPECTED)
    if not command:  # without the settle window the twitch makes gripper boundaries
        twitch = segment(twitching_pick(False), SegmentConfig(settle_seconds=0.0))
        assert [k for f, k in starts(twitch) if f < 12].count("gripper") >= 1


def test_finger_motion_while_the_command_holds_is_no_boundary() -> None:
    demo = clean_pick()
    opening = demo.gripper.copy()
    opening[55:65] = 1.0  # the held cube slips out and the fingers spring open: command closed
    result = segment(replace(demo, gripper=opening))
    assert [f for f, k in starts(result) if k == "gripper"] == [CLOSE_AT, OPEN_AT]


def reach(second: list[float], pause: int) -> Demo:
    """1 s of reaching along x, a pause of `pause` frames, 1 s along `second`, rest."""
    velocity = np.zeros((40 + pause + 20, 3))
    velocity[:20] = [0.15, 0.0, 0.0]
    velocity[20 + pause : 40 + pause] = second
    length = velocity.shape[0]
    return make_demo(velocity, np.ones(length), -np.ones(length))


def test_a_brief_pause_is_no_segment_and_splits_only_a_new_direction() -> None:
    same = segment(reach([0.15, 0.0, 0.0], pause=10))  # 0.5 s, the same way on
    assert [f for f, _ in starts(same)] == [pytest.approx(50, abs=2)]  # the final stop only
    turn = segment(reach([0.0, 0.0, 0.15], pause=10))  # 0.5 s, then up
    assert [f for f, _ in starts(turn)] == [pytest.approx(30, abs=2), pytest.approx(50, abs=2)]
    long = segment(reach([0.15, 0.0, 0.0], pause=30))  # 1.5 s: a stop, then a new move
    assert len(long.segments) == 4
    keep = segment(reach([0.15, 0.0, 0.0], pause=10), SegmentConfig(pause_seconds=0.0))
    assert len(keep.segments) == 4


def resampled(demo: Demo, factor: int) -> Demo:
    """`demo` recorded `factor` times faster: positions and opening interpolated."""
    t = demo.timestamps
    fine = np.arange((demo.length - 1) * factor + 1) / (RATE * factor)

    def interp(values: np.ndarray) -> np.ndarray:
        return np.stack([np.interp(fine, t, c) for c in values.T], axis=1).astype(np.float32)

    index = np.minimum(np.round(fine * RATE).astype(int), demo.length - 1)
    return replace(
        demo, timestamps=fine, eef_pos=interp(demo.eef_pos), eef_quat=demo.eef_quat[index],
        gripper=interp(demo.gripper[:, None])[:, 0], actions=demo.actions[index],
    )


def test_the_minimum_segment_is_a_duration_whatever_the_rate() -> None:
    # The arm stops 0.1 s before the fingers close: a sliver at 20 Hz (2 frames) and at 100 Hz
    # (10 frames, over the old 3-frame minimum); both merge it.
    for factor in (1, 5):
        fast = resampled(sliver_pick(), factor)
        result = segment(fast)
        assert result.min_frames == 3 * factor
        times = [float(fast.timestamps[s.start]) for s in result.segments[1:]]
        assert [s.boundary for s in result.segments[1:]] == ["gripper", "motion"], factor
        assert times == [pytest.approx(1.1, abs=0.1), pytest.approx(2.0, abs=0.1)], factor


def test_an_old_min_segment_setting_names_its_successor(tmp_path: Path) -> None:
    from annotate.config import resolve_config

    old = tmp_path / "annotate.yaml"
    old.write_text("segment: {min_segment: 3}\n", encoding="utf-8")
    with pytest.raises(AnnotateError, match="min_segment_seconds"):
        resolve_config(old)
    new = tmp_path / "new.yaml"
    new.write_text("segment: {min_segment_seconds: 0.2}\n", encoding="utf-8")
    assert resolve_config(new).segment.min_segment_seconds == 0.2
