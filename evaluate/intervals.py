"""95 % bootstrap intervals for FWT, NBT, AUC and Final SR, and which differences are significant.

Every cell R[t, k] is a success rate over n episodes. One bootstrap resample redraws the n
episodes of every cell with replacement, which for 0/1 outcomes is a Binomial(n, s/n) draw of
the cell's successes, and recomputes the four metrics from the redrawn R. With several runs of
a method (seeds), each resample first draws as many runs as there are, with replacement, then
their episodes, and averages the metrics over the drawn runs: the interval covers both the
episode noise and the seed-to-seed spread. The percentile interval (2.5 %, 97.5 %) of the
resamples is reported.

Two methods differ significantly on a metric when the 95 % interval of the difference of their
resampled means excludes 0 (their resamples are drawn independently: the runs are).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from evaluate.errors import EvaluateError
from evaluate.metrics import metric_arrays

METRIC_KEYS = ("fwt", "nbt", "auc", "final_sr")
RESAMPLES = 2000
LEVEL = 0.95
SEED = 0


@dataclass(frozen=True)
class CellCounts:
    """One run's episodes: successes and episodes per cell of R (stages, tasks), NaN where a
    task is not yet introduced, and each task's introduction stage."""

    successes: np.ndarray
    episodes: np.ndarray
    introduced: tuple[int, ...]

    def __post_init__(self) -> None:
        if self.successes.shape != self.episodes.shape or self.successes.ndim != 2:
            raise EvaluateError("successes and episodes must be matrices of the same shape")
        seen = ~np.isnan(self.episodes)
        if np.any(self.episodes[seen] < 1) or np.any(self.successes[seen] > self.episodes[seen]):
            raise EvaluateError("an evaluated cell needs 1 <= episodes and successes <= episodes")

    @property
    def rates(self) -> np.ndarray:
        return self.successes / self.episodes


@dataclass(frozen=True)
class Interval:
    low: float
    high: float

    def excludes_zero(self) -> bool:
        return self.low > 0 or self.high < 0

    def to_json(self) -> list[float | None]:
        return [_nullable(self.low), _nullable(self.high)]


def _nullable(value: float) -> float | None:
    return None if np.isnan(value) else float(value)


def resample_run(counts: CellCounts, resamples: int, rng: np.random.Generator) -> np.ndarray:
    """(resamples, stages, tasks): R with every cell's episodes drawn again with replacement."""
    seen = ~np.isnan(counts.episodes)
    n = np.where(seen, counts.episodes, 1).astype(np.int64)
    p = np.where(seen, counts.rates, 0.0)
    draws = rng.binomial(n, p, size=(resamples, *n.shape)) / n
    return np.where(seen, draws, np.nan)


def resample_metrics(
    runs: Sequence[CellCounts], resamples: int = RESAMPLES, seed: int = SEED
) -> dict[str, np.ndarray]:
    """(resamples,) per metric: the mean over resampled runs of each resample's metrics."""
    if not runs:
        raise EvaluateError("no run to resample")
    shapes = {(r.episodes.shape, r.introduced) for r in runs}
    if len(shapes) != 1:
        raise EvaluateError("runs of one method must share their stages and tasks to be pooled")
    rng = np.random.default_rng(seed)
    per_run = [metric_arrays(resample_run(r, resamples, rng), r.introduced) for r in runs]
    if len(runs) == 1:
        return per_run[0]
    chosen = rng.integers(0, len(runs), size=(resamples, len(runs)))  # runs drawn per resample
    return {
        key: np.stack([m[key] for m in per_run], axis=1)[
            np.arange(resamples)[:, None], chosen
        ].mean(1)
        for key in METRIC_KEYS
    }


def percentile_interval(values: np.ndarray, level: float = LEVEL) -> Interval:
    if len(values) == 0 or np.all(np.isnan(values)):
        return Interval(float("nan"), float("nan"))
    tail = (1 - level) / 2
    low, high = np.quantile(values, [tail, 1 - tail])
    return Interval(float(low), float(high))


def metric_intervals(
    runs: Sequence[CellCounts], resamples: int = RESAMPLES, seed: int = SEED
) -> dict[str, Interval]:
    """The 95 % interval of each metric of one method's runs (one run: episodes only)."""
    draws = resample_metrics(runs, resamples, seed)
    return {key: percentile_interval(draws[key]) for key in METRIC_KEYS}


@dataclass(frozen=True)
class Difference:
    """Method a minus method b on one metric: the difference of the point estimates (means over
    runs) and its 95 % interval."""

    a: str
    b: str
    metric: str
    estimate: float
    interval: Interval

    @property
    def significant(self) -> bool:
        return self.interval.excludes_zero()


def point_estimates(runs: Sequence[CellCounts]) -> dict[str, float]:
    """Each metric averaged over the runs (of their measured R)."""
    values = [metric_arrays(r.rates, r.introduced) for r in runs]
    return {k: float(np.mean([v[k] for v in values])) for k in METRIC_KEYS}


def differences(
    methods: dict[str, Sequence[CellCounts]], resamples: int = RESAMPLES, seed: int = SEED
) -> list[Difference]:
    """Every pair of methods (in the given order) on every metric both have."""
    names = list(methods)
    draws = {
        name: resample_metrics(runs, resamples, seed + i) for i, (name, runs) in
        enumerate(methods.items())
    }
    points = {name: point_estimates(runs) for name, runs in methods.items()}
    result = []
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            for key in METRIC_KEYS:
                if np.isnan(points[a][key]) or np.isnan(points[b][key]):
                    continue
                interval = percentile_interval(draws[a][key] - draws[b][key])
                result.append(Difference(a, b, key, points[a][key] - points[b][key], interval))
    return result
