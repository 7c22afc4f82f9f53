"""Evaluation env steps/s through the rollout code against the bare environment loop.

All loops render the same cameras at the same size (`sim.make_env` defaults: agentview and
eye_in_hand, 84 px, cheap settings), reset to the same evaluation seeds and run the task's full
horizon (or --max-steps) with the same constant action. The policy is a constant-action chunk
policy (H = 8), so no inference is timed. The evaluation draws the cameras only for the
observations the policy replans from (one step in H); the bare loop is timed twice, drawing the
same steps (the ratio: what `evaluate` adds per step, chunking, the receding horizon,
bookkeeping) and drawing every step (the speedup that skipping the unseen frames gives).
Environment construction is outside the timings (each loop gets a fresh one); the three loops
alternate within each of `--repeats` repeats, in an order that rotates (the machine is
shared), and each ratio is reported as the median over the repeats with its min and max.
Prints the ratio (target >= 0.8) and the speedup and merges them into bench/results.json
under "evaluate".

    .venv/bin/python bench/bench_eval.py [--task lift] [--episodes 2] [--repeats 5] [--quick]
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from results_file import merge_results  # bench/ is on sys.path
from spread import QUICK_HELP, ratios

from evaluate.pool import EpisodeJob, Worker
from evaluate.seeds import eval_seed
from sim import STATE_NAMES, make_env
from sim.env import SimEnv
from sim.observation import Observation

CAMERAS = ("agentview", "eye_in_hand")
ACTION = np.array([0.1, -0.1, 0.05, 0.0, 0.0, 0.0, -1.0], dtype=np.float32)


@dataclass
class ConstantPolicy:
    """A chunk policy that always predicts the same action (no inference cost); it reads the
    robot state, as a policy trained on the default shards does."""

    image_size: int = 84
    cameras: tuple[str, ...] = CAMERAS
    chunk: int = 8
    state_names: tuple[str, ...] = STATE_NAMES

    def reset(self) -> None:
        pass

    def act(self, observation: Observation, task: str, instruction: str) -> np.ndarray:
        return np.repeat(ACTION[None], self.chunk, axis=0)

    def features(self, *args: object, **kwargs: object) -> dict[str, np.ndarray]:
        raise NotImplementedError


def bare_loop(
    env: SimEnv, seeds: list[int], draw_every: int, max_steps: int | None
) -> tuple[int, float]:
    """(steps, seconds) of reset + step until done (or `max_steps`), drawing the cameras every
    `draw_every`-th step of an episode."""
    env.reset(seeds[0])
    steps = 0
    start = time.perf_counter()
    for seed in seeds:
        env.reset(seed)
        done = False
        episode_steps = 0
        while not done:
            episode_steps += 1
            _, _, done, _ = env.step(ACTION, render=episode_steps % draw_every == 0)
            steps += 1
            done = done or episode_steps == max_steps
    return steps, time.perf_counter() - start


def rollout_loop(
    task: str, seeds: list[int], image_size: int, max_steps: int | None
) -> tuple[int, float]:
    """(steps, seconds) of the same episodes through `evaluate`'s worker and rollout."""
    worker = Worker(ConstantPolicy(image_size))
    try:
        worker.env(task, video=False)  # construct outside the timing, as the bare loop does
        jobs = [EpisodeJob(task, i, seed, max_steps=max_steps) for i, seed in enumerate(seeds)]
        start = time.perf_counter()
        steps = sum(worker.run(job).steps for job in jobs)
        return steps, time.perf_counter() - start
    finally:
        worker.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--task", default="lift")
    parser.add_argument("--episodes", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--image-size", type=int, default=84)
    parser.add_argument("--max-steps", type=int, help="steps per episode (default: the horizon)")
    parser.add_argument("--quick", action="store_true", help=QUICK_HELP)
    args = parser.parse_args()
    if args.quick:
        args.episodes, args.repeats, args.image_size, args.max_steps = 1, 1, 32, 24
    chunk = ConstantPolicy().chunk
    seeds = [eval_seed(args.task, e) for e in range(args.episodes)]

    def bare_run(draw_every: int) -> tuple[int, float]:
        # A fresh environment for every loop, as the evaluation's worker makes its own.
        with make_env(args.task, cameras=CAMERAS, image_size=args.image_size) as env:
            return bare_loop(env, seeds, draw_every, args.max_steps)

    loops: dict[str, Callable[[], tuple[int, float]]] = {
        "bare": lambda: bare_run(chunk),
        "every": lambda: bare_run(1),
        "eval": lambda: rollout_loop(args.task, seeds, args.image_size, args.max_steps),
    }
    rates: dict[str, list[float]] = {name: [] for name in loops}
    steps: dict[str, int] = {}
    names = list(loops)
    for repeat in range(args.repeats):
        # The order rotates between repeats, so no loop always runs first or after another.
        for name in names[repeat % 3 :] + names[: repeat % 3]:
            steps[name], seconds = loops[name]()
            rates[name].append(steps[name] / seconds)
    bare_rates, every_rates, eval_rates = rates["bare"], rates["every"], rates["eval"]
    steps_bare, steps_every, steps_eval = steps["bare"], steps["every"], steps["eval"]
    if not steps_bare == steps_every == steps_eval:
        raise SystemExit(
            f"the loops ran different episodes: {steps_bare}, {steps_every}, {steps_eval} steps"
        )
    ratio = ratios(eval_rates, bare_rates)
    speedup = ratios(eval_rates, every_rates)
    bare, every, evaluated = (float(np.median(r)) for r in (bare_rates, every_rates, eval_rates))
    result = {
        "task": args.task,
        "cameras": list(CAMERAS),
        "image_size": args.image_size,
        "episodes": args.episodes,
        "steps_per_repeat": steps_bare,
        "repeats": args.repeats,
        "bare_steps_per_s": round(bare, 1),
        "bare_every_step_drawn_steps_per_s": round(every, 1),
        "eval_steps_per_s": round(evaluated, 1),
        "ratio": ratio.to_json(),
        "target": 0.8,
        "speedup_over_drawing_every_step": speedup.to_json(),
    }
    print(f"bare env loop, drawn 1 step in {chunk}  {bare:7.1f} steps/s (median)")
    print(f"bare env loop, every step drawn {every:7.1f} steps/s")
    print(f"evaluate                        {evaluated:7.1f} steps/s")
    print(f"ratio {ratio.text()} (target >= 0.8); speedup over drawing every step "
          f"{speedup.text()}")
    if not args.quick:
        merge_results("evaluate", result)


if __name__ == "__main__":
    main()
