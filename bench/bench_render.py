"""Environment steps/s with cameras on (default and cheap render settings) vs no rendering.

The three loops alternate within each of `--repeats` repeats; each ratio to the state-only loop
is printed as the median over the repeats with its min and max and merged into
bench/results.json.

    .venv/bin/python bench/bench_render.py [--task lift] [--steps 200] [--image-size 84]
        [--repeats 3] [--quick]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from results_file import merge_results  # bench/ is on sys.path
from spread import QUICK_HELP, ratios

from sim import make_env
from sim.render import RenderMode


def steps_per_second(
    task: str, cameras: tuple[str, ...], size: int, render: RenderMode, steps: int
) -> float:
    env = make_env(task, cameras=cameras, image_size=size, seed=0, render=render)
    rng = np.random.default_rng(0)
    try:
        env.reset(0)
        for _ in range(10):  # warm up the GL context and caches
            env.step(rng.uniform(-0.3, 0.3, 7))
        start = time.perf_counter()
        for _ in range(steps):
            env.step(rng.uniform(-0.3, 0.3, 7))
        return steps / (time.perf_counter() - start)
    finally:
        env.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--task", default="lift")
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--image-size", type=int, default=84)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--quick", action="store_true", help=QUICK_HELP)
    args = parser.parse_args()
    if args.quick:
        args.steps, args.image_size, args.repeats = 10, 32, 1
    cameras = ("agentview", "eye_in_hand")
    rates: dict[str, list[float]] = {"none": [], "default": [], "cheap": []}
    for _ in range(args.repeats):
        rates["none"].append(steps_per_second(args.task, (), args.image_size, "cheap", args.steps))
        for mode in ("default", "cheap"):
            rates[mode].append(
                steps_per_second(args.task, cameras, args.image_size, mode, args.steps)  # type: ignore[arg-type]
            )
    default = ratios(rates["default"], rates["none"])
    cheap = ratios(rates["cheap"], rates["none"])
    speedup = ratios(rates["cheap"], rates["default"])
    medians = {mode: sorted(values)[len(values) // 2] for mode, values in rates.items()}
    result = {
        "task": args.task,
        "image_size": args.image_size,
        "cameras": list(cameras),
        "repeats": args.repeats,
        "steps_per_s_no_render": round(medians["none"], 1),
        "steps_per_s_default_render": round(medians["default"], 1),
        "steps_per_s_cheap_render": round(medians["cheap"], 1),
        "ratio_default_to_no_render": default.to_json(),
        "ratio_cheap_to_no_render": cheap.to_json(),
        "ratio_cheap_to_default": speedup.to_json(2),
    }
    print(f"no render      {medians['none']:7.1f} steps/s")
    print(f"default render {medians['default']:7.1f} steps/s  ratio to no render {default.text()}")
    print(f"cheap render   {medians['cheap']:7.1f} steps/s  ratio to no render {cheap.text()}")
    print(f"cheap / default speedup {speedup.text(2)}")
    if not args.quick:
        merge_results("sim_render", result)


if __name__ == "__main__":
    main()
