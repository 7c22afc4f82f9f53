"""FWT, NBT, AUC and Final SR from the success matrix, exactly as the paper's Metrics paragraph.

R[t, k] is the success rate after training through stage t on the task introduced at stage k
(0-based here, 1-based in the paper), defined for k <= t; T is the number of stages:

    FWT      = 1/T sum_k R[k, k]
    NBT      = 1/T sum_{k < T-1} 1/(T-1-k) sum_{t > k} (R[k, k] - R[t, k])   (the last task has
               no forgetting term, but the sum is still divided by T)
    AUC      = 1/T sum_k 1/(T-k) sum_{t >= k} R[t, k]
    Final SR = 1/T sum_k R[T-1, k]

`continual_metrics` generalises the columns to tasks (a stage may introduce several tasks: task
k's "diagonal" is its introduction stage s_k, and the 1/T becomes 1/K over the K tasks); with one
task per stage it is the formula above. A single stage (a multitask run) has no stream: only
Final SR is defined, the other three are None. docs/EVALUATION.md compares these with the LIBERO
repository's versions.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from evaluate.errors import EvaluateError


@dataclass(frozen=True)
class TaskMetrics:
    """One task's terms: fwt = R[s, k]; nbt its forgetting term (None for tasks introduced in
    the last stage); auc the mean of R[t, k] over t >= s; final = R[T-1, k]."""

    task: str
    stage: int
    fwt: float
    nbt: float | None
    auc: float
    final: float


@dataclass(frozen=True)
class ContinualMetrics:
    """The four metrics (fractions in [0, 1]; NBT may be negative) and the per-task terms."""

    fwt: float | None
    nbt: float | None
    auc: float | None
    final_sr: float
    per_task: tuple[TaskMetrics, ...]

    def as_dict(self) -> dict[str, float | None]:
        return {"fwt": self.fwt, "nbt": self.nbt, "auc": self.auc, "final_sr": self.final_sr}


def _validated(matrix: np.ndarray, introduced: Sequence[int]) -> np.ndarray:
    matrix = np.asarray(matrix, dtype=np.float64)
    if matrix.ndim != 2 or matrix.shape[0] < 1 or matrix.shape[1] != len(introduced):
        raise EvaluateError(
            f"R must be (stages, tasks) with one column per task, got {matrix.shape} for "
            f"{len(introduced)} tasks"
        )
    stages = matrix.shape[0]
    for column, stage in enumerate(introduced):
        if not 0 <= stage < stages:
            raise EvaluateError(f"task column {column} introduced at stage {stage} of {stages}")
        seen = matrix[stage:, column]
        if not np.all(np.isfinite(seen)) or np.any((seen < 0) | (seen > 1)):
            raise EvaluateError(
                f"R[t, {column}] must be a success rate in [0, 1] for every t >= {stage}"
            )
    return matrix


def continual_metrics(
    matrix: np.ndarray, introduced: Sequence[int], tasks: Sequence[str] | None = None
) -> ContinualMetrics:
    """Metrics of R (stages, tasks; NaN where a task is not yet introduced).

    introduced: the stage that introduces each column's task; tasks: their ids (for the
    per-task records; column numbers when None).
    """
    matrix = _validated(matrix, introduced)
    names = list(tasks) if tasks is not None else [str(i) for i in range(len(introduced))]
    last = matrix.shape[0] - 1
    per_task = []
    for column, stage in enumerate(introduced):
        learned = float(matrix[stage, column])
        later = matrix[stage + 1 :, column]
        per_task.append(
            TaskMetrics(
                task=names[column],
                stage=stage,
                fwt=learned,
                nbt=float(np.mean(learned - later)) if later.size else None,
                auc=float(np.mean(matrix[stage:, column])),
                final=float(matrix[last, column]),
            )
        )
    count = len(per_task)
    final_sr = sum(t.final for t in per_task) / count
    if last == 0:  # one stage: FWT would be Final SR again, NBT and AUC have nothing to average
        return ContinualMetrics(None, None, None, final_sr, tuple(per_task))
    return ContinualMetrics(
        fwt=sum(t.fwt for t in per_task) / count,
        # The paper's convention: tasks without a forgetting term still count in the 1/T.
        nbt=sum(t.nbt for t in per_task if t.nbt is not None) / count,
        auc=sum(t.auc for t in per_task) / count,
        final_sr=final_sr,
        per_task=tuple(per_task),
    )


def metric_arrays(matrix: np.ndarray, introduced: Sequence[int]) -> dict[str, np.ndarray]:
    """The four metrics of many success matrices at once (the bootstrap's resamples).

    matrix: (..., stages, tasks), NaN where a task is not yet introduced; returns arrays of the
    leading shape for "fwt", "nbt", "auc" and "final_sr" (the first three NaN for a single
    stage). The same formulas as `continual_metrics` (tested to agree), on arrays.
    """
    matrix = np.asarray(matrix, dtype=np.float64)
    stages = matrix.shape[-2]
    start = np.asarray(introduced)
    rows = np.arange(stages)[:, None]
    seen, later = rows >= start[None, :], rows > start[None, :]  # (stages, tasks)
    learned = matrix[..., start, np.arange(len(start))]  # R[s_k, k], (..., tasks)
    auc = np.where(seen, matrix, 0.0).sum(-2) / seen.sum(0)
    drops = np.where(later, learned[..., None, :] - matrix, 0.0).sum(-2)
    forgetting = drops / np.maximum(later.sum(0), 1)  # 0 for tasks of the last stage
    final = matrix[..., stages - 1, :].mean(-1)
    if stages == 1:
        none = np.full(final.shape, np.nan)
        return {"fwt": none, "nbt": none, "auc": none, "final_sr": final}
    return {
        "fwt": learned.mean(-1),
        "nbt": forgetting.mean(-1),  # the paper's 1/T, tasks without a term count as 0
        "auc": auc.mean(-1),
        "final_sr": final,
    }


def _diagonal_stream(matrix: np.ndarray) -> ContinualMetrics:
    matrix = np.asarray(matrix, dtype=np.float64)
    if matrix.ndim != 2 or matrix.shape[0] != matrix.shape[1]:
        raise EvaluateError(f"a one-task-per-stage R is square, got {matrix.shape}")
    return continual_metrics(matrix, list(range(matrix.shape[0])))


def fwt(matrix: np.ndarray) -> float | None:
    """FWT of a square R (one task per stage)."""
    return _diagonal_stream(matrix).fwt


def nbt(matrix: np.ndarray) -> float | None:
    """NBT of a square R (one task per stage)."""
    return _diagonal_stream(matrix).nbt


def auc(matrix: np.ndarray) -> float | None:
    """AUC of a square R (one task per stage)."""
    return _diagonal_stream(matrix).auc


def final_sr(matrix: np.ndarray) -> float:
    """Final SR of a square R (one task per stage)."""
    return _diagonal_stream(matrix).final_sr
