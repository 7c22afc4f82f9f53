"""Shared fixtures of the trainer tests: real recorded demos, annotated by sce-annotate.

Recording is the slow part (~20 s), so the demos and shards are made once per session, at 32 px
with a tiny model config; every test copies what it changes.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from train.config import DataConfig, ModelConfig, OptimConfig, TrainConfig, dump_config

TASKS = ("lift", "stack", "pick-place-can")
DEMOS = 3
REPO = Path(__file__).resolve().parents[2]


def record_and_annotate(root: Path, tasks: tuple[str, ...], demos: int, out: Path) -> Path:
    from annotate.config import AnnotateConfig
    from annotate.pipeline import annotate
    from sim.recording import RecordConfig, record_demos

    folder = root / "demos"
    record_demos(
        RecordConfig(tasks=tasks, demos_per_task=demos, fmt="hdf5", out=folder, image_size=32)
    )
    annotate(folder, out, AnnotateConfig(), progress=False)
    return out


@pytest.fixture(scope="session")
def demo_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("train-demos")


@pytest.fixture(scope="session")
def shards(demo_root: Path) -> Path:
    """Shards of three tasks (three demos each) written by sce-annotate."""
    return record_and_annotate(demo_root, TASKS, DEMOS, demo_root / "shards")


@pytest.fixture
def shards_copy(shards: Path, tmp_path: Path) -> Path:
    target = tmp_path / "shards"
    shutil.copytree(shards, target)
    return target


def tiny_config(method: str = "sce", steps: int = 6, **optim: object) -> TrainConfig:
    """A model small enough that a whole 3-stage run takes seconds on the CPU."""
    return TrainConfig(
        method=method,  # type: ignore[arg-type]
        seed=0,
        threads=1,
        data=DataConfig(chunk=4, replay_per_task=1, heldout_per_task=1, augment_shift=2),
        model=ModelConfig(
            hidden=32, layers=2, heads=2, vision_channels=8, adapter_dim=8, transition_experts=2,
            flow_steps=3,
        ),
        optim=OptimConfig(
            steps_per_stage=steps, batch_size=8, warmup_steps=2, checkpoint_every=3, log_every=2,
            **optim,  # type: ignore[arg-type]
        ),
    )


def stage_weights(run: Path, stage: int) -> dict[str, torch.Tensor]:
    data = torch.load(run / "checkpoints" / f"stage_{stage:02d}.pt", weights_only=True)
    return data["model"]


def tiny_cli_args(shards: Path, tmp_path: Path, steps: int) -> list[object]:
    """`sce-train` flags for a tiny `sce` run (its config written into tmp_path)."""
    config = tmp_path / "tiny.yaml"
    config.write_text(dump_config(tiny_config("sce", steps=steps)))
    return ["--shards", shards, "--config", config, "--quiet"]


def run_kill_driver(
    *args: object, env: dict[str, str] | None = None
) -> subprocess.CompletedProcess[str]:
    """`sce-train` in a subprocess through tests/train/kill_driver.py (SCE_TEST_KILL in env)."""
    return subprocess.run(
        [sys.executable, "-m", "tests.train.kill_driver", *map(str, args)],
        cwd=REPO, capture_output=True, text=True, env={**os.environ, **(env or {})}, timeout=600,
    )
