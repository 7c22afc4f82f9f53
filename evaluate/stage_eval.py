"""Evaluate a run stage by stage: R[t, :] for each stage, then R and the metrics.

Layout written under RUN_DIR (see `evaluate.run_dir`):

    eval/stage_XX/settings.json        what decides an episode's result (exec steps, loader)
    eval/stage_XX/checkpoint.sha256    the checkpoint the episodes were run with
    eval/stage_XX/<task>.jsonl         one line per finished episode, appended and fsynced
    eval/stage_XX/states/<task>/ep_NNNN.npz   sim states along each episode (--drift)
    eval/stage_XX/videos/<task>_ep_NNNN.mp4   the first episodes of each task (--video)
    eval/stage_XX/summary.json         the stage's success rates, written atomically at the end
    metrics.json                       R, the four metrics, per-task values, episodes, seeds

A killed evaluation resumes where it stopped: finished episodes are read back and only the
missing ones run. Episode i of a task always starts from `eval_seed(task, i)`, so the result is
the one an uninterrupted evaluation gives. Episodes stored for another checkpoint (the stage
was trained again) are discarded, never mixed in. `store` puts the `eval/` tree elsewhere
(`evaluate.work_dir`: a DVC output is deleted before its stage reruns).
"""

from __future__ import annotations

import hashlib
import shutil
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from contract import atomic
from contract.run_dir import METRICS
from evaluate.errors import EvaluateError
from evaluate.intervals import LEVEL, RESAMPLES, SEED, CellCounts, metric_intervals
from evaluate.metrics import continual_metrics
from evaluate.policy import DEFAULT_LOADER, ChunkPolicy, PolicyFactory
from evaluate.pool import EpisodeJob, EpisodeResult, run_jobs
from evaluate.run_dir import RunInfo, load_run
from evaluate.seeds import eval_seed
from evaluate.store import append_json_line, read_json, read_json_lines, write_json_atomic

Progress = Callable[[str], None]


@dataclass(frozen=True)
class EvalSettings:
    """How to evaluate. episodes: per task (the paper uses 50); final_episodes: per task at the
    run's last stage instead (None: `episodes`), which fixes Final SR and every task's last term
    of NBT and AUC, so more episodes there narrow those intervals most; workers: processes;
    exec_steps: k actions per chunk (None = the whole chunk H); video_episodes: the first n
    episodes of each task are filmed; save_states: keep every episode's sim states (anchors);
    device: where the policy runs; loader: `module:callable` that loads a stage's policy;
    threads: torch threads per process while the policy runs (see `evaluate.threads`)."""

    episodes: int = 20
    final_episodes: int | None = None
    workers: int = 1
    exec_steps: int | None = None
    video_episodes: int = 0
    save_states: bool = False
    device: str = "cpu"
    loader: str = DEFAULT_LOADER
    threads: int | None = 1

    def __post_init__(self) -> None:
        if self.episodes < 1:
            raise EvaluateError(f"episodes must be >= 1, got {self.episodes}")
        if self.final_episodes is not None and self.final_episodes < 1:
            raise EvaluateError(f"final episodes must be >= 1, got {self.final_episodes}")
        if self.exec_steps is not None and self.exec_steps < 1:
            raise EvaluateError(f"exec steps must be >= 1, got {self.exec_steps}")
        if self.video_episodes < 0:
            raise EvaluateError(f"video episodes must be >= 0, got {self.video_episodes}")

    def episodes_at(self, stage: int, stages: int) -> int:
        """Episodes per task at `stage` of a run of `stages` stages."""
        if stage == stages - 1 and self.final_episodes is not None:
            return self.final_episodes
        return self.episodes

    def identity(self) -> dict[str, Any]:
        """The settings an episode's result depends on; a resume must match them."""
        return {"exec_steps": self.exec_steps, "loader": self.loader}


@dataclass(frozen=True)
class TaskResult:
    """A task's episodes at one stage. seeds: the initial-state seed of each episode."""

    task: str
    successes: int
    episodes: int
    seeds: tuple[int, ...]
    mean_steps: float

    @property
    def success_rate(self) -> float:
        return self.successes / self.episodes

    def to_json(self) -> dict[str, Any]:
        return {
            "successes": self.successes,
            "episodes": self.episodes,
            "success_rate": self.success_rate,
            "mean_steps": self.mean_steps,
            "seeds": list(self.seeds),
        }


@dataclass(frozen=True)
class StageResult:
    stage: int
    tasks: tuple[TaskResult, ...]

    def rate(self, task: str) -> float:
        for result in self.tasks:
            if result.task == task:
                return result.success_rate
        raise KeyError(task)


def _task_result(task: str, results: Sequence[EpisodeResult]) -> TaskResult:
    return TaskResult(
        task=task,
        successes=sum(r.success for r in results),
        episodes=len(results),
        seeds=tuple(r.seed for r in results),
        mean_steps=float(np.mean([r.steps for r in results])),
    )


CHECKPOINT_DIGEST = "checkpoint.sha256"


def _clear(folder: Path) -> None:
    """Forget a stage's stored episodes (and the settings they were run with)."""
    for stale in [*folder.glob("*.jsonl"), folder / "summary.json", folder / "settings.json"]:
        stale.unlink(missing_ok=True)
    for stale_dir in (folder / "states", folder / "videos"):
        shutil.rmtree(stale_dir, ignore_errors=True)


def checkpoint_digest(path: Path) -> str | None:
    """sha256 of a checkpoint file (None when there is none, e.g. a scripted-expert run)."""
    if not path.is_file():
        return None
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _check_checkpoint(
    folder: Path, digest: str | None, stage: int, progress: Progress | None
) -> None:
    """Episodes of an older checkpoint of this stage are not this checkpoint's: drop them."""
    path = folder / CHECKPOINT_DIGEST
    stored = path.read_text(encoding="utf-8").strip() if path.is_file() else None
    if stored is not None and stored != (digest or ""):
        _clear(folder)
        if progress:
            progress(f"stage {stage}: the checkpoint changed since its episodes were stored; "
                     "evaluating it again")
    if stored != (digest or ""):
        atomic.write_text(path, (digest or "") + "\n")


def _check_settings(folder: Path, settings: EvalSettings, restart: bool) -> None:
    path = folder / "settings.json"
    if restart and folder.exists():
        _clear(folder)
    elif path.exists():
        previous = read_json(path)
        if previous != settings.identity():
            raise EvaluateError(
                f"{folder} was evaluated with {previous}, not {settings.identity()}; "
                "pass --restart to evaluate this stage again from scratch"
            )
    write_json_atomic(path, settings.identity())


def _stored(folder: Path, task: str) -> dict[int, EpisodeResult]:
    done: dict[int, EpisodeResult] = {}
    for record in read_json_lines(folder / f"{task}.jsonl"):
        result = EpisodeResult.from_json(record)
        done.setdefault(result.episode, result)
    return done


def evaluate_stage(
    run_dir: Path,
    stage: int,
    settings: EvalSettings | None = None,
    *,
    restart: bool = False,
    policy: ChunkPolicy | None = None,
    progress: Progress | None = None,
    store: Path | None = None,
) -> StageResult:
    """Evaluate stage `stage`'s checkpoint on every task seen up to it (resumable).

    policy: an already loaded policy of this stage, used instead of loading the checkpoint when
    the episodes run in this process (workers <= 1), e.g. by the trainer right after a stage.
    store: the folder holding the stages' episodes instead of RUN_DIR/eval.
    """
    settings = settings or EvalSettings()
    run = load_run(run_dir)
    if not 0 <= stage < len(run.stages):
        raise EvaluateError(f"{run_dir}: no stage {stage} (the run has {len(run.stages)})")
    folder = run.eval_dir(stage, store)
    folder.mkdir(parents=True, exist_ok=True)
    digest = checkpoint_digest(run.checkpoint(stage))
    _check_checkpoint(folder, digest, stage, progress)
    _check_settings(folder, settings, restart)
    tasks = run.tasks_seen(stage)
    episodes = settings.episodes_at(stage, len(run.stages))
    done = {task: _stored(folder, task) for task in tasks}
    jobs = [
        EpisodeJob(
            task=task,
            episode=episode,
            seed=eval_seed(task, episode),
            exec_steps=settings.exec_steps,
            states=folder / "states" / task / f"ep_{episode:04d}.npz"
            if settings.save_states
            else None,
            video=folder / "videos" / f"{task}_ep_{episode:04d}.mp4"
            if episode < settings.video_episodes
            else None,
        )
        for task in tasks
        for episode in range(episodes)
        if episode not in done[task]
    ]
    factory = PolicyFactory(run_dir, stage, settings.device, settings.loader)
    if progress and jobs:
        progress(f"stage {stage}: {len(jobs)} episodes to run over {len(tasks)} task(s)")
    total = len(tasks) * episodes
    # counted once from what is stored, then per finished episode (not recounted every line)
    finished = sum(len(results) for results in done.values())
    wins = sum(r.success for results in done.values() for r in results.values())
    for result in run_jobs(
        factory, jobs, settings.workers, policy=policy, threads=settings.threads
    ):
        append_json_line(folder / f"{result.task}.jsonl", result.to_json())
        done[result.task][result.episode] = result
        finished, wins = finished + 1, wins + result.success
        if progress:
            outcome = "success" if result.success else "failure"
            progress(
                f"stage {stage} {result.task} episode {result.episode}: {outcome} "
                f"({finished}/{total} episodes, {wins} successes)"
            )
    stage_result = StageResult(
        stage,
        tuple(
            _task_result(task, [done[task][e] for e in range(episodes)])
            for task in tasks
        ),
    )
    write_json_atomic(
        folder / "summary.json",
        {
            "stage": stage,
            "checkpoint": str(run.checkpoint(stage)),
            "checkpoint_sha256": digest,
            "settings": settings.identity(),
            "episodes": episodes,
            "tasks": {r.task: r.to_json() for r in stage_result.tasks},
        },
    )
    return stage_result


def cell_counts(run: RunInfo, results: Sequence[StageResult]) -> tuple[CellCounts, list[str]]:
    """Successes and episodes per cell of R (NaN before a task's introduction), and the task
    order. `results` are consecutive stages from stage 0."""
    tasks = [t for t in run.tasks if t in run.tasks_seen(len(results) - 1)]
    introduced = [run.introduced()[t] for t in tasks]
    successes = np.full((len(results), len(tasks)), np.nan)
    episodes = np.full((len(results), len(tasks)), np.nan)
    for row, result in enumerate(results):
        by_task = {r.task: r for r in result.tasks}
        for column, task in enumerate(tasks):
            if introduced[column] <= row:
                successes[row, column] = by_task[task].successes
                episodes[row, column] = by_task[task].episodes
    return CellCounts(successes, episodes, tuple(introduced)), tasks


def _nullable(matrix: np.ndarray) -> list[list[float | None]]:
    return [[None if np.isnan(v) else float(v) for v in row] for row in matrix]


def metrics_document(
    run: RunInfo, results: Sequence[StageResult], settings: EvalSettings
) -> dict[str, Any]:
    """The content of metrics.json for consecutive stage results from stage 0."""
    counts, tasks = cell_counts(run, results)
    matrix, introduced = counts.rates, list(counts.introduced)
    metrics = continual_metrics(matrix, introduced, tasks)
    intervals = metric_intervals([counts])
    last = results[-1]
    return {
        "method": run.method,
        "seed": run.seed,
        "complete": len(results) == len(run.stages),
        "stages": [{"index": s.index, "tasks": list(s.tasks)} for s in run.stages[: len(results)]],
        "tasks": tasks,
        "introduced": introduced,
        "R": _nullable(matrix),
        "metrics": metrics.as_dict(),
        # 95 % percentile bootstrap over the episodes of every cell (evaluate.intervals)
        "intervals": {key: value.to_json() for key, value in intervals.items()},
        "bootstrap": {"resamples": RESAMPLES, "seed": SEED, "level": LEVEL},
        "successes": _nullable(counts.successes),
        "episode_counts": _nullable(counts.episodes),
        "per_task": {
            t.task: {"stage": t.stage, "fwt": t.fwt, "nbt": t.nbt, "auc": t.auc, "final": t.final}
            for t in metrics.per_task
        },
        "episodes": settings.episodes,
        "final_episodes": settings.episodes_at(len(run.stages) - 1, len(run.stages)),
        "exec_steps": settings.exec_steps,
        "seeds": {r.task: list(r.seeds) for r in last.tasks},
    }


def evaluate_run(
    run_dir: Path,
    settings: EvalSettings | None = None,
    *,
    restart: bool = False,
    progress: Progress | None = None,
    store: Path | None = None,
) -> dict[str, Any]:
    """Evaluate every finished stage (resumable), then write RUN_DIR/metrics.json.

    Stages are evaluated in order up to the first one without a checkpoint; a run still
    training gives the metrics of its prefix with "complete": false. store: see
    `evaluate_stage`.
    """
    settings = settings or EvalSettings()
    run = load_run(run_dir)
    finished = run.finished_stages()
    consecutive = [s for position, s in enumerate(finished) if s == position]
    if not consecutive:
        raise EvaluateError(f"{run_dir}: no checkpoint yet ({run.checkpoint(0)} is missing)")
    results = [
        evaluate_stage(run_dir, stage, settings, restart=restart, progress=progress, store=store)
        for stage in consecutive
    ]
    document = metrics_document(run, results, settings)
    write_json_atomic(run_dir / METRICS, document)
    return document


@dataclass(frozen=True)
class AfterStage:
    """The trainer's after-stage hook: evaluate the stage just finished (its checkpoint is on
    disk), then refresh RUN_DIR/metrics.json over the stages so far. Earlier stages' episodes
    are already stored, so only the new stage runs. `run` is the run directory or any object
    with a `root` path (the trainer's `RunDir`)."""

    settings: EvalSettings
    report: Progress | None = print

    def __call__(self, run: Any, stage: int) -> None:
        run_dir = Path(getattr(run, "root", run))
        result = evaluate_stage(run_dir, stage, self.settings)
        document = evaluate_run(run_dir, self.settings)
        if self.report is not None:
            rates = ", ".join(f"{r.task} {100 * r.success_rate:.0f} %" for r in result.tasks)
            self.report(f"stage {stage} closed-loop success: {rates}")
            if document["complete"]:
                values = ", ".join(
                    f"{k} {'–' if v is None else f'{100 * v:.1f}'}"
                    for k, v in document["metrics"].items()
                )
                self.report(f"metrics: {values} -> {run_dir / METRICS}")


def stage_callback(
    episodes: int, workers: int = 1, exec_steps: int | None = None, device: str = "cpu"
) -> AfterStage:
    """The after-stage hook of `sce-train-eval --eval-episodes N --eval-workers W train ...`
    (`evaluate.train_eval`; the episodes of earlier stages are reused, so the whole run costs
    one evaluation per stage)."""
    return AfterStage(
        EvalSettings(episodes=episodes, workers=workers, exec_steps=exec_steps, device=device)
    )
