"""Timing a training step of the real trainer, and the floor that bounds it.

The trainer is run as `sce-train` runs it (`train.trainer.train`); a clock around the batch
iterator it draws from records when each step asks for its batch, so the time of a step is
measured inside one run (the next batch included) and the run's fixed costs (reading the
shards, offline metrics, the final checkpoint) fall outside it. A run's step time is the median
of its steps after a warmup: a step during which another process held the core is an outlier
on a shared machine, not a cost of the trainer. (The periodic TensorBoard write, every
`log_every` steps, is left out with it; it costs well under 1 % of a step. No checkpoint falls
inside the timed steps.)

The floor is the same step without anything around it: a policy restored from a run's
checkpoint (same spec, same grown experts), batches the trainer itself built (kept from the
clock), an AdamW over the same parameters, and only forward, backward, clipping and the update.
It does a subset of the trainer's work on the same inputs, so it can only be faster. To keep
noise from making it look slower, a floor step runs between every two trainer steps, inside
the trainer's run, and the two are timed apart: each pair sees the same load.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

import train.trainer as trainer
from contract.run_dir import RunDir
from train.checkpoint import load_checkpoint
from train.config import DataConfig, OptimConfig, TrainConfig
from train.model import Batch, SCEPolicy
from train.trainer import TrainRequest, restore_state


def make_shards(root: Path, demos: int, image_size: int) -> Path:
    """Record `demos` lift demos (two cameras) and annotate them into ROOT/shards."""
    from annotate.config import AnnotateConfig
    from annotate.pipeline import annotate
    from sim.recording import RecordConfig, record_demos

    folder = root / "demos"
    record_demos(RecordConfig(tasks=("lift",), demos_per_task=demos, fmt="hdf5", out=folder,
                              image_size=image_size))
    annotate(folder, root / "shards", AnnotateConfig(), progress=False)
    return root / "shards"


def config(method: str, steps: int, batch: int, threads: int | None) -> TrainConfig:
    """One stage of `steps` steps; no checkpoint inside the timed steps."""
    return TrainConfig(
        method=method,  # type: ignore[arg-type]
        threads=threads,
        data=DataConfig(heldout_per_task=1),
        optim=OptimConfig(
            steps_per_stage=steps, batch_size=batch, checkpoint_every=max(steps, 250)
        ),
    )


class Floor:
    """The bare step (forward, backward, clip, AdamW) on a fixed policy and batches."""

    def __init__(self, policy: SCEPolicy, batches: list[Batch], cfg: TrainConfig) -> None:
        self.policy = policy
        self.batches = batches
        self.skill_weight = cfg.optim.skill_weight
        self.clip = cfg.optim.grad_clip
        self.params = [p for p in policy.parameters() if p.requires_grad]
        self.optimizer = torch.optim.AdamW(
            self.params, lr=cfg.optim.lr, weight_decay=cfg.optim.weight_decay, foreach=True
        )
        self.generator = torch.Generator().manual_seed(0)
        self.steps = 0
        policy.train()

    def step(self) -> float:
        """One step on the next kept batch; its seconds."""
        start = time.perf_counter()
        batch = self.batches[self.steps % len(self.batches)]
        self.steps += 1
        noise = torch.randn(batch.actions.shape, generator=self.generator)
        t = torch.rand(batch.actions.shape[0], generator=self.generator)
        terms = self.policy(batch, noise, t, self.skill_weight)
        self.optimizer.zero_grad(set_to_none=True)
        terms["loss"].backward()
        torch.nn.utils.clip_grad_norm_(self.params, self.clip)
        self.optimizer.step()
        return time.perf_counter() - start


@dataclass
class StepClock:
    """Wraps the trainer's batch iterator: the time of each trainer step (from handing out a
    batch to having fetched the next one), the first `keep` batches, and, with a `floor`, one
    floor step between every two trainer steps, timed apart from them. Paired that way, both
    steps see the same load on a shared machine."""

    keep: int
    floor: Floor | None = None
    trainer_steps: list[float] = field(default_factory=list)
    floor_steps: list[float] = field(default_factory=list)
    batches: list[Batch] = field(default_factory=list)

    def wrap(self, loader: Callable[..., Iterator[Batch]]) -> Callable[..., Iterator[Batch]]:
        def timed(*args: Any, **kwargs: Any) -> Iterator[Batch]:
            handed: float | None = None
            for batch in loader(*args, **kwargs):
                fetched = time.perf_counter()
                if handed is not None:
                    self.trainer_steps.append(fetched - handed)
                if self.floor is not None:
                    self.floor_steps.append(self.floor.step())
                if len(self.batches) < self.keep:
                    self.batches.append(batch)
                handed = time.perf_counter()
                yield batch

        return timed


def _median_after(values: list[float], warmup: int) -> float:
    if len(values) <= warmup:
        raise ValueError(f"{len(values)} steps timed, need more than warmup={warmup}")
    return statistics.median(values[warmup:])


@contextmanager
def clocked(clock: StepClock) -> Iterator[None]:
    """The trainer draws its batches through `clock` inside the block."""
    original = trainer.stage_loader
    trainer.stage_loader = clock.wrap(original)  # type: ignore[assignment]
    try:
        yield
    finally:
        trainer.stage_loader = original  # type: ignore[assignment]


@dataclass
class TrainerTiming:
    """One trainer run: its median step time, that of the floor paired with it (None without
    one), its policy as trained and batches it drew (for a later run's floor)."""

    seconds_per_step: float
    floor_seconds_per_step: float | None
    policy: SCEPolicy
    batches: list[Batch]
    threads: int


def time_trainer(
    shards: Path, cfg: TrainConfig, warmup: int, floor: Floor | None = None, keep: int = 8
) -> TrainerTiming:
    """Run the trainer on one stage of lift and time its steps after `warmup`, with a `floor`
    step between every two of them when one is given."""
    clock = StepClock(keep, floor)
    with tempfile.TemporaryDirectory() as folder:
        stages = Path(folder) / "stages.yaml"
        stages.write_text("[lift]\n")
        out = Path(folder) / "run"
        with clocked(clock):
            trainer.train(TrainRequest(shards=shards, out=out, stages_file=stages, config=cfg,
                                       progress=False))
        threads = torch.get_num_threads()  # what train() chose
        state = restore_state(load_checkpoint(RunDir(out).stage_checkpoint(0)), torch.device("cpu"))
    return TrainerTiming(
        _median_after(clock.trainer_steps, warmup),
        _median_after(clock.floor_steps, warmup) if floor is not None else None,
        state.policy,
        clock.batches,
        threads,
    )


def floor_step(
    timing: TrainerTiming, cfg: TrainConfig, steps: int, warmup: int, threads: int
) -> float:
    """Median seconds of `steps` floor steps on a run's policy and batches, after `warmup`,
    with `threads` torch threads."""
    previous = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        floor = Floor(timing.policy, timing.batches, cfg)
        return _median_after([floor.step() for _ in range(steps)], warmup)
    finally:
        torch.set_num_threads(previous)
