"""`sce-train` end to end on real shards: every method, no future leak, resume, DDP, continue."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest
import torch
import yaml

from contract.run_dir import Plan, RunDir
from tests.train.conftest import (
    REPO,
    TASKS,
    run_kill_driver,
    stage_weights,
    tiny_cli_args,
    tiny_config,
)
from train import episodes as train_episodes
from train.config import METHODS, TrainConfig, dump_config
from train.errors import TrainError
from train.trainer import TrainRequest, train


def _run(shards: Path, out: Path, config: TrainConfig, **kwargs: object) -> RunDir:
    return train(TrainRequest(shards=shards, out=out, config=config, progress=False, **kwargs))


@pytest.mark.parametrize("method", METHODS)
def test_every_method_completes_and_writes_offline_metrics(
    method: str, shards: Path, tmp_path: Path
) -> None:
    run = _run(shards, tmp_path / method, tiny_config(method, steps=4))
    plan = Plan.load(run.plan)
    expected = 1 if method == "multitask" else len(TASKS)
    assert len(plan.stages) == expected
    assert run.completed_stages() == list(range(expected))
    last = json.loads(run.offline_metrics(expected - 1).read_text())
    assert sorted(last["tasks"]) == sorted(TASKS)  # every task seen so far
    for values in last["tasks"].values():
        assert values["action_mse"] > 0
        has_head = method.startswith("sce")
        assert (values["skill_accuracy"] is not None) == has_head
        assert (values["action_mse_true_skill"] is not None) == has_head
        if has_head:
            assert values["action_mse_true_skill"] > 0
    assert yaml.safe_load(run.config.read_text())["method"] == method
    assert not run.last.exists()  # the in-stage checkpoint is gone once a stage is complete
    assert list(run.tensorboard.iterdir())


def test_replay_and_heldout_follow_the_method(shards: Path, tmp_path: Path) -> None:
    er = Plan.load(_run(shards, tmp_path / "er", tiny_config("er", steps=2)).plan)
    seq = Plan.load(_run(shards, tmp_path / "seq", tiny_config("sequential", steps=2)).plan)
    assert [len(s.replay) for s in er.stages] == [0, 1, 2]  # 1 demo per earlier task
    assert all(not s.replay for s in seq.stages)
    for plan in (er, seq):
        for stage in plan.stages:
            for task in stage.tasks:
                assert not set(plan.heldout[task]) & set(stage.train)


def test_nothing_from_a_later_stage_is_read_before_its_stage(
    shards: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    reads: list[tuple[int, str]] = []  # (stages finished so far, task of the episode read)
    finished = [0]
    original = train_episodes.read_episodes

    def spy(index, refs, cameras):  # type: ignore[no-untyped-def]
        reads.extend((finished[0], r.task) for r in refs)
        return original(index, refs, cameras)

    monkeypatch.setattr("train.trainer.read_episodes", spy)

    def after(run: RunDir, stage: int) -> None:
        finished[0] = stage + 1

    run = _run(shards, tmp_path / "leak", tiny_config("sce", steps=2), after_stage=after)
    order = [s.tasks[0] for s in Plan.load(run.plan).stages]
    assert reads
    for done, task in reads:
        assert order.index(task) <= done, f"{task} read while only {done} stages were done"
    # and each stage did read its own task
    own = {(d, t) for d, t in reads if order.index(t) == d}
    assert own == set(enumerate(order))


def test_normalisation_uses_only_the_stage_data(shards: Path, tmp_path: Path) -> None:
    config = tiny_config("sequential", steps=2)
    config = replace(config, data=replace(config.data, normalizer="first"))
    run = _run(shards, tmp_path / "norm", config)  # fit once, on the first stage's episodes
    first = torch.load(run.stage_checkpoint(0), weights_only=True)["normalizer"]
    plan = Plan.load(run.plan)
    index = train_episodes.open_shards(shards)
    refs = [e for e in index.episodes if e.episode_id in plan.stages[0].train]
    episodes = train_episodes.read_episodes(index, refs, index.cameras)
    from contract.layout import bounded_state
    from train.normalize import Normalizer

    bounded = [bounded_state(name) for name in index.state_names]
    expected = Normalizer.from_episodes(episodes, bounded=bounded).to_json()
    assert first == expected


def test_resume_after_kill_matches_an_uninterrupted_run(shards: Path, tmp_path: Path) -> None:
    base = tiny_cli_args(shards, tmp_path, steps=8)
    whole = run_kill_driver(*base, "--out", tmp_path / "whole")
    assert whole.returncode == 0, whole.stderr
    # killed inside stage 1 after step 5 (checkpoints at 3 and 6: steps 4-5 are lost)
    killed = run_kill_driver(*base, "--out", tmp_path / "killed", env={"SCE_TEST_KILL": "1:5"})
    assert killed.returncode == -9
    assert RunDir(tmp_path / "killed").completed_stages() == [0]
    assert torch.load(tmp_path / "killed/checkpoints/last.pt", weights_only=True)["step"] == 3
    resumed = run_kill_driver(*base, "--out", tmp_path / "killed", "--resume")
    assert resumed.returncode == 0, resumed.stderr
    for stage in range(len(TASKS)):
        a, b = stage_weights(tmp_path / "whole", stage), stage_weights(tmp_path / "killed", stage)
        assert a.keys() == b.keys()
        for name in a:
            assert torch.equal(a[name], b[name]), (stage, name)


def test_two_process_ddp_matches_a_single_process(shards: Path, tmp_path: Path) -> None:
    config = tmp_path / "tiny.yaml"
    config.write_text(dump_config(tiny_config("sce", steps=4)))
    args = ["--shards", shards, "--config", config, "--quiet", "--stages"]
    stages = tmp_path / "stages.yaml"
    stages.write_text("[lift, stack]\n")
    single = run_kill_driver(*args, stages, "--out", tmp_path / "single")
    assert single.returncode == 0, single.stderr
    ddp = subprocess.run(
        [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc-per-node", "2",
         "-m", "tests.train.kill_driver", *map(str, args), stages, "--out", tmp_path / "ddp"],
        cwd=REPO, capture_output=True, text=True, timeout=600,
    )
    assert ddp.returncode == 0, ddp.stderr[-3000:]
    for stage in (0, 1):
        a, b = stage_weights(tmp_path / "single", stage), stage_weights(tmp_path / "ddp", stage)
        for name in a:
            x, y = _without_gauge(name, a[name]), _without_gauge(name, b[name])
            torch.testing.assert_close(x, y, rtol=1e-4, atol=2e-6, msg=name)
        offline = [
            json.loads((tmp_path / r / "offline" / f"stage_{stage:02d}.json").read_text())
            for r in ("single", "ddp")
        ]
        for task, values in offline[0]["tasks"].items():
            assert values["action_mse"] == pytest.approx(
                offline[1]["tasks"][task]["action_mse"], rel=1e-4
            )


def _without_gauge(name: str, value: torch.Tensor) -> torch.Tensor:
    """Drop the parameters whose gradient is zero by symmetry, so Adam turns float noise in it
    into full-size steps: the attention key bias (softmax ignores a constant) and the bias of the
    conv feeding the spatial softmax. Neither changes any output (compared above)."""
    if name.endswith("attn.in_proj_bias"):
        q, _, v = value.chunk(3)
        return torch.cat([q, v])
    if name.endswith("net.3.bias"):
        return value[:0]
    return value


def test_continue_trains_only_the_appended_tasks(demo_root: Path, tmp_path: Path) -> None:
    from annotate.config import AnnotateConfig
    from annotate.pipeline import annotate

    shards = tmp_path / "shards"
    two = tmp_path / "two"
    for task in ("lift", "stack"):
        shutil.copytree(demo_root / "demos" / task, two / task)
    annotate(two, shards, AnnotateConfig(), progress=False)
    run = _run(shards, tmp_path / "run", tiny_config("sce", steps=3))
    before = {p.name: p.read_bytes() for p in (run.root / "checkpoints").glob("stage_*.pt")}
    assert sorted(before) == ["stage_00.pt", "stage_01.pt"]
    third = tmp_path / "third"
    shutil.copytree(demo_root / "demos" / "pick-place-can", third / "pick-place-can")
    annotate(third, shards, AnnotateConfig(), progress=False)
    continued = train(
        TrainRequest(shards=shards, out=run.root, config=TrainConfig(), continue_run=True,
                     progress=False)
    )
    plan = Plan.load(continued.plan)
    assert [s.tasks for s in plan.stages] == [("lift",), ("stack",), ("pick-place-can",)]
    assert len(plan.stages[2].replay) == 2  # one demo of each earlier task
    assert continued.completed_stages() == [0, 1, 2]
    for name, data in before.items():  # earlier stages untouched
        assert (run.root / "checkpoints" / name).read_bytes() == data
    with pytest.raises(TrainError, match="nothing to continue"):
        train(TrainRequest(shards=shards, out=run.root, config=TrainConfig(),
                           continue_run=True, progress=False))


def test_bad_inputs_fail_with_one_line(tmp_path: Path, shards: Path) -> None:
    result = run_kill_driver("--shards", tmp_path / "nope", "--out", tmp_path / "run")
    assert result.returncode == 1
    assert "manifest" in result.stderr and str(tmp_path / "nope") in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "stages.json").write_text("{}")
    result = run_kill_driver("--shards", shards, "--out", tmp_path / "run")
    assert result.returncode == 1 and "already holds a run" in result.stderr
    result = run_kill_driver("--shards", shards, "--out", tmp_path / "x", "--method", "nonsense")
    assert result.returncode == 1 and "unknown method" in result.stderr
    result = run_kill_driver("--shards", shards, "--out", tmp_path / "y", "--set", "optim.bogus=1")
    assert result.returncode == 1 and "bogus" in result.stderr


def test_pretraining_on_disjoint_tasks_starts_the_stream_from_its_backbone(
    demo_root: Path, shards: Path, tmp_path: Path
) -> None:
    from annotate.config import AnnotateConfig
    from annotate.pipeline import annotate

    for name, tasks in (("pre", ("pick-place-can",)), ("stream", ("lift", "stack"))):
        folder = tmp_path / f"{name}-demos"
        for task in tasks:
            shutil.copytree(demo_root / "demos" / task, folder / task)
        annotate(folder, tmp_path / name, AnnotateConfig(), progress=False)
    run = _run(tmp_path / "stream", tmp_path / "run", tiny_config("sce", steps=3),
               pretrain_shards=tmp_path / "pre")
    pre = torch.load(run.pretrain, weights_only=True)
    assert pre["pretrain_tasks"] == ["pick-place-can"]
    assert not [k for k in pre["model"] if k.startswith(("adapters.", "skill_head."))]
    assert Plan.load(run.plan).pretrain is not None
    assert run.completed_stages() == [0, 1]
    with pytest.raises(TrainError, match="overlap"):
        _run(shards, tmp_path / "bad", tiny_config("sce", steps=3), pretrain_shards=shards)


def test_tasks_flag_orders_the_stages(shards: Path, tmp_path: Path) -> None:
    run = train(TrainRequest(shards=shards, out=tmp_path / "ordered", progress=False,
                             config=tiny_config("er", steps=1),
                             stage_tasks=["stack", "pick-place-can", "lift"]))
    assert [s.tasks for s in Plan.load(run.plan).stages] == [
        ("stack",), ("pick-place-can",), ("lift",)]


@pytest.mark.parametrize("trainable", ["adapters", "adapters+language", "all"])
def test_what_trains_after_the_first_stage(trainable: str, shards: Path, tmp_path: Path) -> None:
    run = _run(shards, tmp_path / trainable, tiny_config("sce", steps=2, trainable=trainable))
    first, second = stage_weights(run.root, 0), stage_weights(run.root, 1)
    language = [k for k in first if k.startswith("language.")]
    backbone = [
        k for k in first if not k.startswith(("adapters.", "skill_head.", "language."))
    ]
    frozen = all(torch.equal(first[k], second[k]) for k in backbone)
    assert frozen == (trainable != "all")
    language_moved = any(not torch.equal(first[k], second[k]) for k in language)
    assert language_moved == (trainable != "adapters")
    assert any(not torch.equal(first[k], second[k]) for k in first if k.startswith("adapters."))


@pytest.mark.parametrize("fit", ["fixed", "first", "first-states"])
def test_fixed_statistics_are_bit_identical_across_stages(
    fit: str, shards: Path, tmp_path: Path
) -> None:
    config = replace(tiny_config("er", steps=2), data=replace(tiny_config().data, normalizer=fit))
    run = _run(shards, tmp_path / "fixed", config)
    stats = [torch.load(run.stage_checkpoint(s), weights_only=True)["normalizer"] for s in range(3)]
    assert stats[0] == stats[1] == stats[2]
    if fit == "fixed":  # the stored units: SI states, the controller's actions in [-1, 1]
        assert set(stats[0]["state_std"]) == {1.0} and set(stats[0]["action_mean"]) == {0.0}
    if fit != "fixed":  # states fit on stage 1's episodes
        assert len(set(stats[0]["state_std"])) > 1
    if fit == "first-states":  # actions stay in the controller's bounds
        assert set(stats[0]["action_mean"]) == {0.0} and set(stats[0]["action_std"]) == {1.0}
        fitted_config = replace(config, data=replace(config.data, normalizer="first"))
        fitted = _run(shards, tmp_path / "first", fitted_config)
        first = torch.load(fitted.stage_checkpoint(0), weights_only=True)["normalizer"]
        assert stats[0]["state_mean"] == first["state_mean"]
        assert stats[0]["state_std"] == first["state_std"]
        assert stats[0]["action_std"] != first["action_std"]
    stored = [run.normalizer(s).read_text() for s in range(3)]  # the run keeps them too
    assert stored[0] == stored[1] == stored[2]
    assert json.loads(stored[0]) == stats[0]
    if fit == "first":
        refit = _run(
            shards, tmp_path / "refit", replace(tiny_config("er", steps=2), data=_per_stage_data())
        )
        again = [
            torch.load(refit.stage_checkpoint(s), weights_only=True)["normalizer"] for s in (0, 1)
        ]
        assert again[0] == stats[0] and again[1] != again[0]  # refit on stage 2's data + replay


def _per_stage_data() -> object:
    data = tiny_config().data
    return replace(data, normalizer="per-stage")


def test_every_method_trains_the_same_parameters_by_default() -> None:
    from train.model import PolicySpec, SCEPolicy
    from train.trainer import _trainable

    for method in METHODS:
        config = replace(tiny_config(method), optim=replace(tiny_config().optim, trainable="all"))
        assert config.optim.trainable == TrainConfig().optim.trainable  # "all" is the default
        policy = SCEPolicy(PolicySpec.for_method(config, ("agentview",), 16, 15, 7))
        policy.grow(skills=3, tasks=2)
        groups = _trainable(policy, config, stage=2)
        trained = {id(p) for g in groups for p in g.params}
        assert trained == {id(p) for p in policy.parameters()}, method
        assert {g.lr_scale for g in groups} == {1.0}, method


def test_trunk_lr_scale_slows_only_the_trunk_after_the_first_stage() -> None:
    from train.model import PolicySpec, SCEPolicy
    from train.trainer import _trainable

    config = tiny_config("sce", trunk_lr_scale=0.1)
    policy = SCEPolicy(PolicySpec.for_method(config, ("agentview",), 16, 15, 7))
    policy.grow(skills=3)
    assert [g.lr_scale for g in _trainable(policy, config, stage=0)] == [1.0, 1.0]
    head, trunk = _trainable(policy, config, stage=1)
    assert (head.lr_scale, trunk.lr_scale) == (1.0, 0.1)
    assert {id(p) for p in head.params} == {id(p) for p in policy.adapter_parameters()}
    assert {id(p) for p in trunk.params} == {id(p) for p in policy.vision.parameters()} | {
        id(p)
        for name, p in policy.named_parameters()
        if not name.startswith(("adapters.", "skill_head.", "vision."))
    }


def test_pretraining_tasks_can_come_from_the_streams_own_shards(
    shards: Path, tmp_path: Path
) -> None:
    run = _run(shards, tmp_path / "run", tiny_config("er", steps=2),
               stage_tasks=["lift", "stack"], pretrain_tasks=["pick-place-can"])
    pre = torch.load(run.pretrain, weights_only=True)
    assert pre["pretrain_tasks"] == ["pick-place-can"]
    plan = Plan.load(run.plan)
    assert plan.pretrain is not None and plan.pretrain["tasks"] == ["pick-place-can"]
    assert [s.tasks for s in plan.stages] == [("lift",), ("stack",)]
    with pytest.raises(TrainError, match="overlap the stream"):
        _run(shards, tmp_path / "bad", tiny_config("er", steps=2),
             stage_tasks=["lift", "stack"], pretrain_tasks=["stack"])
    with pytest.raises(TrainError, match="no pretraining task door"):
        _run(shards, tmp_path / "bad2", tiny_config("er", steps=2),
             stage_tasks=["lift"], pretrain_tasks=["door"])


def test_an_automatic_thread_count_is_kept_for_the_resume(shards: Path, tmp_path: Path) -> None:
    config = replace(tiny_config("er", steps=1), threads=None)
    run = _run(shards, tmp_path / "auto", config, stage_tasks=["lift"])
    chosen = json.loads(run.threads.read_text())["threads"]
    assert chosen >= 1 and torch.get_num_threads() == chosen
    run.threads.write_text(json.dumps({"threads": 1}))  # as if the first start found one core
    (run.root / "checkpoints" / "stage_00.pt").unlink()
    _run(shards, run.root, config, stage_tasks=["lift"], resume=True)
    assert torch.get_num_threads() == 1
