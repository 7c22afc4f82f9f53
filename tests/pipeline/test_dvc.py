"""The DVC pipeline, run by real DVC on a tiny profile: outputs, metrics, caching, reruns."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent


def _dvc(cwd: Path, *args: str) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PATH": f"{BIN}:{os.environ['PATH']}", "DVC_NO_ANALYTICS": "1"}
    result = subprocess.run(
        [str(BIN / "dvc"), *args], cwd=cwd, capture_output=True, text=True, env=env, timeout=900
    )
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    return result


@pytest.fixture(scope="module")
def project(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A git + DVC project holding the repository's dvc.yaml and a tiny params.yaml."""
    root = tmp_path_factory.mktemp("dvc-project")
    shutil.copy(REPO / "dvc.yaml", root / "dvc.yaml")
    params = yaml.safe_load((REPO / "params.yaml").read_text())
    params["record"].update(tasks="lift,stack", demos_per_task=2, image_size=32)
    params["train"]["model"].update(hidden=16, layers=1, heads=2, vision_channels=4,
                                    adapter_dim=4, transition_experts=2)
    params["train"]["optim"].update(steps_per_stage=3, batch_size=8, warmup_steps=1)
    params["train"]["threads"] = 1
    params["evaluate"].update(episodes=1, final_episodes=1, workers=1)
    params["runs"] = {
        "er-s0": {"method": "er", "seed": 0, "options": ""},
        "sce-s0": {"method": "sce", "seed": 0, "options": "--set model.train_routing=schedule"},
    }
    (root / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    subprocess.run(["git", "init", "-q"], cwd=root, check=True)
    _dvc(root, "init", "-q")
    _dvc(root, "config", "core.analytics", "false")
    _dvc(root, "repro")
    return root


def test_repro_produces_every_stage_output_and_metrics(project: Path) -> None:
    for method in ("er", "sce"):
        run = project / "data" / "runs" / f"{method}-s0"
        assert sorted(p.name for p in (run / "checkpoints").iterdir()) == [
            "stage_00.pt", "stage_01.pt"]
        metrics = json.loads((run / "metrics.json").read_text())
        assert len(metrics["R"]) == 2
        assert set(metrics["intervals"]) == {"fwt", "nbt", "auc", "final_sr"}
        assert list((run / "plots").glob("*.png"))
    routing = yaml.safe_load((project / "data/runs/sce-s0/config.yaml").read_text())
    assert routing["model"]["train_routing"] == "schedule"  # the run's own `options`
    work = project / "data" / "work"
    assert not work.exists() or list(work.iterdir()) == []  # every work folder was moved out
    table = (project / "data" / "report" / "results.md").read_text()
    assert "FWT" in table and "| er" in table and "| sce" in table
    shown = _dvc(project, "metrics", "show", "--json").stdout
    assert "final_sr" in shown


def test_second_repro_does_nothing_and_a_parameter_reruns_only_its_stages(project: Path) -> None:
    again = _dvc(project, "repro")
    assert "Running stage" not in again.stdout
    status = _dvc(project, "status").stdout
    assert "up to date" in status
    params = yaml.safe_load((project / "params.yaml").read_text())
    params["evaluate"]["episodes"] = 2
    (project / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    changed = _dvc(project, "repro").stdout
    ran = {line.split("'")[1] for line in changed.splitlines() if line.startswith("Running stage")}
    assert ran == {"evaluate@er-s0", "evaluate@sce-s0", "report"}


@pytest.mark.parametrize(
    "profile", ["params.yaml", "params-full.yaml", "params-prefix.yaml", "params-libero.yaml"]
)
def test_every_profile_gives_every_parameter_the_pipeline_reads(
    profile: str, tmp_path: Path
) -> None:
    """`cp <profile> params.yaml && dvc repro` must resolve: DVC names a missing key."""
    shutil.copy(REPO / "dvc.yaml", tmp_path / "dvc.yaml")
    shutil.copy(REPO / profile, tmp_path / "params.yaml")
    _dvc(tmp_path, "init", "-q", "--no-scm")
    stages = _dvc(tmp_path, "stage", "list").stdout
    assert "record" in stages and "annotate" in stages and "report" in stages
