"""FWT, NBT, AUC and Final SR against values computed by hand from the paper's formulas."""

from __future__ import annotations

import numpy as np
import pytest

from evaluate.errors import EvaluateError
from evaluate.metrics import auc, continual_metrics, final_sr, fwt, nbt

NAN = np.nan

# Three stages, one task each (rows: after stage t; columns: task introduced at stage k).
R3 = np.array(
    [
        [0.8, NAN, NAN],
        [0.6, 0.9, NAN],
        [0.4, 0.7, 1.0],
    ]
)


def test_three_stage_stream_by_hand() -> None:
    # FWT = (0.8 + 0.9 + 1.0) / 3
    assert fwt(R3) == pytest.approx(0.9)
    # NBT = 1/3 * [ 1/2 * ((0.8 - 0.6) + (0.8 - 0.4)) + 1/1 * (0.9 - 0.7) ] = 1/3 * 0.5;
    # the last task has no forgetting term but still counts in the 1/T.
    assert nbt(R3) == pytest.approx(0.5 / 3)
    # AUC = 1/3 * [ (0.8 + 0.6 + 0.4) / 3 + (0.9 + 0.7) / 2 + 1.0 / 1 ] = 1/3 * 2.4
    assert auc(R3) == pytest.approx(0.8)
    # Final SR = (0.4 + 0.7 + 1.0) / 3
    assert final_sr(R3) == pytest.approx(0.7)


def test_four_stage_stream_with_backward_transfer_by_hand() -> None:
    r = np.array(
        [
            [0.5, NAN, NAN, NAN],
            [0.7, 0.6, NAN, NAN],  # task 0 improves after stage 1: negative forgetting
            [0.2, 0.6, 0.9, NAN],
            [0.0, 0.3, 0.5, 0.4],
        ]
    )
    metrics = continual_metrics(r, [0, 1, 2, 3], ["a", "b", "c", "d"])
    terms = {t.task: t for t in metrics.per_task}
    # Task a: NBT_a = ((0.5-0.7) + (0.5-0.2) + (0.5-0.0)) / 3 = 0.6 / 3 = 0.2
    assert terms["a"].nbt == pytest.approx(0.2)
    # Task b: ((0.6-0.6) + (0.6-0.3)) / 2 = 0.15; task c: 0.9 - 0.5 = 0.4; task d: none
    assert terms["b"].nbt == pytest.approx(0.15)
    assert terms["c"].nbt == pytest.approx(0.4)
    assert terms["d"].nbt is None
    assert metrics.nbt == pytest.approx((0.2 + 0.15 + 0.4) / 4)
    assert metrics.fwt == pytest.approx((0.5 + 0.6 + 0.9 + 0.4) / 4)
    # AUC terms: a (0.5+0.7+0.2+0.0)/4 = 0.35, b (0.6+0.6+0.3)/3 = 0.5, c 0.7, d 0.4
    assert terms["a"].auc == pytest.approx(0.35)
    assert metrics.auc == pytest.approx((0.35 + 0.5 + 0.7 + 0.4) / 4)
    assert metrics.final_sr == pytest.approx((0.0 + 0.3 + 0.5 + 0.4) / 4)
    assert terms["c"].final == pytest.approx(0.5) and terms["c"].fwt == pytest.approx(0.9)


def test_no_forgetting_and_perfect_stream() -> None:
    r = np.where(np.tril(np.ones((3, 3))) > 0, 1.0, np.nan)
    assert (fwt(r), nbt(r), auc(r), final_sr(r)) == (1.0, 0.0, 1.0, 1.0)


def test_single_stage_multitask_run_has_only_final_sr() -> None:
    metrics = continual_metrics(np.array([[0.5, 1.0, 0.0]]), [0, 0, 0], ["a", "b", "c"])
    assert metrics.final_sr == pytest.approx(0.5)
    assert (metrics.fwt, metrics.nbt, metrics.auc) == (None, None, None)


def test_stage_that_introduces_two_tasks() -> None:
    # Stage 0 trains a and b, stage 1 adds c: columns are tasks, each with its own diagonal.
    r = np.array([[0.6, 0.8, NAN], [0.4, 0.8, 0.5]])
    metrics = continual_metrics(r, [0, 0, 1])
    assert metrics.fwt == pytest.approx((0.6 + 0.8 + 0.5) / 3)
    assert metrics.nbt == pytest.approx((0.2 + 0.0) / 3)
    assert metrics.auc == pytest.approx((0.5 + 0.8 + 0.5) / 3)


@pytest.mark.parametrize(
    "matrix, introduced",
    [
        (np.array([[0.5, NAN], [NAN, 0.5]]), [0, 1]),  # a seen task without a value
        (np.array([[1.5]]), [0]),  # not a rate
        (np.array([[0.5, 0.5]]), [0]),  # a column without a task
        (np.array([[0.5]]), [1]),  # introduced after the last stage
    ],
)
def test_bad_matrices_are_refused(matrix: np.ndarray, introduced: list[int]) -> None:
    with pytest.raises(EvaluateError):
        continual_metrics(matrix, introduced)
