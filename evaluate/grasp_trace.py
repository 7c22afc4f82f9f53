"""What a policy does at its grasp: a per-replan trace of one closed-loop episode.

A failed episode says only that the task's check was not met within its horizon. Where a
policy fails at the grasp (it reaches the object and then stalls), the trace shows how: the
end effector's offset from the task's first object at each replan, the gripper's opening, and
the chunk the policy returned there (its mean move and its gripper commands; robosuite's
gripper closes on +1 and opens on -1). The summary says how near the hand came, at which
replan it first commanded a close, and whether the object moved at all.

    python -m evaluate.grasp_trace RUN_DIR --stage 1 --task door --seeds 3200620000,3200620001

The seeds are the evaluation's own (`RUN_DIR/metrics.json`, "seeds"), so a traced episode is the
episode `sce-eval` ran, up to the threads' float rounding.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from evaluate.policy import ChunkPolicy, resolve_loader
from evaluate.pool import policy_state_mode
from evaluate.rollout import run_episode
from evaluate.threads import torch_threads
from sim.env import SimEnv, make_env
from sim.observation import Observation

CLOSE_COMMAND = 0.0  # a gripper command above this closes the fingers


@dataclass(frozen=True)
class Replan:
    """One `act` call: where the hand was, and what the policy returned there."""

    index: int
    offset: np.ndarray  # (3,) m, end effector minus the object, world frame
    gripper: float  # opening in [0, 1], 1 = open
    mean_move: np.ndarray  # (3,) the chunk's mean translation command (action units)
    gripper_commands: np.ndarray  # (H,) the chunk's gripper commands


@dataclass(frozen=True)
class GraspTrace:
    """One episode's trace and its summary."""

    seed: int
    success: bool
    steps: int
    replans: list[Replan]
    nearest_m: float  # the least end-effector-to-object distance at a replan
    first_close: int | None  # the first replan whose chunk commands a close
    object_moved_m: float  # the object's displacement from the start to the end


class _Tracing:
    """Wraps a policy's `act` to record a `Replan` per call (the policy is unchanged)."""

    def __init__(self, policy: ChunkPolicy, env: SimEnv, target: str) -> None:
        self.policy, self.env, self.target = policy, env, target
        self.replans: list[Replan] = []
        self.start: np.ndarray | None = None  # the object's position at the first replan

    def __getattr__(self, name: str) -> object:
        return getattr(self.policy, name)

    def act(self, observation: Observation, task: str, instruction: str) -> np.ndarray:
        chunk = np.asarray(self.policy.act(observation, task, instruction), dtype=np.float64)
        position = self.env.object_pos(self.target)
        if self.start is None:
            self.start = position
        offset = observation.eef_pos - position
        self.replans.append(
            Replan(len(self.replans), offset, float(observation.gripper), chunk[:, :3].mean(0),
                   chunk[:, 6].copy())
        )
        return chunk.astype(np.float32)


def trace_episode(env: SimEnv, policy: ChunkPolicy, seed: int) -> GraspTrace:
    """Roll `policy` out in `env` from `seed`'s initial state, tracing every replan against
    the task's first object."""
    target = env.task.objects[0]
    tracing = _Tracing(policy, env, target)
    rollout = run_episode(env, tracing, seed)  # type: ignore[arg-type]
    assert tracing.start is not None  # every episode replans at least once
    moved = env.object_pos(target) - tracing.start  # the env holds the episode's last state
    closes = [r.index for r in tracing.replans if (r.gripper_commands > CLOSE_COMMAND).any()]
    nearest = min(float(np.linalg.norm(r.offset)) for r in tracing.replans)
    return GraspTrace(
        seed=seed,
        success=rollout.success,
        steps=rollout.steps,
        replans=tracing.replans,
        nearest_m=nearest,
        first_close=closes[0] if closes else None,
        object_moved_m=float(np.linalg.norm(moved)),
    )


def format_trace(trace: GraspTrace, replans: int) -> list[str]:
    """A summary line, then one line per replan (cm, action units) for the first `replans`."""
    lines = [
        f"seed {trace.seed}: {'success' if trace.success else 'failure'} in {trace.steps} "
        f"steps; nearest {trace.nearest_m * 100:.1f} cm; first close at replan "
        f"{trace.first_close}; object moved {trace.object_moved_m * 100:.1f} cm"
    ]
    for r in trace.replans[:replans]:
        commands = " ".join(f"{c:+.1f}" for c in r.gripper_commands)
        lines.append(
            f"  replan {r.index:3d}: offset {np.round(r.offset * 100, 1)} cm, opening "
            f"{r.gripper:.2f}, move {np.round(r.mean_move, 2)}, gripper [{commands}]"
        )
    return lines


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run_dir", type=Path, help="a run directory written by sce-train")
    parser.add_argument("--stage", type=int, required=True, help="the stage's checkpoint (0-based)")
    parser.add_argument("--task", required=True, help="the task to roll out (a sim/ task id)")
    parser.add_argument("--seeds", required=True, help="comma-separated episode seeds")
    parser.add_argument("--replans", type=int, default=16, help="replans printed per episode")
    parser.add_argument("--policy-loader", default="train.inference:load_policy",
                        help="module:callable(run_dir, stage, device) that loads the policy")
    args = parser.parse_args(argv)
    policy = resolve_loader(args.policy_loader)(args.run_dir, args.stage, "cpu")
    env = make_env(args.task, cameras=tuple(policy.cameras), image_size=policy.image_size,
                   state=policy_state_mode(policy))
    try:
        with torch_threads(1):  # batch-1 inference, as sce-eval runs it (evaluate/threads.py)
            for seed in (int(s) for s in args.seeds.split(",")):
                print("\n".join(format_trace(trace_episode(env, policy, seed), args.replans)))
    finally:
        env.close()


if __name__ == "__main__":
    main()
