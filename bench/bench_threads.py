"""A training step alone and beside one busy process, with the old and the new thread default.

"before" is `threads: 2`, what params.yaml set and torch's own default here (one thread per
CPU); "after" is the trainer's default now (`threads` None: the cores idle when training
starts, `train.cores.training_threads`), sampled in each condition as a run would. The step is
the floor of `train_timing` (the trainer's policy and batches, forward + backward + AdamW),
timed for each setting alone and while `python -c "while True: pass"` runs beside it at the
same priority; the four conditions alternate within each repeat. Reported: the step time
beside the busy process over the step time alone, per setting, as median (min-max) over the
repeats, and merged into bench/results.json under "threads".

    .venv/bin/python bench/bench_threads.py [--shards S] [--steps 10] [--repeats 5] [--quick]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import torch
from results_file import merge_results  # bench/ is on sys.path
from spread import QUICK_HELP, Spread, ratios
from train_timing import config, floor_step, make_shards, time_trainer

from train.cores import training_threads, usable_cores


@contextmanager
def busy_neighbour(busy: bool) -> Iterator[None]:
    """One other process spinning on a core inside the block (nothing when `busy` is False)."""
    if not busy:
        yield
        return
    process = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        time.sleep(0.5)  # running before the idle cores are sampled, as a neighbour would be
        yield
    finally:
        process.kill()
        process.wait()


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--shards", type=Path, help="shards to reuse (recorded if absent)")
    parser.add_argument("--demos", type=int, default=3)
    parser.add_argument("--image-size", type=int, default=64)
    parser.add_argument("--steps", type=int, default=10, help="steps per timing")
    parser.add_argument("--warmup", type=int, default=2, help="first steps left out of timing")
    parser.add_argument("--batch", type=int, default=32, help="params.yaml's batch size")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--before", type=int, default=2, help="threads of the old setting")
    parser.add_argument("--quick", action="store_true", help=QUICK_HELP)
    args = parser.parse_args()
    if args.quick:  # only that it runs: 2 threads beside a busy process take seconds a step
        args.demos, args.image_size, args.steps, args.warmup = 2, 32, 3, 1
        args.batch, args.repeats, args.before = 4, 1, 1
    torch.set_flush_denormal(True)
    with tempfile.TemporaryDirectory() as scratch:  # the recording, when one is made
        shards = args.shards or make_shards(Path(scratch), args.demos, args.image_size)
        cfg = config("er", max(args.steps, 4), args.batch, 1)
        timing = time_trainer(shards, cfg, warmup=1)  # the policy and batches the floor steps on
        seconds: dict[tuple[str, bool], list[float]] = {}
        chosen: dict[bool, list[int]] = {False: [], True: []}
        load = os.getloadavg()
        for repeat in range(args.repeats):
            for busy in (False, True) if repeat % 2 == 0 else (True, False):
                with busy_neighbour(busy):
                    after = training_threads(None)
                    chosen[busy].append(after)
                    for name, threads in (("before", args.before), ("after", after)):
                        step = floor_step(timing, cfg, args.steps, args.warmup, threads)
                        seconds.setdefault((name, busy), []).append(step)
                        print(f"repeat {repeat} {'busy' if busy else 'alone'} {name} "
                              f"({threads} threads): {step * 1e3:.1f} ms per step", flush=True)
    result: dict[str, object] = {
        "batch": args.batch,
        "before_threads": args.before,
        "image_size": args.image_size,
        "usable_cores": usable_cores(),
        "repeats": args.repeats,
        "loadavg_at_start": [round(x, 2) for x in load],
        "after_threads_alone": chosen[False],
        "after_threads_busy": chosen[True],
    }
    print(f"usable cores {usable_cores()}; load average at the start {load[0]:.2f}; "
          f"after picked {chosen[False]} threads alone, {chosen[True]} beside the busy process")
    for name in ("before", "after"):
        alone, busy = seconds[(name, False)], seconds[(name, True)]
        slowdown = ratios(busy, alone)
        result[f"{name}_alone_ms"] = Spread.of([s * 1e3 for s in alone]).to_json(1)
        result[f"{name}_busy_ms"] = Spread.of([s * 1e3 for s in busy]).to_json(1)
        result[f"{name}_busy_over_alone"] = slowdown.to_json(2)
        print(f"{name:6s}: alone {Spread.of(alone).median * 1e3:7.1f} ms, beside a busy process "
              f"{Spread.of(busy).median * 1e3:7.1f} ms per step: busy/alone {slowdown.text(2)}")
    gain = ratios(seconds[("before", True)], seconds[("after", True)])
    result["busy_before_over_after"] = gain.to_json(2)
    print(f"beside a busy process, before/after step time {gain.text(2)}")
    if not args.quick:
        merge_results("threads", result)


if __name__ == "__main__":
    main()
