"""Timing a training step of the real trainer, and the floor that bounds it.

The trainer is run as `sce-train` runs it (`train.trainer.train`); a clock around the batch
iterator it draws from records when each step asks for its batch, so the time of a step is
measured inside one run (the next batch included) and the run's fixed costs (reading the
shards, offline metrics, the final checkpoint) fall outside it. A run's step time is the median
of its steps after a warmup: a step during which another process held the core is an outlier
on a shared machine, not a cost of the trainer. (The periodic TensorBoard write, every
`log_every` steps, is left out with it; it costs well under 1 % of a step. No checkpoint falls
inside the timed steps.)

The floor is the same step without anything around it: the policy restored from that run's
checkpoint (same spec, same grown experts), batches the trainer itself built (kept from the
clock), an AdamW over the same parameters, and only forward, backward, clipping and the update.
It does a subset of the trainer's work on the same inputs, so it can only be faster; a floor
slower than its trainer is noise, which the interleaved repeats of the callers expose.
"""

from __future__ import annotations

import itertools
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
from train.checkpoint import load_checkpoint
from train.config import DataConfig, OptimConfig, TrainConfig
from train.model import Batch, SCEPolicy
from train.run_dir import RunDir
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


@dataclass
class StepClock:
    """Wraps the trainer's batch iterator: when each step took its batch, and the first
    `keep` batches (for the floor)."""

    keep: int
    times: list[float] = field(default_factory=list)
    batches: list[Batch] = field(default_factory=list)

    def wrap(self, loader: Callable[..., Iterator[Batch]]) -> Callable[..., Iterator[Batch]]:
        def timed(*args: Any, **kwargs: Any) -> Iterator[Batch]:
            for batch in loader(*args, **kwargs):
                self.times.append(time.perf_counter())
                if len(self.batches) < self.keep:
                    self.batches.append(batch)
                yield batch

        return timed

    def seconds_per_step(self, warmup: int) -> float:
        """Median step time after the first `warmup` steps (the last step has no end mark)."""
        marks = self.times[warmup:]
        if len(marks) < 2:
            raise ValueError(f"{len(self.times)} steps timed, need more than warmup={warmup}")
        return statistics.median(b - a for a, b in itertools.pairwise(marks))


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
    """One trainer run: its step time, its policy as trained, and batches it drew."""

    seconds_per_step: float
    policy: SCEPolicy
    batches: list[Batch]
    threads: int


def time_trainer(
    shards: Path, cfg: TrainConfig, warmup: int, keep: int = 8
) -> TrainerTiming:
    """Run the trainer on one stage of lift and time its steps after `warmup`."""
    clock = StepClock(keep)
    with tempfile.TemporaryDirectory() as folder:
        stages = Path(folder) / "stages.yaml"
        stages.write_text("[lift]\n")
        out = Path(folder) / "run"
        with clocked(clock):
            trainer.train(TrainRequest(shards=shards, out=out, stages_file=stages, config=cfg,
                                       progress=False))
        threads = torch.get_num_threads()  # what train() chose
        state = restore_state(load_checkpoint(RunDir(out).stage_checkpoint(0)), torch.device("cpu"))
    return TrainerTiming(clock.seconds_per_step(warmup), state.policy, clock.batches, threads)


def floor_step(
    timing: TrainerTiming, cfg: TrainConfig, steps: int, warmup: int, threads: int
) -> float:
    """Median seconds of the bare step (forward, backward, clip, AdamW) on the trainer's own
    policy and batches, after `warmup` steps, with `threads` torch threads."""
    previous = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        policy = timing.policy
        policy.train()
        params = [p for p in policy.parameters() if p.requires_grad]
        optimizer = torch.optim.AdamW(
            params, lr=cfg.optim.lr, weight_decay=cfg.optim.weight_decay, foreach=True
        )
        gen = torch.Generator().manual_seed(0)
        first = timing.batches[0]
        size = first.actions.shape[0]
        durations = []
        for step in range(steps):
            start = time.perf_counter()
            batch = timing.batches[step % len(timing.batches)]
            noise = torch.randn(first.actions.shape, generator=gen)
            t = torch.rand(size, generator=gen)
            terms = policy(batch, noise, t, cfg.optim.skill_weight)
            optimizer.zero_grad(set_to_none=True)
            terms["loss"].backward()
            torch.nn.utils.clip_grad_norm_(params, cfg.optim.grad_clip)
            optimizer.step()
            durations.append(time.perf_counter() - start)
        return statistics.median(durations[warmup:] or durations)
    finally:
        torch.set_num_threads(previous)
