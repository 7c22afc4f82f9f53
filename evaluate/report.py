"""`sce-report`: runs side by side in the paper's table format, with 95 % intervals.

Runs are grouped by label: the folder name before its `-s<seed>` suffix (the DVC convention
`<label>-s<seed>` of params.yaml's `runs:`, so `sce-predicted-s0` and `sce-predicted-s1` are one
row and `sce-s0` another), else the method (config.yaml `method`, else stages.json "method",
else the folder name). A cell is the metric's mean over the row's runs (seeds) and its 95 %
bootstrap interval (`evaluate.intervals`: over the episodes of every cell of R, and over the
runs where there are several). Values are percentages with one decimal; a metric a run cannot
have (FWT, NBT, AUC of a single-stage multitask run) shows "–". A second table gives every pair
of rows' differences with their intervals (or, with a baseline, each row minus the baseline),
marking those whose interval excludes 0, and one sentence generated from these numbers says
what the table shows.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from contract.run_dir import METRICS
from evaluate.errors import EvaluateError
from evaluate.intervals import CellCounts, Difference, Interval, differences, metric_intervals
from evaluate.run_dir import load_run
from evaluate.store import read_json

COLUMNS = (("fwt", "FWT ↑"), ("nbt", "NBT ↓"), ("auc", "AUC ↑"), ("final_sr", "Final SR ↑"))
MISSING = "–"
PLOTS = Path("plots") / "R.png"


@dataclass(frozen=True)
class RunSummary:
    """One evaluated run: its method, seed, metrics (fractions or None) and the episode counts
    of every cell of R (None for a metrics.json without R)."""

    path: Path
    method: str
    seed: int | None
    metrics: dict[str, float | None]
    complete: bool
    counts: CellCounts | None = None
    tasks: tuple[str, ...] = ()


def _matrix(rows: list[list[float | None]]) -> np.ndarray:
    return np.array([[np.nan if v is None else v for v in row] for row in rows], dtype=float)


def counts_from_document(document: dict[str, Any]) -> CellCounts | None:
    """The episode counts of a metrics.json: stored per cell, or for files written before they
    were, R times the one `episodes` count of every cell (rates of n episodes are k/n)."""
    if "R" not in document or "introduced" not in document:
        return None
    introduced = tuple(int(s) for s in document["introduced"])
    if "successes" in document and "episode_counts" in document:
        return CellCounts(
            _matrix(document["successes"]), _matrix(document["episode_counts"]), introduced
        )
    rates = _matrix(document["R"])
    episodes = np.where(np.isnan(rates), np.nan, float(document["episodes"]))
    return CellCounts(np.round(rates * episodes), episodes, introduced)


def load_summary(run_dir: Path) -> RunSummary:
    """RUN_DIR/metrics.json (written by `sce-eval`) with the run's method and seed."""
    path = run_dir / METRICS
    if not path.exists():
        raise EvaluateError(f"{run_dir}: no {METRICS}; run `sce-eval {run_dir}` first")
    document = read_json(path)
    method = document.get("method")
    seed = document.get("seed")
    if (run_dir / "stages.json").exists():
        run = load_run(run_dir)
        method = run.method or method
        seed = run.seed if run.seed is not None else seed
    seed_value = int(seed) if seed is not None else None
    return RunSummary(
        path=run_dir,
        method=run_label(run_dir.name, seed_value, str(method) if method else None),
        seed=seed_value,
        metrics={key: document["metrics"].get(key) for key, _ in COLUMNS},
        complete=bool(document.get("complete", True)),
        counts=counts_from_document(document),
        tasks=tuple(str(t) for t in document.get("tasks", ())),
    )


def run_label(name: str, seed: int | None, method: str | None) -> str:
    """A run's row: `name` without its `-s<seed>` suffix, else the method, else `name`."""
    suffix = f"-s{seed}"
    if seed is not None and name.endswith(suffix) and len(name) > len(suffix):
        return name[: -len(suffix)]
    return method or name


def against(found: Sequence[Difference], baseline: str) -> list[Difference]:
    """The differences that involve `baseline`, each as other − baseline."""
    oriented = []
    for d in found:
        if d.b == baseline:
            oriented.append(d)
        elif d.a == baseline:
            # + 0.0: a zero difference reads "0.0", not "-0.0"
            flipped = Interval(-d.interval.high + 0.0, -d.interval.low + 0.0)
            oriented.append(Difference(d.b, d.a, d.metric, -d.estimate + 0.0, flipped))
    return oriented


def group_by_method(runs: Sequence[RunSummary]) -> dict[str, list[RunSummary]]:
    """Method -> its runs, methods in the order they first appear."""
    groups: dict[str, list[RunSummary]] = {}
    for run in runs:
        groups.setdefault(run.method, []).append(run)
    return groups


def percent(value: float) -> str:
    return f"{100 * value:.1f}"


def format_cell(values: Sequence[float | None], interval: Interval | None = None) -> str:
    """Percentages with one decimal: the mean over runs, then its interval: "83.4 [76.1, 90.0]"
    ("83.4" alone where the runs have no episode counts)."""
    present = [v for v in values if v is not None]
    if not present or len(present) != len(values):
        return MISSING
    mean = percent(float(np.mean(present)))
    if interval is None or np.isnan(interval.low):
        return mean
    return f"{mean} [{percent(interval.low)}, {percent(interval.high)}]"


@dataclass(frozen=True)
class MethodRow:
    """A method's runs, their mean metrics and intervals (None without episode counts)."""

    method: str
    runs: list[RunSummary]
    intervals: dict[str, Interval] | None

    def mean(self, key: str) -> float | None:
        values = [r.metrics[key] for r in self.runs]
        if any(v is None for v in values):
            return None
        return float(np.mean([v for v in values if v is not None]))


def method_rows(runs: Sequence[RunSummary]) -> list[MethodRow]:
    rows = []
    for method, members in group_by_method(runs).items():
        counts = [m.counts for m in members]
        poolable = all(c is not None for c in counts) and len(
            {(c.episodes.shape, c.introduced) for c in counts if c is not None}
        ) == 1
        intervals = metric_intervals([c for c in counts if c is not None]) if poolable else None
        rows.append(MethodRow(method, members, intervals))
    return rows


def _seeds_note(row: MethodRow) -> str:
    seeds = [str(m.seed) for m in row.runs if m.seed is not None]
    seed_text = f" (seeds {', '.join(seeds)})" if seeds else ""
    episodes = sorted(
        {int(n) for m in row.runs if m.counts is not None for n in
         m.counts.episodes[~np.isnan(m.counts.episodes)]}
    )
    episode_text = f", {'/'.join(map(str, episodes))} episodes per cell" if episodes else ""
    return f"{row.method}: {len(row.runs)} run(s){seed_text}{episode_text}"


def format_differences(found: Sequence[Difference]) -> str:
    """a − b per metric, with its interval; * where the interval excludes 0."""
    pairs: dict[tuple[str, str], dict[str, Difference]] = {}
    for d in found:
        pairs.setdefault((d.a, d.b), {})[d.metric] = d
    header = "| Difference | " + " | ".join(title for _, title in COLUMNS) + " |"
    lines = [header, "| --- | " + " | ".join("---:" for _ in COLUMNS) + " |"]
    for (a, b), by_metric in pairs.items():
        cells = []
        for key, _ in COLUMNS:
            cell = by_metric.get(key)
            if cell is None:
                cells.append(MISSING)
                continue
            mark = " *" if cell.significant else ""
            low, high = percent(cell.interval.low), percent(cell.interval.high)
            cells.append(f"{percent(cell.estimate)} [{low}, {high}]{mark}")
        lines.append(f"| {a} − {b} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def summary_sentence(rows: Sequence[MethodRow], found: Sequence[Difference]) -> str:
    """One sentence from the numbers: who forgets most, who keeps, who ends highest, and
    whether each comparison's interval separates."""
    def diff(a: str, b: str, key: str) -> Difference | None:
        for d in found:
            if d.metric == key and {d.a, d.b} == {a, b}:
                return d
        return None

    def separated(a: str, b: str, key: str) -> bool:
        d = diff(a, b, key)
        return d is not None and d.significant

    streams = [r for r in rows if r.mean("nbt") is not None]
    parts = []
    if len(streams) >= 2:
        worst = max(streams, key=lambda r: r.mean("nbt") or 0.0)
        others = [r for r in streams if r is not worst]
        kept = ", ".join(
            f"{r.method} {percent(r.mean('nbt') or 0.0)}"
            + (" (separated)" if separated(r.method, worst.method, "nbt") else " (not separated)")
            for r in others
        )
        parts.append(
            f"{worst.method} forgets most (NBT {percent(worst.mean('nbt') or 0.0)}; {kept})"
        )
    # Among continual methods when there are several: a single-stage run is the upper bound.
    finals = streams if len(streams) >= 2 else [r for r in rows if r.mean("final_sr") is not None]
    if len(finals) >= 2:
        ranked = sorted(finals, key=lambda r: r.mean("final_sr") or 0.0, reverse=True)
        best, second = ranked[0], ranked[1]
        gap = "separated from" if separated(best.method, second.method, "final_sr") else (
            "not separated from"
        )
        parts.append(
            f"{best.method} ends highest (Final SR {percent(best.mean('final_sr') or 0.0)}, "
            f"{gap} {second.method} at {percent(second.mean('final_sr') or 0.0)})"
        )
    weakest = weakest_own_stage([m for r in rows for m in r.runs])
    if not parts:
        return weakest + "\n" if weakest else ""
    text = "In these runs " + ", and ".join(parts) + " (95 % intervals)."
    return text + (" " + weakest if weakest else "") + "\n"


def weakest_own_stage(runs: Sequence[RunSummary]) -> str:
    """A sentence on the lowest diagonal cell of R over `runs` (a task right after the stage
    that brought it): forgetting can only be read for tasks that were learned, taken here as
    at least half of their episodes. "" without counts."""
    cells = []
    for run in runs:
        if run.counts is None or len(run.tasks) != len(run.counts.introduced):
            continue
        pairs = zip(run.tasks, run.counts.introduced, strict=True)
        for column, (task, stage) in enumerate(pairs):
            n = run.counts.episodes[stage, column]
            if not np.isnan(n):
                k = run.counts.successes[stage, column]
                cells.append((k / n, run, task, k, n))
    if len(cells) < 2:
        return ""
    rate, run, task, k, n = min(cells, key=lambda c: c[0])
    lowest = f"{run.method}'s {task}, {int(k)}/{int(n)}"
    if rate >= 0.5:
        return (
            f"Right after its own stage every task reached {percent(rate)} % or more "
            f"(lowest: {lowest})."
        )
    return (
        "Not every task was learned before forgetting could be read: "
        f"{lowest} right after its own stage."
    )


def format_table(runs: Sequence[RunSummary], baseline: str | None = None) -> str:
    """The markdown tables: Method | FWT ↑ | NBT ↓ | AUC ↑ | Final SR ↑, one row per method with
    means and 95 % intervals; then the pairwise differences (with `baseline`, only each row
    minus the baseline row: the effect of what that row changes); then one sentence."""
    header = "| Method | " + " | ".join(title for _, title in COLUMNS) + " |"
    rule = "| --- | " + " | ".join("---:" for _ in COLUMNS) + " |"
    lines = [header, rule]
    rows = method_rows(runs)
    for row in rows:
        cells = [
            format_cell(
                [m.metrics[key] for m in row.runs],
                row.intervals[key] if row.intervals else None,
            )
            for key, _ in COLUMNS
        ]
        lines.append(f"| {row.method} | " + " | ".join(cells) + " |")
    notes = "; ".join(_seeds_note(row) for row in rows)
    text = "\n".join(lines) + "\n\n"
    text += f"Mean over runs [95 % bootstrap interval over episodes and runs]. {notes}.\n"
    counted = {
        row.method: [m.counts for m in row.runs if m.counts is not None]
        for row in rows
        if row.intervals is not None
    }
    every = differences(counted) if len(counted) >= 2 else []  # type: ignore[arg-type]
    found = every
    if baseline is not None:
        if baseline not in {row.method for row in rows}:
            names = ", ".join(row.method for row in rows)
            raise EvaluateError(f"baseline {baseline!r} is none of the rows ({names})")
        found = against(every, baseline)
    if found:
        text += "\n" + format_differences(found)
        text += "\n* the 95 % interval of the difference excludes 0.\n"
    sentence = summary_sentence(rows, every)
    if sentence:
        text += "\n" + sentence
    heatmaps = [str(r.path / PLOTS) for r in runs if (r.path / PLOTS).exists()]
    if heatmaps:
        text += "\nR heatmaps: " + ", ".join(heatmaps) + "\n"
    incomplete = [str(r.path) for r in runs if not r.complete]
    if incomplete:
        text += "Still training (metrics of the stages so far): " + ", ".join(incomplete) + "\n"
    return text


def report(run_dirs: Sequence[Path], baseline: str | None = None) -> str:
    """The comparison table of `run_dirs` (differences against `baseline` alone if given)."""
    if not run_dirs:
        raise EvaluateError("no run directory given")
    return format_table([load_summary(path) for path in run_dirs], baseline)
