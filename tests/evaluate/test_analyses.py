"""The drift, shared-anchor and alpha analyses end to end: real demos recorded and annotated
into shards, a two-stage run whose "checkpoints" are experts that drift with the stage
(`tests.evaluate.helpers.DriftingExpert`), real lift rollouts from saved anchors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from evaluate.analyses import AnalysisSettings, analyse_run
from evaluate.drift import LEVELS, feature_drift
from evaluate.plots import plot_run
from evaluate.run_dir import load_run
from evaluate.samples import manifest_episodes, task_episodes
from evaluate.stage_eval import EvalSettings, evaluate_stage
from tests.evaluate.helpers import (
    CAMERAS,
    DRIFTING_EXPERT,
    IMAGE_SIZE,
    DriftingExpert,
    make_run,
    make_shards,
)


@pytest.fixture(scope="module")
def shards(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_shards(tmp_path_factory.mktemp("analyses"), ["lift", "stack"], demos=2)


def test_samples_come_from_the_manifest_with_segments(shards: Path) -> None:
    lift = [e for e in manifest_episodes(shards) if e.task == "lift"]
    episodes = task_episodes(shards, "lift", (lift[1].episode_id,), CAMERAS, 16, limit=1)
    (episode,) = episodes
    assert episode.episode_id == lift[1].episode_id and episode.task == "lift"
    assert episode.images["agentview"].shape == (episode.length, 16, 16, 3)
    assert episode.state.shape == (episode.length, 15)
    assert episode.boundary[0] == "start" and "gripper" in episode.boundary


def test_drift_anchor_and_alpha_analyses(shards: Path, tmp_path: Path) -> None:
    lift_ids = [e.episode_id for e in manifest_episodes(shards) if e.task == "lift"]
    run_dir = make_run(tmp_path / "run", [["lift"], ["stack"]], shards=shards,
                       heldout={"lift": lift_ids[1:]})
    # The reference stage's evaluation keeps its simulator states: the shared anchors.
    evaluate_stage(run_dir, 0, EvalSettings(episodes=2, save_states=True, loader=DRIFTING_EXPERT))
    settings = AnalysisSettings(anchors=2, anchor_steps=15, drift_stride=3, loader=DRIFTING_EXPERT)
    messages: list[str] = []
    results = analyse_run(load_run(run_dir), settings, progress=messages.append)

    drift = results["drift"]
    assert list(drift["tasks"]) == ["lift"]  # the only old task
    lift = drift["tasks"]["lift"]
    assert lift["source"] == "heldout" and lift["reference_stage"] == 0
    assert all(lift["mean"][level] > 0.01 for level in LEVELS)
    assert json.loads((run_dir / "analysis" / "drift.json").read_text()) == drift

    gaps = results["anchors"]["tasks"]["lift"]
    assert gaps["anchor_source"] == "saved" and gaps["anchors"] == 2
    curve = np.array(gaps["mean"])
    assert curve.shape == (15,) and curve[-1] > curve[0] and curve[-1] > 0.002  # metres

    alpha = results["alpha"]
    assert alpha["available"] and set(alpha["tasks"]) == {"lift", "stack"}
    assert alpha["tasks"]["stack"]["source"] == "train"  # no held-out stack demos
    # one held-out lift demo; the training demo makes up alpha_episodes = 2
    assert alpha["tasks"]["lift"]["source"] == "heldout (1) + train (1)"
    lift_alpha = alpha["tasks"]["lift"]
    assert lift_alpha["near_frames"] > 0 and lift_alpha["inside_frames"] > 0
    assert lift_alpha["relative_decrease"] == pytest.approx(
        (lift_alpha["inside"] - lift_alpha["near"]) / lift_alpha["inside"]
    )
    assert lift_alpha["relative_decrease"] != 0  # alpha does move with the gripper
    assert len(alpha["tasks"]["lift"]["profile"]) == 2 * alpha["window"] + 1

    # Sec. 4.5's form, each frame over its skill's mean: the drifting expert reports alpha only
    pooled = alpha["pooled"]
    assert set(pooled) == {"alpha"} and pooled["alpha"]["transitions"] > 0
    assert len(pooled["alpha"]["mean"]) == 2 * alpha["profile_window"] + 1
    assert "normalised" in lift_alpha and "alpha" in lift_alpha["normalised"]

    written = {p.name for p in plot_run(run_dir)}
    assert written == {"drift.png", "state_gap.png", "alpha.png", "alpha_boundary.png"}
    for name in written:
        assert (run_dir / "plots" / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert any(m.startswith("drift lift") for m in messages)


def test_a_checkpoint_has_no_drift_from_itself(shards: Path) -> None:
    episodes = task_episodes(shards, "lift", None, CAMERAS, IMAGE_SIZE, limit=1)
    same = feature_drift(DriftingExpert(1), DriftingExpert(1), episodes, "lift", 1, 1, stride=5)
    assert all(abs(v) < 1e-12 for v in same.mean.values())
