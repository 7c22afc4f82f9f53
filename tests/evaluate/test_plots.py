"""Plots are written as PNGs from the stored documents."""

from __future__ import annotations

import json
from pathlib import Path

from evaluate.plots import plot_alpha, plot_drift, plot_run, plot_state_gaps, task_label

PNG = b"\x89PNG\r\n\x1a\n"
METRICS = {
    "tasks": ["lift", "stack", "door"],
    "introduced": [0, 1, 2],
    "R": [[0.9, None, None], [0.5, 0.8, None], [0.2, 0.6, 1.0]],
    "metrics": {"fwt": 0.9, "nbt": 0.3, "auc": 0.7, "final_sr": 0.6},
}


def test_plot_run_writes_the_heatmap_and_task_curves(tmp_path: Path) -> None:
    (tmp_path / "metrics.json").write_text(json.dumps(METRICS))
    written = plot_run(tmp_path)
    assert [p.name for p in written] == ["R.png", "task_success.png"]
    for path in written:
        assert path.read_bytes()[:8] == PNG and path.parent == tmp_path / "plots"


def test_analysis_plots(tmp_path: Path) -> None:
    drift = {"tasks": {t: {"mean": {"z": 0.1, "action_immediate": 0.3, "action_horizon": 0.4},
                           "std": {"z": 0.01, "action_immediate": 0.02, "action_horizon": 0.03}}
                       for t in ("lift", "stack")}}
    anchors = {"tasks": {"lift": {"mean": [0.0, 0.01, 0.03], "std": [0.0, 0.005, 0.01],
                                  "anchors": 4},
                         "stack": {"mean": [], "std": [], "anchors": 0}}}
    alpha = {"window": 2, "tasks": {"lift": {"profile": [0.8, None, 0.6, 0.7, 0.8],
                                             "relative_decrease": 0.15}}}
    for path in (plot_drift(drift, tmp_path / "d.png"),
                 plot_state_gaps(anchors, tmp_path / "g.png"),
                 plot_alpha(alpha, tmp_path / "a.png")):
        assert path.read_bytes()[:8] == PNG


def test_task_labels_are_short_and_keep_libero_names_apart() -> None:
    assert task_label("lift") == "lift"
    labels = [
        task_label("libero-goal.put-the-wine-bottle-on-top-of-the-cabinet"),
        task_label("libero-goal.put-the-wine-bottle-on-the-rack"),
    ]
    assert labels == ["put-the-win…-the-cabinet", "put-the-win…-on-the-rack"]
    assert all(len(label) <= 24 for label in labels)
