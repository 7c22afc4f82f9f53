"""`--state robot+objects` from recording to evaluation: the object poses a demo observed are
what the shards store, what the policy is trained on, and what its evaluation environment feeds
it again."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from annotate.config import AnnotateConfig, PipelineConfig
from annotate.errors import AnnotateError
from annotate.pipeline import annotate
from evaluate.stage_eval import EvalSettings, evaluate_stage
from sim import OBJECT_STATE_NAMES, STATE_NAMES
from sim.cli import app
from sim.env import make_env
from sim.errors import SimError
from sim.observation import state_mode_of
from sim.recording import RecordConfig, record_demos
from tests.train.conftest import tiny_config
from train.inference import load_policy
from train.trainer import TrainRequest, train

OBJECTS = AnnotateConfig(pipeline=PipelineConfig(state="robot+objects"))


def _record(out: Path, state: str, tasks: tuple[str, ...] = ("lift", "stack")) -> Path:
    record_demos(
        RecordConfig(
            tasks=tasks, demos_per_task=2, fmt="hdf5", out=out, image_size=32,
            cameras=("agentview",), state=state,
        )
    )
    return out


@pytest.fixture(scope="module")
def demos(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _record(tmp_path_factory.mktemp("objects") / "demos", "robot+objects")


@pytest.fixture(scope="module")
def shards(demos: Path) -> Path:
    out = demos.parent / "shards"
    annotate(demos, out, OBJECTS, progress=False)
    return out


def test_the_environment_observes_the_poses_the_experts_read() -> None:
    with make_env("stack", (), 32, state="robot+objects") as env:
        obs = env.step(np.zeros(7))[0]
        assert obs.state.shape == (len(STATE_NAMES) + len(OBJECT_STATE_NAMES),)
        objects = obs.state[len(STATE_NAMES) :]
        np.testing.assert_allclose(objects[0:3], env.object_pos("cubeA"), atol=1e-6)
        np.testing.assert_allclose(objects[3:7], env.object_quat("cubeA"), atol=1e-6)
        np.testing.assert_allclose(objects[7:10], env.object_pos("cubeA") - obs.eef_pos, atol=1e-6)
        np.testing.assert_allclose(objects[10:13], env.object_pos("cubeB"), atol=1e-6)
        np.testing.assert_allclose(objects[17:20], env.object_pos("cubeB") - obs.eef_pos, atol=1e-6)
    with make_env("lift", (), 32, state="robot+objects") as env:
        objects = env.reset(3).state[len(STATE_NAMES) :]
        np.testing.assert_allclose(objects[0:3], env.object_pos("cube"), atol=1e-6)
        assert not objects[10:].any()  # lift has one object: the second slot stays empty
    with make_env("lift", (), 32) as env:
        assert env.reset(3).state.shape == (len(STATE_NAMES),)
    with pytest.raises(SimError, match="unknown state mode 'objects'"):
        make_env("lift", (), 32, state="objects")


def test_the_recording_keeps_the_object_state_as_obs_object(demos: Path) -> None:
    path = demos / "stack" / "stack_000.hdf5"
    with h5py.File(path, "r") as file:
        obs = file["data/demo_0/obs"]
        objects = obs["object"][()]
        assert json.loads(obs["object"].attrs["names"]) == list(OBJECT_STATE_NAMES)
        assert objects.shape == (obs["ee_pos"].shape[0], len(OBJECT_STATE_NAMES))
        # The cube is lifted onto the other one: its height rises during the demo.
        assert objects[-1, 2] - objects[0, 2] > 0.03
    with pytest.raises(SimError, match="hdf5 only"):
        RecordConfig(
            tasks=("lift",), demos_per_task=1, fmt="mcap", out=demos, state="robot+objects"
        )


def test_shards_store_the_recorded_object_state_after_the_robot_state(
    demos: Path, shards: Path
) -> None:
    manifest = json.loads((shards / "manifest.json").read_text())
    assert tuple(manifest["layout"]["state_names"]) == STATE_NAMES + OBJECT_STATE_NAMES
    table = pq.read_table(sorted((shards / "data" / "task=stack").glob("*.parquet"))[0])
    first = table.filter(pc.equal(table["frame_index"], 0)).to_pylist()
    stored = [np.asarray(row["observation.state"][len(STATE_NAMES) :]) for row in first]
    for name in ("stack_000", "stack_001"):
        with h5py.File(demos / "stack" / f"{name}.hdf5", "r") as file:
            recorded = file["data/demo_0/obs/object"][0]
        assert any(np.allclose(s, recorded, atol=1e-6) for s in stored), name


def test_robot_state_shards_ignore_the_object_state(demos: Path, tmp_path: Path) -> None:
    annotate(demos, tmp_path / "shards", AnnotateConfig(), progress=False)
    manifest = json.loads((tmp_path / "shards" / "manifest.json").read_text())
    assert tuple(manifest["layout"]["state_names"]) == STATE_NAMES


def test_demos_without_the_object_state_are_refused_in_one_line(tmp_path: Path) -> None:
    demos = _record(tmp_path / "demos", "robot", tasks=("lift",))
    with pytest.raises(AnnotateError, match=r"lift_000\.hdf5.*no object observation") as info:
        annotate(demos, tmp_path / "shards", OBJECTS, progress=False)
    assert "\n" not in str(info.value)
    manifest = tmp_path / "shards" / "manifest.json"
    assert not manifest.exists() or not json.loads(manifest.read_text())["episodes"]


def test_a_policy_trained_on_the_object_state_is_evaluated_with_it(
    shards: Path, tmp_path: Path
) -> None:
    run = tmp_path / "run"
    train(TrainRequest(shards=shards, out=run, config=tiny_config("er", steps=3), progress=False))
    policy = load_policy(run, stage=1)
    assert policy.state_names == STATE_NAMES + OBJECT_STATE_NAMES
    assert policy.policy.spec.state_dim == len(STATE_NAMES) + len(OBJECT_STATE_NAMES)
    # The evaluator builds environments that observe the objects: with the robot state alone
    # the policy's first layer would refuse the 15-wide input.
    result = evaluate_stage(run, 1, EvalSettings(episodes=1), policy=policy)
    assert {t.task for t in result.tasks} == {"lift", "stack"}
    assert all(t.mean_steps > 0 for t in result.tasks)


def test_the_state_mode_of_a_policy_follows_its_state_names() -> None:
    assert state_mode_of(()) == "robot"  # checkpoints older than the names
    assert state_mode_of(STATE_NAMES) == "robot"
    assert state_mode_of(STATE_NAMES + OBJECT_STATE_NAMES) == "robot+objects"
    with pytest.raises(ValueError, match="does not observe"):
        state_mode_of(STATE_NAMES + ("object.0", "object.1"))


def test_the_cli_records_the_object_state(tmp_path: Path) -> None:
    result = CliRunner().invoke(
        app,
        ["record", "--tasks", "lift", "--demos-per-task", "1", "--image-size", "32",
         "--cameras", "", "--state", "robot+objects", "--out", str(tmp_path)],
    )
    assert result.exit_code == 0, result.output
    with h5py.File(tmp_path / "lift" / "lift_000.hdf5", "r") as file:
        assert file["data/demo_0/obs/object"].shape[1] == len(OBJECT_STATE_NAMES)
    bad = CliRunner().invoke(app, ["record", "--state", "robot+objects", "--format", "mcap",
                                   "--out", str(tmp_path / "x")])
    assert bad.exit_code == 1 and bad.output.count("\n") == 1


def test_sce_annotate_takes_the_state_mode(demos: Path, tmp_path: Path) -> None:
    from annotate.cli import app as annotate_app

    runner = CliRunner()
    help_text = runner.invoke(annotate_app, ["run", "--help"], terminal_width=200).output
    assert "--state" in help_text and "robot+objects" in help_text
    out = tmp_path / "shards"
    result = runner.invoke(
        annotate_app, ["run", str(demos), "--out", str(out), "--state", "robot+objects", "--quiet"]
    )
    assert result.exit_code == 0, result.output
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["layout"]["state_names"][-len(OBJECT_STATE_NAMES) :] == list(
        OBJECT_STATE_NAMES
    )
    bad = runner.invoke(
        annotate_app, ["run", str(demos), "--out", str(tmp_path / "x"), "--state", "objects"]
    )
    assert bad.exit_code != 0 and "state must be one of robot, robot+objects" in bad.output
