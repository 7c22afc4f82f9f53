"""Evaluation env steps/s through the rollout code against the bare environment loop.

All loops render the same cameras at the same size (`sim.make_env` defaults: agentview and
eye_in_hand, 84 px, cheap settings), reset to the same evaluation seeds and run the task's full
horizon with the same constant action. The policy is a constant-action chunk policy (H = 8), so
no inference is timed. The evaluation draws the cameras only for the observations the policy
replans from (one step in H); the bare loop is timed twice, drawing the same steps (the ratio:
what `evaluate` adds per step, chunking, the receding horizon, bookkeeping) and drawing every
step (the speedup that skipping the unseen frames gives). Environment construction is outside
the timings; each loop is timed `--repeats` times, alternating, and the best of each is kept
(the machine is shared). Prints the ratio (target >= 0.8) and the speedup and merges them into
bench/results.json under "evaluate".

    .venv/bin/python bench/bench_eval.py [--task lift] [--episodes 2] [--repeats 3]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from results_file import merge_results  # bench/ is on sys.path

from evaluate.pool import EpisodeJob, Worker
from evaluate.seeds import eval_seed
from sim import make_env
from sim.observation import Observation

CAMERAS = ("agentview", "eye_in_hand")
IMAGE_SIZE = 84
ACTION = np.array([0.1, -0.1, 0.05, 0.0, 0.0, 0.0, -1.0], dtype=np.float32)


class ConstantPolicy:
    """A chunk policy that always predicts the same action (no inference cost)."""

    cameras = CAMERAS
    image_size = IMAGE_SIZE
    chunk = 8

    def reset(self) -> None:
        pass

    def act(self, observation: Observation, task: str, instruction: str) -> np.ndarray:
        return np.repeat(ACTION[None], self.chunk, axis=0)

    def features(self, *args: object, **kwargs: object) -> dict[str, np.ndarray]:
        raise NotImplementedError


def bare_loop(task: str, seeds: list[int], draw_every: int) -> tuple[int, float]:
    """(steps, seconds) of reset + step until done, drawing the cameras every `draw_every`-th
    step of an episode."""
    env = make_env(task, cameras=CAMERAS, image_size=IMAGE_SIZE)
    try:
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
        return steps, time.perf_counter() - start
    finally:
        env.close()


def rollout_loop(task: str, seeds: list[int]) -> tuple[int, float]:
    """(steps, seconds) of the same episodes through `evaluate`'s worker and rollout."""
    worker = Worker(ConstantPolicy())
    try:
        worker.env(task, video=False)  # construct outside the timing, as the bare loop does
        jobs = [EpisodeJob(task, i, seed) for i, seed in enumerate(seeds)]
        start = time.perf_counter()
        steps = sum(worker.run(job).steps for job in jobs)
        return steps, time.perf_counter() - start
    finally:
        worker.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="lift")
    parser.add_argument("--episodes", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    seeds = [eval_seed(args.task, e) for e in range(args.episodes)]
    bare_rates, every_rates, eval_rates = [], [], []
    steps_bare = steps_every = steps_eval = 0
    for _ in range(args.repeats):
        steps_bare, seconds = bare_loop(args.task, seeds, ConstantPolicy.chunk)
        bare_rates.append(steps_bare / seconds)
        steps_every, seconds = bare_loop(args.task, seeds, 1)
        every_rates.append(steps_every / seconds)
        steps_eval, seconds = rollout_loop(args.task, seeds)
        eval_rates.append(steps_eval / seconds)
    if not steps_bare == steps_every == steps_eval:
        raise SystemExit(
            f"the loops ran different episodes: {steps_bare}, {steps_every}, {steps_eval} steps"
        )
    bare, every, evaluated = max(bare_rates), max(every_rates), max(eval_rates)
    ratio = evaluated / bare
    speedup = evaluated / every
    result = {
        "task": args.task,
        "cameras": list(CAMERAS),
        "image_size": IMAGE_SIZE,
        "episodes": args.episodes,
        "steps_per_repeat": steps_bare,
        "repeats": args.repeats,
        "bare_steps_per_s": round(bare, 1),
        "bare_every_step_drawn_steps_per_s": round(every, 1),
        "eval_steps_per_s": round(evaluated, 1),
        "ratio": round(ratio, 3),
        "target": 0.8,
        "speedup_over_drawing_every_step": round(speedup, 3),
    }
    print(f"bare env loop, drawn 1 step in {ConstantPolicy.chunk}  {bare:7.1f} steps/s")
    print(f"bare env loop, every step drawn {every:7.1f} steps/s")
    print(f"evaluate                        {evaluated:7.1f} steps/s")
    print(f"ratio {ratio:.3f} (target >= 0.8); speedup over drawing every step {speedup:.3f}")
    merge_results("evaluate", result)


if __name__ == "__main__":
    main()
