"""PNG plots of a run: the R heatmap, each task's success over stages, drift bars, state-gap
curves and alpha around transitions.

Figures are built with `matplotlib.figure.Figure` and saved through the Agg canvas directly,
never through pyplot, so no global figure state or display backend is involved.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from contract.run_dir import METRICS
from evaluate.drift import LEVEL_NAMES, LEVELS
from evaluate.store import read_json

DPI = 120
LABEL_WIDTH = 24  # characters of a task name on an axis; LIBERO's run to 60


def task_label(task: str, width: int = LABEL_WIDTH) -> str:
    """A task id short enough for an axis: without its suite prefix, and over `width` its
    start and end around an ellipsis (LIBERO's names share long beginnings)."""
    name = task.rpartition(".")[2]
    if len(name) <= width:
        return name
    head = (width - 1) // 2
    return name[:head] + "…" + name[len(name) - (width - 1 - head) :]


def _save(figure: Figure, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.tight_layout()
    figure.savefig(path, dpi=DPI, format="png")
    return path


def _matrix(values: Sequence[Sequence[float | None]]) -> np.ndarray:
    return np.array([[np.nan if v is None else v for v in row] for row in values], dtype=float)


def plot_success_matrix(
    matrix: Sequence[Sequence[float | None]], tasks: Sequence[str], path: Path
) -> Path:
    """Heatmap of R[t, k] in percent; cells before a task's introduction stay blank."""
    values = _matrix(matrix) * 100
    longest = max((len(task_label(t)) for t in tasks), default=0)
    # Rotated labels reach left and down by about their length.
    extra = 0.06 * longest
    figure = Figure(figsize=(1.2 + 0.9 * len(tasks) + extra, 1.0 + 0.6 * len(values) + extra))
    axes = figure.add_subplot()
    image = axes.imshow(np.ma.masked_invalid(values), vmin=0, vmax=100, cmap="viridis")
    for (row, column), value in np.ndenumerate(values):
        if not np.isnan(value):
            colour = "white" if value < 60 else "black"
            axes.text(column, row, f"{value:.0f}", ha="center", va="center", color=colour)
    axes.set_xticks(range(len(tasks)), [task_label(t) for t in tasks], rotation=30, ha="right")
    axes.set_yticks(range(len(values)), [f"stage {t}" for t in range(len(values))])
    axes.set_xlabel("evaluated task")
    axes.set_title("success rate R[t, k] (%)")
    figure.colorbar(image, ax=axes, fraction=0.046)
    return _save(figure, path)


def plot_task_success(
    matrix: Sequence[Sequence[float | None]],
    tasks: Sequence[str],
    introduced: Sequence[int],
    path: Path,
) -> Path:
    """Each task's success rate over the stages after its introduction."""
    values = _matrix(matrix) * 100
    figure = Figure(figsize=(6, 3.5))
    axes = figure.add_subplot()
    for column, task in enumerate(tasks):
        stages = np.arange(introduced[column], len(values))
        axes.plot(stages, values[stages, column], marker="o", label=task_label(task))
    axes.set_xticks(range(len(values)))
    axes.set_xlabel("after training stage")
    axes.set_ylabel("success rate (%)")
    axes.set_ylim(-5, 105)
    axes.legend(fontsize="small")
    axes.set_title("success of each task over the stream")
    return _save(figure, path)


def plot_drift(drift: dict[str, Any], path: Path) -> Path:
    """Grouped bars: cosine distance per old task at the three feature levels."""
    tasks = list(drift["tasks"])
    figure = Figure(figsize=(1.5 + 1.3 * max(1, len(tasks)), 3.5))
    axes = figure.add_subplot()
    width = 0.8 / len(LEVELS)
    for i, level in enumerate(LEVELS):
        means = [drift["tasks"][t]["mean"][level] for t in tasks]
        stds = [drift["tasks"][t]["std"][level] for t in tasks]
        axes.bar(np.arange(len(tasks)) + i * width, means, width, yerr=stds,
                 label=LEVEL_NAMES[level], capsize=2)
    axes.set_xticks(
        np.arange(len(tasks)) + width * (len(LEVELS) - 1) / 2, [task_label(t) for t in tasks]
    )
    axes.set_ylabel("cosine distance")
    axes.set_title("old-task feature drift (reference vs final checkpoint)")
    axes.legend(fontsize="small")
    return _save(figure, path)


def plot_state_gaps(anchors: dict[str, Any], path: Path) -> Path:
    """Mean (± std over anchors) simulator-state gap per closed-loop step, per old task."""
    figure = Figure(figsize=(6, 3.5))
    axes = figure.add_subplot()
    for task, result in anchors["tasks"].items():
        mean = np.asarray(result["mean"], dtype=float)
        if mean.size == 0:
            continue
        std = np.asarray(result["std"], dtype=float)
        steps = np.arange(1, mean.size + 1)
        axes.plot(steps, mean, label=f"{task_label(task)} ({result['anchors']} anchors)")
        axes.fill_between(steps, mean - std, mean + std, alpha=0.2)
    axes.set_xlabel("closed-loop step from the anchor")
    axes.set_ylabel("state gap (m)")
    axes.set_title("shared-anchor rollouts: final vs reference checkpoint")
    if anchors["tasks"]:
        axes.legend(fontsize="small")
    return _save(figure, path)


def plot_alpha(alpha: dict[str, Any], path: Path) -> Path:
    """Left: alpha at offsets from skill transitions; right: relative decrease per task."""
    figure = Figure(figsize=(9, 3.5))
    left, right = figure.subplots(1, 2)
    window = int(alpha["window"])
    offsets = np.arange(-window, window + 1)
    tasks = list(alpha["tasks"])
    for task in tasks:
        profile = [np.nan if v is None else v for v in alpha["tasks"][task]["profile"]]
        left.plot(offsets, profile, marker=".", label=task_label(task))
    left.axvline(0, color="grey", linewidth=0.8)
    left.set_xlabel("frames from a skill transition")
    left.set_ylabel("alpha (mean over layers)")
    left.set_title("alpha around transitions")
    left.legend(fontsize="small")
    decreases = [100 * alpha["tasks"][t]["relative_decrease"] for t in tasks]
    right.bar(range(len(tasks)), decreases)
    right.set_xticks(range(len(tasks)), [task_label(t) for t in tasks], rotation=30, ha="right")
    right.set_ylabel("relative decrease near transitions (%)")
    right.set_title(f"within ±{window} frames vs inside segments")
    return _save(figure, path)


def plot_boundary_profiles(alpha: dict[str, Any], path: Path) -> Path:
    """Sec. 4.5's form: alpha (left) and the transition branch's share (right) around skill
    transitions, each frame over its own skill's mean; every task's transitions pooled, with
    the 95 % bootstrap band over transitions."""
    pooled = alpha.get("pooled", {})
    names = [n for n in ("alpha", "share") if n in pooled]
    figure = Figure(figsize=(4.5 * max(1, len(names)), 3.5))
    panels = figure.subplots(1, max(1, len(names)), squeeze=False)[0]
    titles = {"alpha": "alpha", "share": "transition branch share"}
    for axes, name in zip(panels, names, strict=False):
        profile = pooled[name]
        window = int(profile["window"])
        offsets = np.arange(-window, window + 1)

        def values(key: str, data: dict[str, Any] = profile) -> np.ndarray:
            return np.array([np.nan if v is None else v for v in data[key]], dtype=float)

        axes.plot(offsets, values("mean"), marker=".", label="all tasks")
        axes.fill_between(offsets, values("low"), values("high"), alpha=0.25)
        for task, result in alpha["tasks"].items():
            if name in result.get("normalised", {}):
                axes.plot(offsets, values("mean", result["normalised"][name]), linewidth=0.7,
                          alpha=0.6, label=task_label(task))
        axes.axvline(0, color="grey", linewidth=0.8)
        axes.axhline(1, color="grey", linewidth=0.5, linestyle=":")
        rise, (low, high) = profile["rise"], profile["rise_interval"]
        rise_text = "–" if rise is None else f"{rise:+.3f} [{low:+.3f}, {high:+.3f}]"
        axes.set_title(f"{titles[name]}: boundary rise {rise_text}", fontsize="small")
        axes.set_xlabel("frames from a skill transition")
        axes.set_ylabel("value / its skill's mean")
        axes.legend(fontsize="x-small")
    return _save(figure, path)


def plot_run(run_dir: Path) -> list[Path]:
    """Every plot the run's metrics.json and analysis/*.json allow, into RUN_DIR/plots/."""
    out = run_dir / "plots"
    written: list[Path] = []
    metrics_path = run_dir / METRICS
    if metrics_path.exists():
        metrics = read_json(metrics_path)
        written.append(plot_success_matrix(metrics["R"], metrics["tasks"], out / "R.png"))
        written.append(
            plot_task_success(
                metrics["R"], metrics["tasks"], metrics["introduced"], out / "task_success.png"
            )
        )
    analysis = run_dir / "analysis"
    if (analysis / "drift.json").exists():
        drift = read_json(analysis / "drift.json")
        if drift["tasks"]:
            written.append(plot_drift(drift, out / "drift.png"))
    if (analysis / "anchors.json").exists():
        written.append(plot_state_gaps(read_json(analysis / "anchors.json"), out / "state_gap.png"))
    if (analysis / "alpha.json").exists():
        alpha = read_json(analysis / "alpha.json")
        if alpha.get("available") and alpha["tasks"]:
            written.append(plot_alpha(alpha, out / "alpha.png"))
            if alpha.get("pooled"):
                written.append(plot_boundary_profiles(alpha, out / "alpha_boundary.png"))
    return written
