"""The evaluator's API: a stage checkpoint acting on a live simulator observation."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import sim
from tests.train.conftest import tiny_config
from train.errors import TrainError
from train.inference import load_policy
from train.trainer import TrainRequest, train


@pytest.fixture(scope="module")
def run(shards: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("inference") / "run"
    train(TrainRequest(shards=shards, out=out, config=tiny_config("sce", steps=3), progress=False))
    return out


def test_act_returns_a_chunk_of_env_actions_on_a_live_observation(run: Path) -> None:
    policy = load_policy(run, stage=0)
    task = sim.get_task("lift")
    with sim.make_env(task, cameras=policy.cameras, image_size=policy.image_size, seed=0) as env:
        obs = env.reset(seed=5)
        policy.reset(1)
        a = policy.act(obs, task.id, task.instruction)
        policy.reset(1)
        b = policy.act(obs, task.id, task.instruction)
        assert a.shape == (policy.chunk, 7) and a.dtype == np.float32
        assert np.array_equal(a, b)  # the sampler's noise follows the episode seed
        obs, *_ = env.step(a[0])
        features = policy.features(obs.images, obs.state, task.id, task.instruction)
    hidden = policy.policy.spec.model.hidden
    assert features["z"].shape == (hidden,)
    assert features["action_immediate"].shape == (hidden,)
    assert features["action_horizon"].shape == (hidden,)
    assert features["alpha"].shape == (policy.policy.spec.model.layers,)
    assert np.isclose(features["skill_probs"].sum(), 1.0, atol=1e-5)


def test_last_stage_is_the_default_and_missing_ones_fail(run: Path, tmp_path: Path) -> None:
    assert load_policy(run).stage == 2
    with pytest.raises(TrainError, match="not found"):
        load_policy(run, stage=7)
    with pytest.raises(TrainError, match="no completed stage"):
        load_policy(tmp_path)


def test_checkpoints_load_with_weights_only(run: Path) -> None:
    import torch

    data = torch.load(run / "checkpoints" / "stage_01.pt", weights_only=True)
    assert data["format"] == "sce-train-checkpoint" and data["stage"] == 1
