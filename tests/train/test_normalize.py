"""The normaliser's statistics: the std floors, and the larger floor of bounded dimensions."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from contract.layout import bounded_state
from train.episodes import open_shards, read_episodes
from train.normalize import BOUNDED_MIN_STD, Normalizer


def test_the_std_floor_bounds_how_much_a_still_dimension_is_enlarged(shards: Path) -> None:
    index = open_shards(shards)
    episodes = read_episodes(index, list(index.by_task("lift")), index.cameras)
    state = np.concatenate([e.state for e in episodes]).astype(np.float64)
    action = np.concatenate([e.action for e in episodes]).astype(np.float64)
    for floor in (0.01, 0.1, 0.5):
        fitted = Normalizer.from_episodes(episodes, min_std=floor)
        expected_state = np.maximum(state.std(0), floor).astype(np.float32)
        expected_action = np.maximum(action.std(0), floor).astype(np.float32)
        np.testing.assert_array_equal(fitted.state_std, expected_state)
        np.testing.assert_array_equal(fitted.action_std, expected_action)
    # the default floor is 0.01, and 0.5 lifts some dimension of these demos
    default = Normalizer.from_episodes(episodes)
    at_default = Normalizer.from_episodes(episodes, 0.01)
    np.testing.assert_array_equal(default.state_std, at_default.state_std)
    assert (Normalizer.from_episodes(episodes, 0.5).state_std > default.state_std).any()


def test_a_bounded_dimension_gets_its_own_floor(shards: Path) -> None:
    """Lift holds the wrist still: its quaternion's std is under 0.25 and gets that floor, while
    the positions keep their own std (or the 0.01 floor), as `min_std` alone would give them."""
    index = open_shards(shards)
    episodes = read_episodes(index, list(index.by_task("lift")), index.cameras)
    bounded = np.array([bounded_state(name) for name in index.state_names])
    assert bounded.any() and not bounded.all()
    raw = np.concatenate([e.state for e in episodes]).astype(np.float64).std(0)
    fitted = Normalizer.from_episodes(episodes, bounded=list(bounded))
    plain = Normalizer.from_episodes(episodes)
    np.testing.assert_array_equal(fitted.state_std[~bounded], plain.state_std[~bounded])
    expected = np.maximum(raw[bounded], BOUNDED_MIN_STD).astype(np.float32)
    np.testing.assert_array_equal(fitted.state_std[bounded], expected)
    quaternion = [i for i, name in enumerate(index.state_names) if name.startswith("eef_quat.")]
    assert (raw[quaternion] < BOUNDED_MIN_STD).any()  # the floor does lift something here
    np.testing.assert_array_equal(fitted.state_mean, plain.state_mean)
    np.testing.assert_array_equal(fitted.action_std, plain.action_std)  # actions: min_std
    # the floor of bounded dimensions is its own setting
    other = Normalizer.from_episodes(episodes, bounded=list(bounded), bounded_min_std=0.5)
    assert (other.state_std[bounded] >= 0.5).all()
    with pytest.raises(ValueError, match="bounded flags"):
        Normalizer.from_episodes(episodes, bounded=[True])
