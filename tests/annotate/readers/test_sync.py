"""annotate.readers.sync on hand-made stamps: as-of sampling, staleness drops, duplicates,
order, clocks."""

from __future__ import annotations

import numpy as np
import pytest

from annotate.readers.sync import Stream, align, as_of, clean_stamps, rate_reference


def stream(name: str, times: list[float], required: bool = True) -> Stream:
    return Stream(name, np.array(times, dtype=np.float64), required)


def test_as_of_picks_the_latest_sample_at_or_before() -> None:
    times = np.array([0.0, 0.1, 0.2])
    np.testing.assert_array_equal(
        as_of(times, np.array([-0.1, 0.0, 0.15, 0.2, 9.0])), [-1, 0, 1, 2, 2]
    )


def test_aligned_streams_on_the_same_clock_keep_everything() -> None:
    camera = stream("cam", [0.0, 0.1, 0.2, 0.3])
    pose = stream("pose", [0.0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3])
    result = align(camera, [pose], {}, 0.15)
    assert result.report.kept == 4 and result.report.dropped == {}
    np.testing.assert_array_equal(result.indices["pose"], [0, 2, 4, 6])
    np.testing.assert_array_equal(result.indices["cam"], [0, 1, 2, 3])
    assert result.keep.all()


def test_a_gap_longer_than_the_window_drops_and_counts_frames() -> None:
    camera = stream("cam", [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    other = stream("other", [0.0, 0.1, 0.5, 0.6])  # nothing between 0.1 and 0.5
    result = align(camera, [other], {}, 0.15)
    # 0.2 is 0.1 s old (kept), 0.3 and 0.4 are 0.2 and 0.3 s old (dropped).
    assert result.report.dropped == {"other": 2} and result.report.kept == 5
    np.testing.assert_array_equal(result.keep, [1, 1, 1, 0, 0, 1, 1])
    np.testing.assert_array_equal(result.indices["other"], [0, 1, 1, 2, 3])


def test_per_stream_windows_override_the_default() -> None:
    camera = stream("cam", [0.0, 0.1, 0.2, 0.3, 0.4])
    slow = stream("slow", [0.0, 0.4])
    assert align(camera, [slow], {}, 0.15).report.dropped == {"slow": 2}
    assert align(camera, [slow], {"slow": 0.35}, 0.15).report.dropped == {}


def test_a_stream_that_starts_late_drops_the_early_frames() -> None:
    camera = stream("cam", [0.0, 0.1, 0.2, 0.3])
    late = stream("late", [0.2, 0.3])
    result = align(camera, [late], {}, 1.0)
    assert result.report.dropped == {"late": 2} and result.report.kept == 2


def test_a_frame_is_counted_once_for_the_first_stale_stream() -> None:
    camera = stream("cam", [0.0, 0.1, 0.2])
    a, b = stream("a", [0.0, 0.1]), stream("b", [0.0, 0.1])
    result = align(camera, [a, b], {}, 0.05)
    assert result.report.dropped == {"a": 1} and result.report.kept == 2


def test_optional_streams_never_drop_frames() -> None:
    camera = stream("cam", [0.0, 0.1, 0.2])
    optional = stream("opt", [0.0], required=False)
    result = align(camera, [optional], {}, 0.05)
    assert result.report.kept == 3 and result.report.dropped == {}


def test_duplicates_keep_the_last_message_with_a_warning() -> None:
    order, warnings = clean_stamps("pose", np.array([0.0, 0.1, 0.1, 0.2]))
    np.testing.assert_array_equal(order, [0, 2, 3])
    assert warnings == ["pose: 1 duplicate stamps, kept the last"]
    camera = stream("cam", [0.0, 0.1, 0.2])
    result = align(camera, [stream("pose", [0.0, 0.1, 0.1, 0.2])], {}, 0.15)
    np.testing.assert_array_equal(result.indices["pose"], [0, 2, 3])
    assert any("duplicate" in w for w in result.report.warnings)


def test_out_of_order_stamps_are_sorted_with_a_warning() -> None:
    camera = stream("cam", [0.0, 0.1, 0.2])
    pose = stream("pose", [0.0, 0.2, 0.1])  # indices refer to the original order
    result = align(camera, [pose], {}, 0.15)
    np.testing.assert_array_equal(result.indices["pose"], [0, 2, 1])
    assert any("out-of-order" in w for w in result.report.warnings)


def test_a_disordered_reference_is_sorted_and_keep_refers_to_the_input() -> None:
    camera = stream("cam", [0.2, 0.0, 0.1, 0.1])
    result = align(camera, [stream("pose", [0.0, 0.1, 0.2])], {}, 0.15)
    np.testing.assert_array_equal(result.indices["cam"], [1, 3, 0])
    np.testing.assert_array_equal(result.keep, [True, True, False, True])
    assert len(result.report.warnings) == 2


def test_everything_stale_keeps_nothing() -> None:
    camera = stream("cam", [0.0, 0.1])
    result = align(camera, [stream("pose", [5.0])], {}, 0.15)
    assert result.report.kept == 0 and result.report.dropped == {"pose": 2}


@pytest.mark.parametrize(
    "start, end, rate, count", [(0.0, 1.0, 10.0, 11), (0.0, 0.95, 10.0, 10), (2.0, 2.0, 5.0, 1)]
)
def test_rate_reference_is_a_fixed_clock(start: float, end: float, rate: float, count: int) -> None:
    clock = rate_reference("clock", start, end, rate)
    assert clock.times.shape == (count,) and clock.times[0] == start
    np.testing.assert_allclose(np.diff(clock.times), 1 / rate)
    # Sampling a 20 Hz stream onto the 10 Hz clock picks every other sample.
    if count > 2:
        fast = stream("fast", list(np.arange(0, 21) * 0.05 + start))
        np.testing.assert_array_equal(align(clock, [fast], {}, 0.01).indices["fast"][:3], [0, 2, 4])
