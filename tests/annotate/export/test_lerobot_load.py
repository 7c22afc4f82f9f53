"""The export loaded by LeRobot's own `LeRobotDataset` and read through a torch DataLoader.

Slow and optional: LeRobot 0.4.4 pins torch < 2.11, so it lives in its own virtualenv
(lerobot_venv.sh); SCE_LEROBOT_PYTHON names its python, or lerobot is importable here. The test
is skipped where neither holds.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from annotate.export import ExportConfig, export_lerobot
from tests.annotate.export.shard_fixtures import CAMERAS, FPS, TASKS, write_shards

LOADER = Path(__file__).with_name("lerobot_loader.py")


def lerobot_python() -> str | None:
    named = os.environ.get("SCE_LEROBOT_PYTHON")
    if named and Path(named).is_file():
        return named
    return sys.executable if importlib.util.find_spec("lerobot") else None


@pytest.mark.slow
@pytest.mark.parametrize(("prompt", "backend"), [
    ("instruction", "pyav"), ("skill", "pyav"), ("instruction", "torchcodec")])
def test_lerobot_dataset_loads_the_export_offline(tmp_path: Path, prompt: str,
                                                  backend: str) -> None:
    python = lerobot_python()
    if python is None:
        pytest.skip("LeRobot is not installed (it pins torch < 2.11): run "
                    "tests/annotate/export/lerobot_venv.sh and set SCE_LEROBOT_PYTHON")
    shards = write_shards(tmp_path / "shards", size=64)
    out = tmp_path / "lerobot"
    export_lerobot(shards.root, out, ExportConfig(prompt=prompt), progress=False)
    dump = tmp_path / "batch.npz"
    env = dict(os.environ, HF_HOME=str(tmp_path / "hf"), HF_HUB_OFFLINE="1",
               HF_DATASETS_OFFLINE="1")
    result = subprocess.run([python, str(LOADER), str(out), str(dump), backend], env=env,
                            capture_output=True, text=True, timeout=600, check=False)
    if result.returncode == 77:
        pytest.skip(f"{backend} is not installed beside LeRobot ({result.stderr.strip()})")
    assert result.returncode == 0, result.stderr[-3000:]
    got = np.load(dump)
    episodes = shards.episodes
    assert int(got["__len"]) == sum(len(e.timestamps) for e in episodes)
    assert int(got["__fps"]) == FPS
    np.testing.assert_array_equal(got["observation.state"],
                                  np.concatenate([e.state for e in episodes]))
    np.testing.assert_array_equal(got["action"], np.concatenate([e.action for e in episodes]))
    per_frame = [(sid, name, e.instruction) for e in episodes
                 for (start, end, _), (sid, name) in zip(e.segments, e.skills, strict=True)
                 for _ in range(start, end)]
    assert got["subtask_index"].tolist() == [sid for sid, _, _ in per_frame]
    assert got["subtask"].tolist() == [name for _, name, _ in per_frame]
    expected_task = [name if prompt == "skill" else text for _, name, text in per_frame]
    assert got["task"].tolist() == expected_task
    assert set(expected_task) >= (set(TASKS.values()) if prompt == "instruction" else set())
    for index, camera in enumerate(CAMERAS):
        original = np.concatenate([shards.frames[e.episode_id][index] for e in episodes])
        frames = got[f"observation.images.{camera}"]
        assert frames.shape == original.shape
        # LeRobot's pyav decoder against the shards' JPEG frames: the codec's loss only (a frame
        # off by one would be ~8/255; see test_lerobot.py for our reader's figures).
        assert np.abs(frames.astype(int) - original.astype(int)).mean() < 4.5
