"""Helpers of the evaluation tests: run directories, policy loaders, a shards folder.

The loaders are `module:callable`s the evaluation imports by name, in worker processes and in
`sce-eval` subprocesses too, so they live in an importable module rather than in a test file.

- `small_expert`: the scripted expert at 32 px with one camera (cheap to render).
- `drifting_expert`: the expert whose actions and features change with the stage: stage s adds
  a fixed action bias of s * 0.3 on x and turns its features by a stage-dependent projection, so
  the drift and state-gap analyses have a known direction (more drift for later stages, none
  between a stage and itself). Its alpha (two "layers") drops while the gripper moves.
- `kill_after_episodes`: SIGKILL an `sce-eval` subprocess partway through a stage.
"""

from __future__ import annotations

import json
import signal
import subprocess
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from typer.testing import CliRunner

from evaluate.expert_policy import ExpertPolicy
from sim.observation import Observation

IMAGE_SIZE = 32
CAMERAS = ("agentview",)


def small_expert(run_dir: Path, stage: int, device: str = "cpu") -> ExpertPolicy:
    return ExpertPolicy(cameras=CAMERAS, image_size=IMAGE_SIZE)


class DriftingExpert(ExpertPolicy):
    """See the module docstring."""

    def __init__(self, stage: int) -> None:
        super().__init__(cameras=CAMERAS, image_size=IMAGE_SIZE)
        self.stage = stage
        base = np.random.default_rng(0).standard_normal((63, 48))
        turn = np.random.default_rng(1).standard_normal((63, 48))
        self.projection = base + 0.5 * stage * turn  # (D_in, D)
        self.previous_gripper: float | None = None

    def act(self, observation: Observation, task: str, instruction: str) -> np.ndarray:
        chunk = super().act(observation, task, instruction)
        chunk[:, 0] += 0.3 * self.stage
        return chunk

    def features(
        self,
        images: dict[str, np.ndarray],
        state: np.ndarray,
        task: str,
        instruction: str,
        noise_seed: int = 0,
    ) -> dict[str, np.ndarray]:
        pixels = images[CAMERAS[0]][::4, ::4].astype(np.float64).reshape(-1)[:48] / 255.0
        inputs = np.concatenate([pixels, np.asarray(state, np.float64)[:15]])  # (63,)
        z = inputs @ self.projection
        gripper = float(state[7])
        moving = 0.0 if self.previous_gripper is None else abs(gripper - self.previous_gripper)
        self.previous_gripper = gripper
        alpha = np.clip(np.array([0.9, 0.8]) - 5.0 * moving, 0.05, 1.0)
        return {"z": z, "action_immediate": z[:16] * 2, "action_horizon": z[16:], "alpha": alpha}


def drifting_expert(run_dir: Path, stage: int, device: str = "cpu") -> DriftingExpert:
    return DriftingExpert(stage)


SMALL_EXPERT = "tests.evaluate.helpers:small_expert"
DRIFTING_EXPERT = "tests.evaluate.helpers:drifting_expert"


def make_run(
    root: Path,
    stages: Sequence[Sequence[str]],
    *,
    method: str | None = None,
    seed: int | None = None,
    shards: Path | None = None,
    heldout: dict[str, list[str]] | None = None,
    checkpoints: int | None = None,
) -> Path:
    """A run directory with stages.json and `checkpoints` (default: all) stage checkpoints.

    The checkpoints are empty marker files: the loaders above do not read them.
    """
    root.mkdir(parents=True, exist_ok=True)
    document: dict[str, Any] = {
        "stages": [{"index": i, "tasks": list(tasks)} for i, tasks in enumerate(stages)],
        "shards": str(shards) if shards else "",
        "heldout": heldout or {},
    }
    if method is not None:
        document["method"] = method
    if seed is not None:
        document["seed"] = seed
    (root / "stages.json").write_text(json.dumps(document, indent=1), encoding="utf-8")
    (root / "checkpoints").mkdir(exist_ok=True)
    for stage in range(len(stages) if checkpoints is None else checkpoints):
        (root / "checkpoints" / f"stage_{stage:02d}.pt").write_bytes(b"")
    return root


def make_shards(root: Path, tasks: Sequence[str], demos: int) -> Path:
    """Record `demos` expert demos of each task (32 px, one camera) and annotate them."""
    from annotate.cli import app
    from sim.recording import RecordConfig, record_demos

    demos_dir = root / "demos"
    record_demos(RecordConfig(tasks=tuple(tasks), demos_per_task=demos, fmt="hdf5",
                              out=demos_dir, cameras=CAMERAS, image_size=IMAGE_SIZE))
    shards = root / "shards"
    result = CliRunner().invoke(app, ["run", str(demos_dir), "--out", str(shards)])
    assert result.exit_code == 0, result.output
    return shards


def kill_after_episodes(
    process: subprocess.Popen[bytes], stored: Callable[[], Path | None], episodes: int = 2
) -> Path:
    """SIGKILL an `sce-eval` process once the JSON-lines file `stored()` finds (None while
    there is none) holds `episodes` finished episodes; returns that file."""
    deadline = time.monotonic() + 90
    found: Path | None = None
    try:
        while time.monotonic() < deadline and process.poll() is None:
            found = stored()
            if found is not None and found.exists() and len(
                found.read_text().splitlines()
            ) >= episodes:
                break
            time.sleep(0.05)
        assert process.poll() is None, "evaluation finished before it could be killed"
        process.send_signal(signal.SIGKILL)
    finally:
        process.wait(timeout=30)
    assert found is not None
    return found
