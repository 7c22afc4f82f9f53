"""The `sce-train` recipe: learn a task stream stage by stage (paper Sec. 4.1 protocol).

For each stage: read only that stage's episodes (its tasks plus replay), scale them with the
normaliser kept for the whole stream (`data.normalizer`: state statistics fit once on the first
data with actions in their fixed bounds, or both fit once, or the stored units; `per-stage`
refits them on each stage), add experts for the skills (or
tasks) seen for the first time, train a fixed number of updates, save the stage checkpoint and
the offline metrics, then hand over to the evaluator.
A kill at any point resumes from `last.pt` with the same result: every batch, noise sample and
augmentation is a function of (seed, stage, step), and the optimiser state is checkpointed.
"""

from __future__ import annotations

import dataclasses
import json
import math
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.nn.parallel import DistributedDataParallel
from tqdm import tqdm

from contract import ContractError, atomic
from contract.layout import bounded_state
from contract.reader import Shards
from contract.run_dir import Plan, RunDir, Stage
from train.checkpoint import load_checkpoint, save_checkpoint
from train.config import TrainConfig, dump_config, load_config
from train.cores import local_ranks, training_threads
from train.dataset import build_samples, decode_jpeg, skill_key, stage_loader, step_rng
from train.distributed import DistContext, init_distributed
from train.episodes import Episode, open_shards, read_episodes
from train.errors import TrainError
from train.model import PolicySpec, SCEPolicy
from train.normalize import Normalizer
from train.offline import offline_metrics
from train.progress import StageLog
from train.registry import Registry
from train.stream import default_groups, plan_stages, read_stages_file

StageCallback = Callable[[RunDir, int], None]
PRETRAIN_STAGE = -1


@dataclass
class TrainRequest:
    """One invocation: fresh (`out`), `resume` an interrupted run, or `continue_run` a finished
    one on tasks appended to its shards since."""

    shards: Path
    out: Path
    config: TrainConfig
    stages_file: Path | None = None
    stage_tasks: list[str] | None = None  # one stage per task, in this order
    resume: bool = False
    continue_run: bool = False
    pretrain_shards: Path | None = None
    pretrain_tasks: list[str] | None = None  # of pretrain_shards (default: --shards), else all
    after_stage: StageCallback | None = None
    progress: bool = True


@dataclass
class RunState:
    """What carries from one stage to the next."""

    policy: SCEPolicy
    skills: Registry
    tasks: Registry
    normalizer: Normalizer | None = None


# -- plan ---------------------------------------------------------------------------------


def _groups(request: TrainRequest, index: Shards) -> list[list[str]]:
    multitask = request.config.preset.single_stage
    groups: list[list[str]] | None = None
    if request.stages_file is not None:
        groups = read_stages_file(request.stages_file)
    elif request.stage_tasks:
        groups = [[t] for t in request.stage_tasks]
    if groups is None:
        return default_groups(index, multitask)
    return [[t for g in groups for t in g]] if multitask else groups


def _make_plan(request: TrainRequest, index: Shards, previous: Plan | None) -> Plan:
    config = request.config
    replay = config.data.replay_per_task if config.preset.replay else 0
    groups = _groups(request, index)
    done: list[Stage] = []
    if previous is not None:
        done = previous.stages
        seen = {t for s in done for t in s.tasks}
        kept = [list(s.tasks) for s in done]
        new = [[t for t in g if t not in seen] for g in groups]
        groups = kept + [g for g in new if g]
        if len(groups) == len(kept):
            raise TrainError(
                f"{request.shards}: no task the run has not seen yet; nothing to continue"
            )
    stages, heldout = plan_stages(
        index, groups, replay, config.data.heldout_per_task, config.seed, done=done
    )
    versions = dict(previous.skillbase_versions) if previous else {}
    for stage in stages:
        versions.setdefault(stage.index, index.skillbase_version)
    return Plan(
        method=config.method,
        seed=config.seed,
        shards=str(request.shards.resolve()),
        stages=stages,
        heldout=heldout,
        skillbase_versions=versions,
        pretrain=previous.pretrain if previous else None,
    )


# -- checkpoints ----------------------------------------------------------------------------


def _payload(state: RunState, stage: int, index: Shards | None) -> dict[str, Any]:
    names = index.skill_names() if index is not None else {}
    return {
        "spec": state.policy.spec.to_json(),
        "model": state.policy.state_dict(),
        "stage": stage,
        "skills": list(state.skills.keys),
        "skill_names": {
            k: names.get(int(k[6:]), k) if k.startswith("skill:") else k for k in state.skills.keys
        },
        "tasks": list(state.tasks.keys),
        "normalizer": state.normalizer.to_json() if state.normalizer else None,
    }


def restore_state(data: dict[str, Any], device: torch.device) -> RunState:
    """The policy, registries and normaliser a checkpoint holds, ready for the next stage."""
    policy = SCEPolicy(PolicySpec.from_json(data["spec"])).to(device)
    policy.load_state_dict(data["model"])
    normalizer = Normalizer.from_json(data["normalizer"]) if data.get("normalizer") else None
    return RunState(
        policy, Registry(list(data["skills"])), Registry(list(data["tasks"])), normalizer
    )


# -- one stage ------------------------------------------------------------------------------


def _lr(step: int, total: int, warmup: int, base: float) -> float:
    """Linear warmup, then cosine decay to a tenth of the base rate."""
    if step < warmup:
        return base * (step + 1) / warmup
    progress = (step - warmup) / max(1, total - warmup)
    return base * (0.1 + 0.9 * 0.5 * (1 + math.cos(math.pi * progress)))


@dataclass(frozen=True)
class ParamGroup:
    """Parameters that share a learning-rate scale (the trunk may move slower after stage 1)."""

    params: list[torch.nn.Parameter]
    lr_scale: float


def _trainable(policy: SCEPolicy, config: TrainConfig, stage: int) -> list[ParamGroup]:
    """What this stage updates: the adapters and skill head at the full rate, the trunk (every
    other parameter) at `trunk_lr_scale` after the first stage, or frozen under
    `trainable: adapters`. The same rule for every method; one without adapters is all trunk."""
    optim = config.optim
    later = stage > 0
    heads = {id(p) for p in policy.adapter_parameters()}
    if optim.trainable == "adapters+language":
        heads |= {id(p) for p in policy.language.parameters()}
    freeze_trunk = later and optim.trainable != "all" and policy.spec.adapter != "none"
    trunk_scale = optim.trunk_lr_scale if later else 1.0
    if trunk_scale == 0:
        freeze_trunk = True
    head_params: list[torch.nn.Parameter] = []
    trunk_params: list[torch.nn.Parameter] = []
    for param in policy.parameters():
        is_head = id(param) in heads
        param.requires_grad_(is_head or not freeze_trunk)
        if param.requires_grad:
            (head_params if is_head else trunk_params).append(param)
    groups = [ParamGroup(head_params, 1.0), ParamGroup(trunk_params, trunk_scale)]
    return [g for g in groups if g.params]


def _label_route(
    config: TrainConfig, seed: int, stage: int, step: int, steps: int, batch: int
) -> np.ndarray | None:
    """(batch,) True where a sample's execution expert is chosen by its label, False by the skill
    head's prediction; None for the default all-label routing (model.train_routing)."""
    routing = config.model.train_routing
    if routing == "label":
        return None
    if routing == "predicted":
        return np.zeros(batch, dtype=bool)
    keep_label = 1.0 - step / max(1, steps - 1)  # 1 at the stage's first step, 0 at its last
    return step_rng(seed, stage, step, "route").uniform(size=batch) < keep_label


def _register(state: RunState, episodes: list[Episode], config: TrainConfig) -> None:
    """Grow experts for the skills and tasks this stage brings for the first time."""
    shared = config.preset.shared_skills
    keys = [skill_key(e, i, shared) for e in episodes for i in range(e.frames)]
    new_skills = state.skills.add(keys)
    new_tasks = state.tasks.add([e.task for e in episodes])
    state.policy.grow(skills=new_skills, tasks=new_tasks)


def _train_stage(
    request: TrainRequest,
    context: DistContext,
    run: RunDir,
    state: RunState,
    stage: int,
    episodes: list[Episode],
    steps: int,
    index: Shards,
    label: str,
) -> None:
    config = request.config
    if config.data.normalizer == "fixed":
        first = episodes[0]
        state.normalizer = Normalizer.identity(first.state.shape[1], first.action.shape[1])
    elif state.normalizer is None or config.data.normalizer == "per-stage":
        state.normalizer = Normalizer.from_episodes(
            episodes,
            config.data.min_std,
            bounded=[bounded_state(name) for name in index.state_names],
            bounded_min_std=config.data.bounded_min_std,
        )
        if config.data.normalizer == "first-states":
            state.normalizer = state.normalizer.with_stored_actions()
    normalizer = state.normalizer
    _register(state, episodes, config)
    policy = state.policy
    groups = _trainable(policy, config, stage)
    params = [p for g in groups for p in g.params]
    if not params:
        raise TrainError(
            f"stage {stage}: nothing to train (optim.trunk_lr_scale 0 freezes every parameter "
            f"of {config.method}, which has no adapters)"
        )
    # foreach: one fused update over all tensors; DETE's many small expert tensors made the
    # per-tensor loop a visible part of a CPU step.
    optimizer = torch.optim.AdamW(
        [{"params": g.params, "lr_scale": g.lr_scale} for g in groups],
        lr=config.optim.lr,
        weight_decay=config.optim.weight_decay,
        foreach=True,
    )
    start = 0
    if request.resume and run.last.exists():
        last = load_checkpoint(run.last, context.device)
        if last["stage"] == stage:
            if list(last["skills"]) != state.skills.keys or list(last["tasks"]) != state.tasks.keys:
                raise TrainError(f"{run.last}: does not match the plan of stage {stage}")
            policy.load_state_dict(last["model"])
            optimizer.load_state_dict(last["optimizer"])
            start = int(last["step"])
    samples = build_samples(
        episodes,
        policy.spec.cameras,
        policy.spec.chunk,
        normalizer,
        state.skills,
        state.tasks,
        config.preset.shared_skills,
        policy.spec.image_size,
        config.data.cache_frames_mb,
    )
    model: torch.nn.Module = policy
    if context.world > 1:
        model = DistributedDataParallel(
            policy,
            device_ids=[context.device.index] if context.device.type == "cuda" else None,
            find_unused_parameters=True,  # experts not routed to in a batch get no gradient
        )
    writer = _tensorboard(run, context)
    batches = stage_loader(
        samples,
        config.optim.batch_size,
        config.seed,
        stage,
        start,
        steps,
        config.data.augment_shift,
        config.data.workers,
        context.rank,
        context.world,
    )
    bar = tqdm(
        total=steps,
        initial=start,
        desc=label,
        unit="step",
        disable=not (request.progress and context.main),
    )
    log = StageLog(label, steps, start) if context.main and not request.progress else None
    policy.train()
    seen = time.perf_counter()
    for step, batch in zip(range(start, steps), batches, strict=False):
        rng = step_rng(config.seed, stage, step, "flow")
        noise = rng.standard_normal((config.optim.batch_size, *samples.actions.shape[1:])).astype(
            np.float32
        )
        t = rng.uniform(size=config.optim.batch_size).astype(np.float32)
        share = np.arange(context.rank, config.optim.batch_size, context.world)
        batch = batch.to(context.device)
        rate = _lr(step, steps, config.optim.warmup_steps, config.optim.lr)
        for group in optimizer.param_groups:
            group["lr"] = rate * group["lr_scale"]
        route = _label_route(config, config.seed, stage, step, steps, config.optim.batch_size)
        terms = model(
            batch,
            torch.from_numpy(noise[share]).to(context.device),
            torch.from_numpy(t[share]).to(context.device),
            config.optim.skill_weight,
            None if route is None else torch.from_numpy(route[share]).to(context.device),
        )
        optimizer.zero_grad(set_to_none=True)
        terms["loss"].backward()
        torch.nn.utils.clip_grad_norm_(params, config.optim.grad_clip)
        optimizer.step()
        done = step + 1
        bar.update(1)
        if log is not None:
            log.step(done, terms["loss"])
        if writer is not None and (done % config.optim.log_every == 0 or done == steps):
            for name, value in terms.items():
                writer.add_scalar(f"stage_{stage:02d}/{name}", value.item(), done)
            rate = (
                config.optim.log_every
                * config.optim.batch_size
                / max(time.perf_counter() - seen, 1e-9)
            )
            writer.add_scalar(f"stage_{stage:02d}/samples_per_s", rate, done)
            seen = time.perf_counter()
            bar.set_postfix(loss=f"{terms['loss'].item():.3f}")
        if context.main and done < steps and done % config.optim.checkpoint_every == 0:
            save_checkpoint(
                run.last,
                {
                    **_payload(state, stage, index),
                    "step": done,
                    "optimizer": optimizer.state_dict(),
                },
            )
    bar.close()
    if log is not None:
        log.finish()
    if writer is not None:
        writer.close()


def _tensorboard(run: RunDir, context: DistContext) -> Any:
    if not context.main:
        return None
    from torch.utils.tensorboard import SummaryWriter

    return SummaryWriter(str(run.tensorboard))


# -- the run --------------------------------------------------------------------------------


def _load_plan(path: Path) -> Plan:
    try:
        return Plan.load(path)
    except ContractError as exc:
        raise TrainError(str(exc)) from exc


def _prepare_run(request: TrainRequest, context: DistContext) -> tuple[RunDir, Plan, Shards]:
    run = RunDir(request.out)
    index = open_shards(request.shards)
    exists = run.plan.exists()
    if request.continue_run:
        if not exists:
            raise TrainError(f"{run.root}: nothing to continue (no stages.json)")
        request.config = load_config(run.config)
        previous = _load_plan(run.plan)
        missing = [s.index for s in previous.stages if s.index not in run.completed_stages()]
        if missing:
            raise TrainError(f"{run.root}: stages {missing} are unfinished; use --resume first")
        plan = _make_plan(request, index, previous)
        request.resume = True  # completed stages are reloaded, not retrained
    elif request.resume:
        if not exists:
            raise TrainError(f"{run.root}: nothing to resume (no stages.json)")
        request.config = load_config(run.config)
        plan = _load_plan(run.plan)
    else:
        if exists:
            raise TrainError(
                f"{run.root}: already holds a run; use --resume, --continue or another --out"
            )
        plan = _make_plan(request, index, None)
    if context.main:
        atomic.write_text(run.config, dump_config(request.config))
        plan.save(run.plan)
        source = request.shards / "skillbase.json"
        if source.exists():
            shutil.copyfile(source, run.skillbase)
    context.barrier()
    return run, plan, index


def _image_size(config: TrainConfig, episodes: list[Episode], cameras: tuple[str, ...]) -> int:
    """The configured side, else the stored frames' own."""
    if config.data.image_size is not None:
        return config.data.image_size
    return int(decode_jpeg(episodes[0].images[cameras[0]][0], None).shape[1])


def _pretrain(
    request: TrainRequest,
    context: DistContext,
    run: RunDir,
    state: RunState,
    stream: set[str],
) -> None:
    """Train the backbone on a disjoint set of tasks first (standing in for a pretrained VLA):
    every task of `pretrain_shards`, or the `pretrain_tasks` of those shards (or of the stream's
    own shards, when they hold the pretraining corpus too)."""
    source = request.pretrain_shards or request.shards
    if run.pretrain.exists():
        data = load_checkpoint(run.pretrain, context.device)
        state.policy.load_state_dict(data["model"], strict=False)
        _carry_normalizer(request.config, state, data.get("normalizer"))
        return
    index = open_shards(source)
    tasks = list(request.pretrain_tasks or index.task_order)
    unknown = [t for t in tasks if t not in index.task_order]
    if unknown:
        raise TrainError(f"{source}: no pretraining task {', '.join(unknown)} in the shards")
    overlap = set(tasks) & stream
    if overlap:
        raise TrainError(
            f"{source}: pretraining tasks overlap the stream ({', '.join(sorted(overlap))})"
        )
    spec = state.policy.spec
    refs = [e for e in index.episodes if e.task in tasks]
    episodes = read_episodes(index, refs, spec.cameras)
    # Pretraining fits the shared backbone only: its skill ids belong to another skill base,
    # and the adapters are the continual learner's, so they start at the stream.
    backbone = SCEPolicy(dataclasses.replace(spec, adapter="none")).to(context.device)
    temp = RunState(backbone, Registry(), Registry())
    steps = request.config.optim.steps_per_stage
    _train_stage(request, context, run, temp, PRETRAIN_STAGE, episodes, steps, index, "pretrain")
    if context.main:
        save_checkpoint(
            run.pretrain,
            {**_payload(temp, PRETRAIN_STAGE, index), "pretrain_tasks": tasks},
        )
    context.barrier()
    state.policy.load_state_dict(backbone.state_dict(), strict=False)
    _carry_normalizer(request.config, state, temp.normalizer.to_json() if temp.normalizer else None)


def _carry_normalizer(config: TrainConfig, state: RunState, data: dict[str, Any] | None) -> None:
    """With fixed statistics the stream keeps the pretraining corpus's: the backbone learned
    its numbers in those units."""
    if config.data.normalizer != "per-stage" and data is not None:
        state.normalizer = Normalizer.from_json(data)


def _threads(run: RunDir, config: TrainConfig, context: DistContext) -> int:
    """torch threads for this run. `threads: null` takes the cores idle at the run's start
    (`train.cores`) and keeps that number in the run, so a resumed or continued run computes
    with the same count: a different count changes the order of float sums, and with it the
    weights' last bits."""
    stored = run.threads
    if config.threads is None and stored.is_file():
        return int(json.loads(stored.read_text(encoding="utf-8"))["threads"])
    threads = training_threads(config.threads, config.data.workers, local_ranks(context.world))
    if config.threads is None and context.main:
        atomic.write_text(stored, json.dumps({"threads": threads}) + "\n")
    return threads


def train(request: TrainRequest) -> RunDir:
    """Run (or resume, or continue) a whole stream; returns the run directory."""
    context = init_distributed(request.config.device)
    torch.set_flush_denormal(True)  # denormals slowed CPU training ~2x in measurements here
    run, plan, index = _prepare_run(request, context)
    config = request.config
    torch.set_num_threads(_threads(run, config, context))
    torch.manual_seed(config.seed)
    completed = set(run.completed_stages())
    state: RunState | None = None
    last_done = max((s.index for s in plan.stages if s.index in completed), default=None)
    if last_done is not None:
        state = restore_state(
            load_checkpoint(run.stage_checkpoint(last_done), context.device), context.device
        )
    multiplier = len(plan.stages[0].tasks) if config.preset.single_stage else 1
    refs_by_id = index.by_id()
    for stage in plan.stages:
        if stage.index in completed:
            continue
        ids = stage.episodes()
        missing = [i for i in ids if i not in refs_by_id]
        if missing:
            raise TrainError(
                f"{index.root}: episodes of stage {stage.index} are gone from the shards "
                f"({missing[0]}, ...)"
            )
        cameras = config.data.cameras or index.cameras
        episodes = read_episodes(index, [refs_by_id[i] for i in ids], cameras)
        if state is None:
            spec = PolicySpec.for_method(
                config,
                cameras,
                _image_size(config, episodes, cameras),
                len(index.state_names),
                index.action_dim,
                index.state_names,
            )
            torch.manual_seed(config.seed)
            state = RunState(SCEPolicy(spec).to(context.device), Registry(), Registry())
            if request.pretrain_shards is not None or request.pretrain_tasks:
                stream = {t for s in plan.stages for t in s.tasks}
                _pretrain(request, context, run, state, stream)
                source = request.pretrain_shards or request.shards
                plan.pretrain = {"shards": str(source.resolve())}
                if request.pretrain_tasks:
                    plan.pretrain["tasks"] = list(request.pretrain_tasks)
                if context.main:
                    plan.save(run.plan)
        label = f"stage {stage.index + 1}/{len(plan.stages)} {'+'.join(stage.tasks)}"
        steps = config.optim.steps_per_stage * multiplier
        _train_stage(request, context, run, state, stage.index, episodes, steps, index, label)
        if context.main:
            # The stage checkpoint marks the stage complete, so everything else comes first: a
            # kill before it redoes the stage's tail from last.pt and rewrites the metrics.
            _write_offline(run, plan, index, state, stage, config)
            if state.normalizer is not None:
                atomic.write_text(
                    run.normalizer(stage.index), json.dumps(state.normalizer.to_json()) + "\n"
                )
            save_checkpoint(run.stage_checkpoint(stage.index), _payload(state, stage.index, index))
            if run.last.exists():
                run.last.unlink()
        context.barrier()
        if request.after_stage is not None and context.main:
            request.after_stage(run, stage.index)
        context.barrier()
    return run


def _write_offline(
    run: RunDir, plan: Plan, index: Shards, state: RunState, stage: Stage, config: TrainConfig
) -> None:
    seen = [t for s in plan.stages[: stage.index + 1] for t in s.tasks]
    refs_by_id = index.by_id()
    refs = [refs_by_id[i] for t in seen for i in plan.heldout.get(t, []) if i in refs_by_id]
    result: dict[str, Any] = {"stage": stage.index, "tasks": {}}
    if refs and state.normalizer is not None:
        episodes = read_episodes(index, refs, state.policy.spec.cameras)
        result["tasks"] = offline_metrics(
            state.policy,
            episodes,
            state.normalizer,
            state.skills,
            state.tasks,
            config.preset.shared_skills,
            seed=config.seed,
        )
    atomic.write_text(run.offline_metrics(stage.index), json.dumps(result, indent=1) + "\n")
