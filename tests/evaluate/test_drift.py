"""Feature drift: cosine distances on hand-made vectors."""

from __future__ import annotations

import numpy as np
import pytest

from evaluate.drift import LEVELS, cosine_distance, summarise
from evaluate.errors import EvaluateError


def test_cosine_distance_by_hand() -> None:
    reference = np.array([[1.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 2.0], [0.0, 0.0]])
    final = np.array([[2.0, 0.0], [0.0, 3.0], [-1.0, -1.0], [1.0, 1.0], [0.0, 0.0]])
    distance = cosine_distance(reference, final)
    # same direction, orthogonal, opposite, 45 degrees, both zero
    np.testing.assert_allclose(distance, [0.0, 1.0, 2.0, 1 - np.sqrt(0.5), 0.0], atol=1e-12)


def test_a_zero_vector_against_a_non_zero_one_is_orthogonal() -> None:
    assert cosine_distance(np.zeros((1, 3)), np.ones((1, 3)))[0] == pytest.approx(1.0)


def test_summary_means_and_shape_checks() -> None:
    distances = {level: np.array([0.1, 0.3]) for level in LEVELS}
    drift = summarise("lift", 0, 2, distances)
    assert drift.samples == 2 and drift.mean["z"] == pytest.approx(0.2)
    assert drift.std["action_horizon"] == pytest.approx(0.1)
    with pytest.raises(EvaluateError):
        cosine_distance(np.zeros((2, 3)), np.zeros((2, 4)))
    with pytest.raises(EvaluateError):
        summarise("lift", 0, 1, {"z": np.array([0.1]), "action_immediate": np.array([])})
