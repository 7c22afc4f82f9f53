"""`sce-train` throughput against a bare loop, and the step-time overhead of DETE.

(a) Training samples/s of the real trainer (shards -> stage samples -> batches with augmentation
    -> flow-matching + skill loss -> AdamW, checkpoints and TensorBoard included) against a bare
    loop that trains the same model on in-memory tensors with the same optimiser. The trainer is
    timed at two step counts and the difference used, so reading the shards once (a fixed cost)
    does not count. Target ratio (trainer samples/s / bare samples/s) >= 0.9.
(b) DETE overhead: the `sce` step time over the `er` step time, both through the trainer.
    Target <= 1.3x.

    .venv/bin/python bench/bench_train.py [--shards S] [--steps 60] [--batch 64]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import torch
from results_file import merge_results  # bench/ is on sys.path

from train.config import DataConfig, OptimConfig, TrainConfig
from train.model import Batch, PolicySpec, SCEPolicy
from train.trainer import TrainRequest, train


def make_shards(root: Path, demos: int) -> Path:
    from annotate.config import AnnotateConfig
    from annotate.pipeline import annotate
    from sim.recording import RecordConfig, record_demos

    folder = root / "demos"
    record_demos(RecordConfig(tasks=("lift",), demos_per_task=demos, fmt="hdf5", out=folder,
                              image_size=64))
    annotate(folder, root / "shards", AnnotateConfig(), progress=False)
    return root / "shards"


def config(method: str, steps: int, batch: int, threads: int) -> TrainConfig:
    return TrainConfig(
        method=method,  # type: ignore[arg-type]
        threads=threads,
        data=DataConfig(heldout_per_task=1),
        optim=OptimConfig(steps_per_stage=steps, batch_size=batch, checkpoint_every=250),
    )


def trainer_seconds(shards: Path, method: str, steps: int, batch: int, threads: int) -> float:
    stages = Path(tempfile.mkdtemp()) / "stages.yaml"
    stages.write_text("[lift]\n")
    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        train(TrainRequest(shards=shards, out=Path(out) / "run", stages_file=stages,
                           config=config(method, steps, batch, threads), progress=False))
        return time.perf_counter() - start


def marginal_step(shards: Path, method: str, steps: int, batch: int, threads: int) -> float:
    """Seconds per step of the trainer, fixed costs (reading, offline metrics) cancelled."""
    short = trainer_seconds(shards, method, steps // 3, batch, threads)
    long = trainer_seconds(shards, method, steps, batch, threads)
    return (long - short) / (steps - steps // 3)


def bare_step(method: str, steps: int, batch: int, threads: int, image_size: int) -> float:
    """The same model, optimiser and loss on tensors already in memory."""
    torch.set_num_threads(threads)
    cfg = config(method, steps, batch, threads)
    policy = SCEPolicy(PolicySpec.for_method(cfg, ("agentview", "eye_in_hand"), image_size, 15, 7))
    policy.grow(skills=3, tasks=1)
    n = 2000
    images = torch.rand(n, 2, 3, image_size, image_size)
    state, actions = torch.randn(n, 15), torch.randn(n, cfg.data.chunk, 7)
    skills = torch.randint(0, 3, (n,))
    optimizer = torch.optim.AdamW(policy.parameters(), lr=3e-4, foreach=True)
    gen = torch.Generator().manual_seed(0)
    start = time.perf_counter()
    for _ in range(steps):
        rows = torch.randint(0, n, (batch,), generator=gen)
        b = Batch(images[rows], state[rows], ["pick up the red cube"] * batch, actions[rows],
                  torch.ones(batch, cfg.data.chunk), skills[rows],
                  torch.zeros(batch, dtype=torch.long))
        loss = policy.loss(b, torch.randn(batch, cfg.data.chunk, 7, generator=gen),
                           torch.rand(batch, generator=gen), 0.1)["loss"]
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(policy.parameters(), 1.0)
        optimizer.step()
    return (time.perf_counter() - start) / steps


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--shards", type=Path, help="shards to reuse (recorded if absent)")
    parser.add_argument("--demos", type=int, default=6)
    parser.add_argument("--steps", type=int, default=60)
    parser.add_argument("--batch", type=int, default=64)
    parser.add_argument("--threads", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--no-save", action="store_true", help="print only")
    args = parser.parse_args()
    torch.set_flush_denormal(True)
    shards = args.shards or make_shards(Path(tempfile.mkdtemp()), args.demos)
    image_size = 64
    bare = bare_step("er", args.steps, args.batch, args.threads, image_size)
    er = marginal_step(shards, "er", args.steps, args.batch, args.threads)
    sce = marginal_step(shards, "sce", args.steps, args.batch, args.threads)
    bare_sce = bare_step("sce", args.steps, args.batch, args.threads, image_size)
    ratio = bare / er
    overhead = sce / er
    print(f"bare loop (er model):   {args.batch / bare:7.1f} samples/s")
    print(f"trainer, er:            {args.batch / er:7.1f} samples/s   ratio {ratio:.2f} "
          "(target >= 0.9)")
    print(f"trainer, sce:           {args.batch / sce:7.1f} samples/s   vs bare sce "
          f"{bare_sce / sce:.2f}")
    print(f"DETE step time sce/er:  {overhead:.2f}x (target <= 1.3)")
    if not args.no_save:
        merge_results("train", {
            "batch": args.batch,
            "threads": args.threads,
            "image_size": image_size,
            "bare_samples_per_s": round(args.batch / bare, 1),
            "trainer_er_samples_per_s": round(args.batch / er, 1),
            "trainer_sce_samples_per_s": round(args.batch / sce, 1),
            "trainer_vs_bare": round(ratio, 3),
            "trainer_sce_vs_bare_sce": round(bare_sce / sce, 3),
            "dete_step_overhead": round(overhead, 3),
        })


if __name__ == "__main__":
    main()
