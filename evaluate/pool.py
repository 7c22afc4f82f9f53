"""Episodes spread over processes: each worker loads the policy once and keeps one environment
per task; results come back as each episode finishes, so the caller can store them at once.

Workers are spawned (no fork: MuJoCo's GL context and torch's thread pool do not survive one).
`workers <= 1` runs in the calling process, which is also what the benchmark measures.
"""

from __future__ import annotations

import multiprocessing
import os
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from contract import atomic
from evaluate.errors import EvaluateError
from evaluate.policy import ChunkPolicy
from evaluate.rollout import run_episode
from evaluate.threads import plan_processes, set_torch_threads, torch_threads
from sim.env import SimEnv
from sim.errors import SimError
from sim.observation import state_mode_of
from sim.task_env import make_task_env, resolve_task

PolicyBuilder = Callable[[], ChunkPolicy]


@dataclass(frozen=True)
class EpisodeJob:
    """One evaluation episode to run. states/video: where to write its sim states (npz) or
    its mp4, None for neither; max_steps: a step limit below the task horizon (None: none)."""

    task: str
    episode: int
    seed: int
    exec_steps: int | None = None
    states: Path | None = None
    video: Path | None = None
    max_steps: int | None = None


@dataclass(frozen=True)
class EpisodeResult:
    """One finished evaluation episode, as stored (one JSON line per episode)."""

    task: str
    episode: int
    seed: int
    success: bool
    steps: int
    replans: int
    seconds: float

    def to_json(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> EpisodeResult:
        return cls(
            task=str(data["task"]),
            episode=int(data["episode"]),
            seed=int(data["seed"]),
            success=bool(data["success"]),
            steps=int(data["steps"]),
            replans=int(data["replans"]),
            seconds=float(data["seconds"]),
        )


def _save_states(path: Path, states: np.ndarray, positions: np.ndarray, success: bool) -> None:
    """npz written under a temporary name and renamed, so a reader never sees half a file."""
    # The temp name ends in .npz too, or np.savez would add it.
    with atomic.atomic_path(path, suffix=".npz") as tmp:
        np.savez_compressed(tmp, states=states, positions=positions, success=np.bool_(success))


def policy_state_mode(policy: ChunkPolicy) -> str:
    """The environment state mode `policy` was trained on."""
    try:
        return state_mode_of(tuple(policy.state_names))
    except ValueError as error:
        raise EvaluateError(str(error)) from error


class Worker:
    """A policy and one environment per task, made on first use."""

    def __init__(self, policy: ChunkPolicy, video_camera: str = "agentview") -> None:
        self.policy = policy
        self.video_camera = video_camera
        self._envs: dict[str, SimEnv] = {}

    def env(self, task_id: str, video: bool) -> SimEnv:
        key = f"{task_id}|video" if video and not self.policy.cameras else task_id
        if key not in self._envs:
            try:
                task = resolve_task(task_id)
            except SimError as error:
                raise EvaluateError(str(error)) from error
            cameras = tuple(self.policy.cameras)
            if video and not cameras:  # a state-only policy still gets a camera to film
                cameras = (self.video_camera,)
            self._envs[key] = make_task_env(
                task,
                cameras=cameras,
                image_size=self.policy.image_size,
                state=policy_state_mode(self.policy),
            )
        return self._envs[key]

    def run(self, job: EpisodeJob) -> EpisodeResult:
        env = self.env(job.task, job.video is not None)
        rollout = run_episode(
            env,
            self.policy,
            job.seed,
            exec_steps=job.exec_steps,
            max_steps=job.max_steps,
            record=job.states is not None,
            video=job.video,
        )
        if job.states is not None:
            assert rollout.states is not None and rollout.positions is not None
            _save_states(job.states, rollout.states, rollout.positions, rollout.success)
        return EpisodeResult(
            task=job.task,
            episode=job.episode,
            seed=job.seed,
            success=rollout.success,
            steps=rollout.steps,
            replans=rollout.replans,
            seconds=round(rollout.seconds, 3),
        )

    def close(self) -> None:
        for env in self._envs.values():
            env.close()
        self._envs.clear()


# A pool initializer can hand state to the tasks of its process only through the module
# namespace; this is set in worker processes alone, never in the parent.
_WORKER: Worker | None = None
# A failing initializer would make the pool respawn workers forever; the error is kept here and
# raised by the worker's first task instead.
_WORKER_ERROR: Exception | None = None


def _exit_with_parent(parent: int) -> None:
    """Pool workers block on a pipe their parent never closes when it is killed; poll instead."""
    while True:
        if os.getppid() != parent:
            os._exit(1)
        time.sleep(1.0)


def _init_worker(build: PolicyBuilder, parent: int, threads: int | None) -> None:
    global _WORKER, _WORKER_ERROR
    threading.Thread(target=_exit_with_parent, args=(parent,), daemon=True).start()
    try:
        policy = build()
    except Exception as error:
        _WORKER_ERROR = error
        return
    set_torch_threads(threads)  # this process only runs the policy: no need to restore
    _WORKER = Worker(policy)


def _run_in_worker(job: EpisodeJob) -> EpisodeResult:
    if _WORKER_ERROR is not None:
        raise _WORKER_ERROR
    assert _WORKER is not None, "pool task outside an initialised worker"
    return _WORKER.run(job)


def run_jobs(
    build: PolicyBuilder,
    jobs: Sequence[EpisodeJob],
    workers: int = 1,
    policy: ChunkPolicy | None = None,
    threads: int | None = 1,
) -> Iterator[EpisodeResult]:
    """Run `jobs`, yielding each result as its episode finishes (in finishing order).

    build: a picklable callable returning the policy (e.g. `PolicyFactory`); policy: an already
    loaded policy to use instead when running in this process (workers <= 1); threads: torch
    threads per process while the policy runs (None: the caller's count in this process, a
    share of the cores in workers). Workers x threads stay within the usable cores
    (`evaluate.threads.plan_processes`).
    """
    if not jobs:
        return
    workers, threads = plan_processes(workers, threads)
    if workers <= 1 or len(jobs) == 1:
        worker = Worker(policy if policy is not None else build())
        try:
            with torch_threads(threads):
                for job in jobs:
                    yield worker.run(job)
        finally:
            worker.close()
        return
    workers = min(workers, len(jobs))
    context = multiprocessing.get_context("spawn")
    with context.Pool(workers, _init_worker, (build, os.getpid(), threads)) as pool:
        yield from pool.imap_unordered(_run_in_worker, jobs)
