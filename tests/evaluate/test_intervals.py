"""95 % bootstrap intervals: hand-worked cases and agreement with the metric formulas."""

from __future__ import annotations

import numpy as np
import pytest

from evaluate.errors import EvaluateError
from evaluate.intervals import CellCounts, differences, metric_intervals, resample_metrics
from evaluate.metrics import continual_metrics, metric_arrays


def _one_cell(successes: int, episodes: int) -> CellCounts:
    return CellCounts(np.array([[successes]], float), np.array([[episodes]], float), (0,))


def test_one_cell_of_four_episodes_matches_the_hand_worked_binomial_percentiles() -> None:
    # 3 of 4 episodes succeed. A resample's rate is k/4 with k ~ Binomial(4, 3/4):
    # P(k <= 0) = 0.0039, P(k <= 1) = 0.0508, P(k <= 3) = 0.6836. The 2.5 % point falls in
    # k = 1 and the 97.5 % point in k = 4: the interval is [0.25, 1.0].
    interval = metric_intervals([_one_cell(3, 4)], resamples=4000)["final_sr"]
    assert (interval.low, interval.high) == (0.25, 1.0)


def test_a_cell_without_spread_has_a_point_interval() -> None:
    assert metric_intervals([_one_cell(5, 5)])["final_sr"].to_json() == [1.0, 1.0]
    single = metric_intervals([_one_cell(0, 5)])
    assert single["fwt"].to_json() == [None, None]  # one stage: no FWT, NBT, AUC


def test_seeds_are_resampled_too() -> None:
    # Two runs, one always failing and one always succeeding: each resample draws two runs with
    # replacement, so its mean is 0, 0.5 or 1 with probabilities 1/4, 1/2, 1/4 -> [0, 1].
    draws = resample_metrics([_one_cell(0, 5), _one_cell(5, 5)], resamples=4000)["final_sr"]
    assert set(np.unique(draws)) == {0.0, 0.5, 1.0}
    assert abs(np.mean(draws == 0.5) - 0.5) < 0.03
    interval = metric_intervals([_one_cell(0, 5), _one_cell(5, 5)])["final_sr"]
    assert (interval.low, interval.high) == (0.0, 1.0)


def test_differences_are_significant_only_when_their_interval_excludes_zero() -> None:
    found = differences({"a": [_one_cell(10, 10)], "b": [_one_cell(0, 10)], "c": [_one_cell(5, 10)],
                         "d": [_one_cell(5, 10)]})
    by_pair = {(d.a, d.b): d for d in found if d.metric == "final_sr"}
    assert by_pair["a", "b"].estimate == 1.0 and by_pair["a", "b"].interval.to_json() == [1.0, 1.0]
    assert by_pair["a", "b"].significant
    assert not by_pair["c", "d"].significant and by_pair["c", "d"].estimate == 0.0
    assert by_pair["a", "c"].significant  # 10/10 against 5/10
    assert all(d.metric == "final_sr" for d in found)  # one stage: nothing else to compare


def test_batched_metrics_agree_with_the_paper_formulas() -> None:
    rng = np.random.default_rng(0)
    for introduced in ([0, 1, 2, 3], [0, 0, 1, 2]):
        stages = max(introduced) + 1
        matrix = rng.uniform(size=(stages, len(introduced)))
        for column, stage in enumerate(introduced):
            matrix[:stage, column] = np.nan
        expected = continual_metrics(matrix, introduced).as_dict()
        got = metric_arrays(matrix[None], introduced)
        for key, value in expected.items():
            assert got[key][0] == pytest.approx(value)


def test_counts_must_be_consistent() -> None:
    with pytest.raises(EvaluateError):
        CellCounts(np.array([[6.0]]), np.array([[5.0]]), (0,))
    with pytest.raises(EvaluateError, match="share"):
        resample_metrics([_one_cell(1, 2), CellCounts(np.ones((2, 2)), np.ones((2, 2)), (0, 1))])
