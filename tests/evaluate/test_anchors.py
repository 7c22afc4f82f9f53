"""Shared-anchor state gaps on hand-made trajectories."""

from __future__ import annotations

import numpy as np
import pytest

from evaluate.anchors import anchor_steps, pad_to, state_gap
from evaluate.errors import EvaluateError


def test_state_gap_is_the_mean_body_distance_per_step() -> None:
    # Two bodies (eef, cube), three steps: the final checkpoint's eef is 0, 3, 4 cm off in x
    # and its cube 0, 0, 3 cm off in y, so the gaps are mean(0, 0), mean(3, 0), mean(4, 3) cm.
    reference = np.zeros((3, 6))
    final = np.zeros((3, 6))
    final[:, 0] = [0.0, 0.03, 0.04]
    final[:, 4] = [0.0, 0.0, 0.03]
    np.testing.assert_allclose(state_gap(reference, final, 3), [0.0, 0.015, 0.035])


def test_an_episode_that_ended_early_stays_where_it_ended() -> None:
    short = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0]])
    np.testing.assert_array_equal(pad_to(short, 4)[2:], [[0.1, 0, 0], [0.1, 0, 0]])
    gap = state_gap(short, np.zeros((5, 3)), 4)
    np.testing.assert_allclose(gap, [0.0, 0.1, 0.1, 0.1])
    with pytest.raises(EvaluateError):
        state_gap(np.zeros((2, 4)), np.zeros((2, 4)), 2)


def test_anchor_steps_at_fractions() -> None:
    assert anchor_steps(40, (0.25, 0.5)) == [10, 20]
    assert anchor_steps(1, (0.25, 0.5)) == [0]
    assert anchor_steps(0, (0.5,)) == []
