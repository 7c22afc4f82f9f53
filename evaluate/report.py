"""`sce-report`: runs side by side in the paper's table format.

Runs are grouped by method (config.yaml `method`, else stages.json "method", else the folder
name); a method with several runs (seeds) shows mean ± std (sample std, ddof = 1). Values are
percentages with one decimal; a metric a run cannot have (FWT, NBT, AUC of a single-stage
multitask run) shows "–".
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from evaluate.errors import EvaluateError
from evaluate.run_dir import METRICS, load_run
from evaluate.store import read_json

COLUMNS = (("fwt", "FWT ↑"), ("nbt", "NBT ↓"), ("auc", "AUC ↑"), ("final_sr", "Final SR ↑"))
MISSING = "–"


@dataclass(frozen=True)
class RunSummary:
    """One evaluated run: its method, seed and metrics (fractions or None)."""

    path: Path
    method: str
    seed: int | None
    metrics: dict[str, float | None]
    complete: bool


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
    return RunSummary(
        path=run_dir,
        method=str(method) if method else run_dir.name,
        seed=int(seed) if seed is not None else None,
        metrics={key: document["metrics"].get(key) for key, _ in COLUMNS},
        complete=bool(document.get("complete", True)),
    )


def group_by_method(runs: Sequence[RunSummary]) -> dict[str, list[RunSummary]]:
    """Method -> its runs, methods in the order they first appear."""
    groups: dict[str, list[RunSummary]] = {}
    for run in runs:
        groups.setdefault(run.method, []).append(run)
    return groups


def format_cell(values: Sequence[float | None]) -> str:
    """Percentages with one decimal: "83.4", or "83.4 ± 1.2" over several runs."""
    present = [v for v in values if v is not None]
    if not present or len(present) != len(values):
        return MISSING
    percent = 100 * np.asarray(present, dtype=float)
    if len(percent) == 1:
        return f"{percent[0]:.1f}"
    return f"{percent.mean():.1f} ± {percent.std(ddof=1):.1f}"


def format_table(runs: Sequence[RunSummary]) -> str:
    """The markdown table: Method | FWT ↑ | NBT ↓ | AUC ↑ | Final SR ↑, one row per method."""
    header = "| Method | " + " | ".join(title for _, title in COLUMNS) + " |"
    rule = "| --- | " + " | ".join("---:" for _ in COLUMNS) + " |"
    lines = [header, rule]
    groups = group_by_method(runs)
    for method, members in groups.items():
        cells = [format_cell([m.metrics[key] for m in members]) for key, _ in COLUMNS]
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    notes = []
    for method, members in groups.items():
        seeds = [str(m.seed) for m in members if m.seed is not None]
        seed_text = f" (seeds {', '.join(seeds)})" if seeds else ""
        notes.append(f"{method}: {len(members)} run(s){seed_text}")
    incomplete = [str(r.path) for r in runs if not r.complete]
    text = "\n".join(lines) + "\n\n" + "Mean ± std over runs. " + "; ".join(notes) + ".\n"
    if incomplete:
        text += "Still training (metrics of the stages so far): " + ", ".join(incomplete) + "\n"
    return text


def report(run_dirs: Sequence[Path]) -> str:
    """The comparison table of `run_dirs`."""
    if not run_dirs:
        raise EvaluateError("no run directory given")
    return format_table([load_summary(path) for path in run_dirs])
