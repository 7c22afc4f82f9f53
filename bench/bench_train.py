"""`sce-train` throughput against its floor, and the step-time overhead of DETE.

(a) Training step time of the real trainer (shards -> stage samples -> batches with augmentation
    -> flow-matching + skill loss -> AdamW, TensorBoard included) against its floor: the same
    step, on the policy the run trained and batches the trainer built, without anything around
    it (`train_timing`). Steps are timed inside each run (the median step after a warmup),
    so fixed costs (reading the shards, offline metrics) do not count. Target ratio (floor
    step time / trainer step time, i.e. trainer samples/s over floor samples/s) >= 0.9.
(b) DETE overhead: the `sce` step time over the `er` step time, both through the trainer.
    Target <= 1.3x.

Each repeat runs the trainer for er and for sce (the order alternates between repeats), with a
floor step between every two trainer steps (`train_timing.StepClock`), so trainer and floor
are timed under the same load; every ratio is taken per repeat and reported as the median over
the repeats with its min and max. The threads are fixed for the whole benchmark: the trainer's
default at the start (`train.cores.training_threads`) unless --threads is given.

    .venv/bin/python bench/bench_train.py [--shards S] [--steps 40] [--batch 64] [--repeats 5]
        [--threads N] [--quick]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import torch
from results_file import merge_results  # bench/ is on sys.path
from spread import QUICK_HELP, Spread, ratios
from train_timing import Floor, config, make_shards, time_trainer

from train.cores import training_threads

METHODS = ("er", "sce")


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--shards", type=Path, help="shards to reuse (recorded if absent)")
    parser.add_argument("--demos", type=int, default=6)
    parser.add_argument("--image-size", type=int, default=64)
    parser.add_argument("--steps", type=int, default=40, help="steps per trainer run")
    parser.add_argument("--warmup", type=int, default=8, help="first steps left out of timing")
    parser.add_argument("--batch", type=int, default=64)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--threads", type=int, help="torch threads (default: the trainer's)")
    parser.add_argument("--quick", action="store_true", help=QUICK_HELP)
    parser.add_argument("--no-save", action="store_true", help="print only")
    args = parser.parse_args()
    if args.quick:
        args.demos, args.image_size, args.steps, args.warmup = 2, 32, 5, 2
        args.batch, args.repeats, args.threads = 8, 1, 1
    threads = args.threads or training_threads(None)
    torch.set_flush_denormal(True)
    trainer_s: dict[str, list[float]] = {m: [] for m in METHODS}
    floor_s: dict[str, list[float]] = {m: [] for m in METHODS}
    with tempfile.TemporaryDirectory() as scratch:  # the recording, when one is made
        shards = args.shards or make_shards(Path(scratch), args.demos, args.image_size)
        # An untimed run per method gives the floor its policy and batches (and warms up).
        last = {m: time_trainer(shards, config(m, args.steps, args.batch, threads), args.warmup)
                for m in METHODS}
        for repeat in range(args.repeats):
            for method in METHODS if repeat % 2 == 0 else METHODS[::-1]:
                cfg = config(method, args.steps, args.batch, threads)
                floor = Floor(last[method].policy, last[method].batches, cfg)
                timing = time_trainer(shards, cfg, args.warmup, floor)
                assert timing.floor_seconds_per_step is not None
                trainer_s[method].append(timing.seconds_per_step)
                floor_s[method].append(timing.floor_seconds_per_step)
                last[method] = timing
                print(f"repeat {repeat} {method}: trainer {timing.seconds_per_step * 1e3:.1f} ms, "
                      f"floor {timing.floor_seconds_per_step * 1e3:.1f} ms per step", flush=True)
    er = ratios(floor_s["er"], trainer_s["er"])
    sce = ratios(floor_s["sce"], trainer_s["sce"])
    overhead = ratios(trainer_s["sce"], trainer_s["er"])
    rate = {m: args.batch / Spread.of(trainer_s[m]).median for m in METHODS}
    floor_rate = {m: args.batch / Spread.of(floor_s[m]).median for m in METHODS}
    print(f"threads {threads}, batch {args.batch}, {args.image_size} px, {args.repeats} repeats "
          f"(median (min-max) of per-repeat ratios)")
    print(f"trainer, er:   {rate['er']:7.1f} samples/s, floor {floor_rate['er']:7.1f}: "
          f"trainer/floor {er.text()} (target >= 0.9)")
    print(f"trainer, sce:  {rate['sce']:7.1f} samples/s, floor {floor_rate['sce']:7.1f}: "
          f"trainer/floor {sce.text()}")
    print(f"DETE step time sce/er: {overhead.text()} (target <= 1.3)")
    if not (args.no_save or args.quick):
        merge_results("train", {
            "batch": args.batch,
            "threads": threads,
            "image_size": args.image_size,
            "steps_timed_per_run": args.steps - args.warmup,
            "repeats": args.repeats,
            "trainer_er_samples_per_s": round(rate["er"], 1),
            "floor_er_samples_per_s": round(floor_rate["er"], 1),
            "trainer_sce_samples_per_s": round(rate["sce"], 1),
            "floor_sce_samples_per_s": round(floor_rate["sce"], 1),
            "trainer_vs_floor": er.to_json(),
            "trainer_sce_vs_floor_sce": sce.to_json(),
            "dete_step_overhead": overhead.to_json(),
        })


if __name__ == "__main__":
    main()
