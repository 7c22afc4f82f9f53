"""The paper's analyses over a whole run: feature drift and shared-anchor rollouts on old tasks
(Sec. 4.4), alpha at skill transitions (Fig. 5). Results go to RUN_DIR/analysis/*.json.

An old task is one introduced before the final stage; its reference checkpoint is the stage that
introduced it. Demo samples are the run's held-out episodes (stages.json "heldout"); a run
without them falls back to the task's training demos and says so ("samples": "train").
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from evaluate.alpha import (
    PROFILE_WINDOW,
    analyse_alpha,
    boundary_profile,
    episode_fusion,
    profile_from_windows,
)
from evaluate.anchors import anchor_gaps, collect_anchors, load_anchors
from evaluate.drift import LEVELS, feature_drift
from evaluate.errors import EvaluateError
from evaluate.policy import DEFAULT_LOADER, ChunkPolicy, PolicyFactory
from evaluate.pool import policy_state_mode
from evaluate.run_dir import RunInfo
from evaluate.samples import DemoEpisode, task_episodes
from evaluate.seeds import eval_seed
from evaluate.store import write_json_atomic
from evaluate.threads import torch_threads
from sim.task_env import make_task_env

Progress = Callable[[str], None]


@dataclass(frozen=True)
class AnalysisSettings:
    """Sizes of the analyses (kept small by default: they run on the CPU).

    drift_episodes / drift_stride: held-out demos per old task and every n-th frame of them;
    anchors: anchors per old task, at `anchor_fractions` of successful reference episodes,
    each rolled out for `anchor_steps` steps; anchor_search: reference episodes tried when the
    evaluation saved no states; alpha_episodes / alpha_window: demos per task and the +-w frames
    that count as "near a transition"."""

    drift_episodes: int = 2
    drift_stride: int = 2
    anchors: int = 4
    anchor_fractions: tuple[float, ...] = (0.25, 0.5)
    anchor_steps: int = 40
    anchor_search: int = 10
    alpha_episodes: int = 2
    alpha_window: int = 3
    profile_window: int = PROFILE_WINDOW
    exec_steps: int | None = None
    device: str = "cpu"
    loader: str = DEFAULT_LOADER
    threads: int | None = 1


class Policies:
    """The run's checkpoints, each loaded once, on demand."""

    def __init__(self, run: RunInfo, settings: AnalysisSettings) -> None:
        self.factory = PolicyFactory(run.path, 0, settings.device, settings.loader)
        self._loaded: dict[int, ChunkPolicy] = {}

    def __getitem__(self, stage: int) -> ChunkPolicy:
        if stage not in self._loaded:
            self._loaded[stage] = self.factory.at_stage(stage)()
        return self._loaded[stage]


def old_tasks(run: RunInfo, final_stage: int) -> list[tuple[str, int]]:
    """(task, reference stage) for the tasks introduced before `final_stage`."""
    return [(t, s) for t, s in run.introduced().items() if s < final_stage]


def _samples(
    run: RunInfo, task: str, policy: ChunkPolicy, limit: int, fill: bool = False
) -> tuple[list[DemoEpisode], str]:
    """Up to `limit` held-out demos of `task` (its training demos when none were held out).
    With `fill`, training demos make up the count the held-out ones fall short of: alpha
    describes where the gate moves on demonstrated observations, and one held-out demo per
    task gives too few transitions for an interval."""
    if run.shards is None:
        raise EvaluateError(f"{run.path}: stages.json names no shards folder")
    heldout = run.heldout.get(task)
    cameras, size = tuple(policy.cameras), policy.image_size
    episodes = task_episodes(run.shards, task, heldout, cameras, size, limit)
    if heldout is None:
        return episodes, "train"
    if not fill or len(episodes) >= limit:
        return episodes, "heldout"
    known = {e.episode_id for e in episodes}
    every = task_episodes(run.shards, task, None, cameras, size, limit + len(known))
    extra = [e for e in every if e.episode_id not in known]
    added = extra[: limit - len(episodes)]
    return episodes + added, f"heldout ({len(episodes)}) + train ({len(added)})"


def drift_analysis(
    run: RunInfo, settings: AnalysisSettings, policies: Policies, progress: Progress | None = None
) -> dict[str, Any]:
    """Feature drift of every old task between its reference and the final checkpoint."""
    final_stage = len(run.stages) - 1
    tasks: dict[str, Any] = {}
    for task, stage in old_tasks(run, final_stage):
        episodes, source = _samples(run, task, policies[final_stage], settings.drift_episodes)
        drift = feature_drift(
            policies[stage], policies[final_stage], episodes, task, stage, final_stage,
            settings.drift_stride,
        )
        tasks[task] = {
            "reference_stage": stage,
            "final_stage": final_stage,
            "samples": drift.samples,
            "source": source,
            "mean": drift.mean,
            "std": drift.std,
        }
        if progress:
            progress(f"drift {task}: " + ", ".join(f"{k} {v:.4f}" for k, v in drift.mean.items()))
    mean = {
        level: float(np.mean([t["mean"][level] for t in tasks.values()])) if tasks else None
        for level in LEVELS
    }
    return {"tasks": tasks, "mean": mean}


def anchor_analysis(
    run: RunInfo, settings: AnalysisSettings, policies: Policies, progress: Progress | None = None
) -> dict[str, Any]:
    """Per-step state gaps between the reference and the final checkpoint from shared anchors."""
    final_stage = len(run.stages) - 1
    tasks: dict[str, Any] = {}
    for task, stage in old_tasks(run, final_stage):
        reference, final = policies[stage], policies[final_stage]
        if (reference.cameras, reference.image_size) != (final.cameras, final.image_size):
            raise EvaluateError(f"stages {stage} and {final_stage} see different cameras")
        seeds = {e: eval_seed(task, e) for e in range(settings.anchor_search)}
        states_dir = run.eval_dir(stage) / "states" / task
        anchors = load_anchors(states_dir, seeds, settings.anchor_fractions, settings.anchors)
        source = "saved"
        env = make_task_env(
            task,
            cameras=tuple(final.cameras),
            image_size=final.image_size,
            state=policy_state_mode(final),
        )
        try:
            if len(anchors) < settings.anchors:
                source = "rolled out"
                anchors = collect_anchors(
                    env, reference, list(seeds.values()), settings.anchor_fractions,
                    settings.anchors, settings.exec_steps,
                )
            gaps = anchor_gaps(
                env, reference, final, anchors, settings.anchor_steps, settings.exec_steps
            )
        finally:
            env.close()
        tasks[task] = {
            "reference_stage": stage,
            "final_stage": final_stage,
            "anchors": len(anchors),
            "anchor_source": source,
            "steps": settings.anchor_steps,
            "mean": gaps.mean(axis=0).tolist() if len(gaps) else [],
            "std": gaps.std(axis=0).tolist() if len(gaps) else [],
            "gaps": gaps.tolist(),
        }
        if progress:
            last = f"{gaps[:, -1].mean():.4f} m" if len(gaps) else "no successful anchor"
            progress(f"anchors {task}: {len(anchors)} anchors, final-step gap {last}")
    return {"tasks": tasks}


def alpha_analysis(
    run: RunInfo, settings: AnalysisSettings, policies: Policies, progress: Progress | None = None
) -> dict[str, Any]:
    """alpha near transitions vs inside segments with the final checkpoint, per task; and the
    Sec. 4.5 form: alpha and the transition branch's share, each normalised within its skill,
    around transitions (`evaluate.alpha.boundary_profile`), per task and pooled."""
    final_stage = len(run.stages) - 1
    policy = policies[final_stage]
    tasks: dict[str, Any] = {}
    pooled: dict[str, list[np.ndarray]] = {"alpha": [], "share": []}
    for task in run.tasks:
        episodes, source = _samples(run, task, policy, settings.alpha_episodes, fill=True)
        fusions = [episode_fusion(policy, e) for e in episodes]
        if any(f is None for f in fusions):
            return {"available": False, "reason": "the policy reports no alpha (no DETE)"}
        found = [f for f in fusions if f is not None]
        result = analyse_alpha(task, [f.alpha for f in found], episodes, settings.alpha_window)
        profiles: dict[str, Any] = {}
        series = {"alpha": [f.alpha.mean(axis=1) for f in found]}
        if all(f.share is not None for f in found):
            series["share"] = [f.share.mean(axis=1) for f in found if f.share is not None]
        for name, values in series.items():
            profile, rows = boundary_profile(values, episodes, settings.profile_window)
            profiles[name] = profile.to_json()
            pooled[name].append(rows)
        tasks[task] = {
            "source": source,
            "near": result.split.near,
            "inside": result.split.inside,
            "near_frames": result.split.near_frames,
            "inside_frames": result.split.inside_frames,
            "relative_decrease": result.split.relative_decrease,
            "per_layer": list(result.per_layer),
            "profile": [None if np.isnan(v) else float(v) for v in result.profile],
            "normalised": profiles,
        }
        if progress:
            share = profiles.get("share", {}).get("rise")
            share_text = "" if share is None else f", transition share rise {share:+.3f}"
            progress(f"alpha {task}: relative decrease {result.split.relative_decrease:.1%}"
                     f"{share_text}")
    decreases = [t["relative_decrease"] for t in tasks.values()]
    window = settings.profile_window
    return {
        "available": True,
        "stage": final_stage,
        "window": settings.alpha_window,
        "profile_window": window,
        "tasks": tasks,
        "mean_relative_decrease": float(np.mean(decreases)) if decreases else None,
        # every task's transitions together, each frame still normalised within its own skill
        "pooled": {
            name: profile_from_windows(np.concatenate(rows), window).to_json()
            for name, rows in pooled.items()
            if rows
        },
    }


def analyse_run(
    run: RunInfo,
    settings: AnalysisSettings | None = None,
    *,
    drift: bool = True,
    alpha: bool = True,
    progress: Progress | None = None,
) -> dict[str, dict[str, Any]]:
    """Run the chosen analyses; each result is also written to RUN_DIR/analysis/<name>.json."""
    settings = settings or AnalysisSettings()
    missing = [s.index for s in run.stages if not run.checkpoint(s.index).exists()]
    if missing and settings.loader == DEFAULT_LOADER:
        raise EvaluateError(f"{run.path}: the analyses need every checkpoint; missing {missing}")
    policies = Policies(run, settings)
    results: dict[str, dict[str, Any]] = {}
    policies[len(run.stages) - 1]  # load (and import torch) before the thread count is set
    with torch_threads(settings.threads):
        if drift:
            results["drift"] = drift_analysis(run, settings, policies, progress)
            results["anchors"] = anchor_analysis(run, settings, policies, progress)
        if alpha:
            results["alpha"] = alpha_analysis(run, settings, policies, progress)
    for name, result in results.items():
        write_json_atomic(run.analysis_dir / f"{name}.json", result)
    return results
