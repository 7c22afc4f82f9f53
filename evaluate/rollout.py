"""One closed-loop episode: a chunk policy in a task environment, with a receding horizon.

The policy predicts H actions; the first k are executed, then it replans from the new
observation (k = H by default: executing whole chunks measured best here, frequent replanning
stalls above the object). The episode ends on the task's own success check or at its step
horizon. The cameras are drawn only for the observations the policy replans from (and for
every step when a video is written): rendering is most of an episode's cost on the CPU.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from evaluate.errors import EvaluateError
from evaluate.policy import ChunkPolicy, EnvAware, reset_policy
from evaluate.rng import seeded_generators
from evaluate.video import VideoWriter, tile
from sim.env import SimEnv
from sim.observation import Observation

ACTION_DIM = 7


@dataclass(frozen=True)
class Rollout:
    """What one episode did.

    steps: control steps executed; replans: `act` calls; seconds: wall time of the episode.
    states: float64 (steps + 1, S) flattened MuJoCo states before every step and at the end
    (None unless recorded); positions: float64 (steps + 1, 3 * B) the tracked bodies' world
    positions (m) at the same instants, end effector first, then the task's objects.
    """

    success: bool
    steps: int
    replans: int
    seconds: float
    states: np.ndarray | None = None
    positions: np.ndarray | None = None


def tracked_positions(env: SimEnv, observation: Observation) -> np.ndarray:
    """float64 (3 * B,): end-effector position, then each task object's position (m)."""
    parts = [observation.eef_pos] + [env.object_pos(name) for name in env.task.objects]
    return np.concatenate(parts).astype(np.float64)


def resolve_exec_steps(policy: ChunkPolicy, exec_steps: int | None) -> int:
    """k for `policy`: `exec_steps`, or the whole chunk H when None."""
    k = policy.chunk if exec_steps is None else exec_steps
    if not 1 <= k <= policy.chunk:
        raise EvaluateError(f"exec steps must be within 1..{policy.chunk} (the chunk), got {k}")
    return k


def _check_chunk(chunk: np.ndarray, k: int) -> np.ndarray:
    if chunk.ndim != 2 or chunk.shape[1] != ACTION_DIM or chunk.shape[0] < k:
        raise EvaluateError(
            f"policy.act must return (H, {ACTION_DIM}) actions with H >= {k}, got {chunk.shape}"
        )
    return chunk


def run_episode(
    env: SimEnv,
    policy: ChunkPolicy,
    seed: int,
    exec_steps: int | None = None,
    max_steps: int | None = None,
    record: bool = False,
    video: Path | None = None,
    start_state: np.ndarray | None = None,
) -> Rollout:
    """Roll `policy` out from the initial state of `seed` (or from `start_state`, a flattened
    MuJoCo state, after resetting with `seed`: the shared-anchor rollouts).

    exec_steps: k actions executed per chunk (None = H); max_steps: step limit (None = the task
    horizon); record: keep states and tracked positions; video: write an mp4 of every camera.
    """
    task = env.task
    k = resolve_exec_steps(policy, exec_steps)
    limit = task.horizon if max_steps is None else max_steps
    started = time.perf_counter()
    obs = env.reset(seed)
    if start_state is not None:
        obs = env.set_sim_state(start_state)
    states: list[np.ndarray] = []
    positions: list[np.ndarray] = []
    steps = replans = 0
    writer = VideoWriter(video) if video is not None else None
    try:
        with seeded_generators(seed):
            reset_policy(policy, seed)
            if isinstance(policy, EnvAware):
                policy.attach(env, obs, seed)
            done = False
            while not done and steps < limit:
                chunk = np.asarray(policy.act(obs, task.id, task.instruction), dtype=np.float32)
                replans += 1
                actions = _check_chunk(chunk, k)[:k]
                for index, action in enumerate(actions):
                    if record:
                        states.append(env.sim_state())
                        positions.append(tracked_positions(env, obs))
                    if writer is not None:
                        writer.write(tile(obs.images, env.cameras))
                    # The policy sees only the observation it replans from; a video needs all.
                    draw = writer is not None or index == len(actions) - 1
                    obs, _, done, _ = env.step(action, render=draw)
                    steps += 1
                    if done or steps >= limit:
                        done = True
                        break
        if record:
            states.append(env.sim_state())
            positions.append(tracked_positions(env, obs))
        if writer is not None:
            writer.write(tile(obs.images, env.cameras))
            writer.close()
    finally:
        if writer is not None:
            writer.close(keep=False)
    return Rollout(
        success=env.success(),
        steps=steps,
        replans=replans,
        seconds=time.perf_counter() - started,
        states=np.stack(states) if record else None,
        positions=np.stack(positions) if record else None,
    )
