"""alpha at skill transitions on hand-made sequences."""

from __future__ import annotations

import numpy as np
import pytest

from evaluate.alpha import (
    FAR,
    alpha_profile,
    analyse_alpha,
    boundary_profile,
    distance_to_transition,
    relative_decrease,
    skill_normalised,
    split_alpha,
    transition_frames,
)
from evaluate.errors import EvaluateError
from evaluate.samples import DemoEpisode


def _segments(
    starts: list[int], boundaries: list[str], length: int
) -> tuple[np.ndarray, list[str]]:
    """Per-frame segment_start and boundary columns of segments starting at `starts`."""
    segment_start = np.zeros(length, np.int64)
    boundary = [""] * length
    for i, start in enumerate(starts):
        end = starts[i + 1] if i + 1 < len(starts) else length
        segment_start[start:end] = start
        boundary[start:end] = [boundaries[i]] * (end - start)
    return segment_start, boundary


def test_transitions_are_segment_starts_other_than_the_episode_start() -> None:
    segment_start, boundary = _segments([0, 4, 7], ["start", "gripper", "motion"], 10)
    transitions = transition_frames(np.arange(10), segment_start, boundary)
    assert transitions.tolist() == [4, 7]
    assert distance_to_transition(10, transitions).tolist() == [4, 3, 2, 1, 0, 1, 1, 0, 1, 2]
    assert (distance_to_transition(3, np.array([], np.int64)) == FAR).all()


def test_split_and_relative_decrease_by_hand() -> None:
    # alpha 0.5 within 1 frame of the transition at 4 (frames 3-5), 1.0 elsewhere
    alpha = np.array([1.0, 1.0, 1.0, 0.5, 0.5, 0.5, 1.0, 1.0])
    distance = distance_to_transition(8, np.array([4]))
    split = split_alpha(alpha, distance, window=1)
    assert (split.near, split.inside, split.near_frames, split.inside_frames) == (0.5, 1.0, 3, 5)
    assert split.relative_decrease == pytest.approx(0.5)
    assert relative_decrease(0.8, 1.0) == pytest.approx(0.2)
    with pytest.raises(EvaluateError):
        split_alpha(alpha, distance, window=10)  # nothing is "inside"


def test_profile_pools_transitions_and_marks_unreached_offsets() -> None:
    first = (np.array([1.0, 0.2, 0.6, 0.8]), np.array([1]))
    second = (np.array([0.9, 0.4, 0.7]), np.array([1]))
    profile = alpha_profile([first, second], window=2)
    # offset -2 reaches no frame; -1: (1.0 + 0.9)/2; 0: (0.2 + 0.4)/2; +1: (0.6+0.7)/2; +2: 0.8
    np.testing.assert_allclose(profile[1:], [0.95, 0.3, 0.65, 0.8])
    assert np.isnan(profile[0])


def test_analyse_alpha_pools_episodes_and_layers() -> None:
    segment_start, boundary = _segments([0, 5], ["start", "gripper"], 10)
    episode = DemoEpisode(
        episode_id="e", task="lift", instruction="pick up the red cube",
        frame_index=np.arange(10), images={}, state=np.zeros((10, 15), np.float32),
        segment_start=segment_start, boundary=tuple(boundary), skill_id=np.zeros(10, np.int64),
    )
    layer0 = np.where(np.abs(np.arange(10) - 5) <= 1, 0.4, 0.8)
    layer1 = np.full(10, 0.6)
    result = analyse_alpha("lift", [np.stack([layer0, layer1], axis=1)], [episode], window=1)
    assert result.split.near == pytest.approx(0.5) and result.split.inside == pytest.approx(0.7)
    assert result.per_layer == pytest.approx((0.5, 0.0))
    assert result.profile.tolist() == pytest.approx([0.5, 0.5, 0.5])


def _two_skill_episode(length: int, switch: int) -> DemoEpisode:
    segment_start, boundary = _segments([0, switch], ["start", "gripper"], length)
    skill = np.where(np.arange(length) < switch, 0, 1)
    return DemoEpisode(
        episode_id="e", task="lift", instruction="", frame_index=np.arange(length), images={},
        state=np.zeros((length, 15), np.float32), segment_start=segment_start,
        boundary=tuple(boundary), skill_id=skill,
    )


def test_values_are_normalised_within_their_own_skill() -> None:
    # skill 0 runs at 1, skill 1 at 3: both read 1 after normalising, so levels do not mix
    out = skill_normalised([np.array([1.0, 1.0, 3.0, 3.0])], [np.array([0, 0, 1, 1])])
    assert out[0].tolist() == [1.0, 1.0, 1.0, 1.0]
    flat = skill_normalised([np.array([0.0, 0.0])], [np.array([0, 0])])
    assert np.isnan(flat[0]).all()  # a skill whose mean is 0 has no scale


def test_boundary_profile_finds_a_rise_at_the_transition_and_none_on_a_flat_signal() -> None:
    episodes = [_two_skill_episode(40, switch) for switch in (18, 20, 22)]
    flat = [np.where(e.skill_id == 0, 1.0, 4.0) for e in episodes]  # a level per skill
    profile, rows = boundary_profile(flat, episodes, window=10)
    assert rows.shape == (3, 21) and profile.transitions == 3
    assert profile.rise == 0.0 and profile.rise_interval.to_json() == [0.0, 0.0]
    bumped = []
    for e, values in zip(episodes, flat, strict=True):
        switch = int(np.flatnonzero(e.skill_id == 1)[0])
        values = values.copy()
        values[switch - 1 : switch + 2] *= 1.5  # the frames at the boundary, 50 % up
        bumped.append(values)
    profile, _ = boundary_profile(bumped, episodes, window=10)
    at = profile.mean[10]  # offset 0, over its skill's mean
    assert at > 1.3 and profile.mean[0] < 1.0 and profile.mean[-1] < 1.0
    assert profile.rise > 0 and profile.rise_interval.low > 0  # separated from no rise
