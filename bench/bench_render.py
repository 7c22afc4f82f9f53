"""Environment steps/s with cameras on (default and cheap render settings) vs no rendering.

Prints each as a ratio to the state-only loop and merges the numbers into bench/results.json.

    .venv/bin/python bench/bench_render.py [--task lift] [--steps 200] [--image-size 84]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from results_file import merge_results  # bench/ is on sys.path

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
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="lift")
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--image-size", type=int, default=84)
    args = parser.parse_args()
    cameras = ("agentview", "eye_in_hand")
    bare = steps_per_second(args.task, (), args.image_size, "cheap", args.steps)
    default = steps_per_second(args.task, cameras, args.image_size, "default", args.steps)
    cheap = steps_per_second(args.task, cameras, args.image_size, "cheap", args.steps)
    result = {
        "task": args.task,
        "image_size": args.image_size,
        "cameras": list(cameras),
        "steps_per_s_no_render": round(bare, 1),
        "steps_per_s_default_render": round(default, 1),
        "steps_per_s_cheap_render": round(cheap, 1),
        "ratio_default_to_no_render": round(default / bare, 3),
        "ratio_cheap_to_no_render": round(cheap / bare, 3),
        "ratio_cheap_to_default": round(cheap / default, 2),
    }
    print(f"no render      {bare:7.1f} steps/s")
    print(f"default render {default:7.1f} steps/s  ratio to no render {default / bare:.3f}")
    print(f"cheap render   {cheap:7.1f} steps/s  ratio to no render {cheap / bare:.3f}")
    print(f"cheap / default speedup {cheap / default:.2f}x")
    merge_results("sim_render", result)


if __name__ == "__main__":
    main()
