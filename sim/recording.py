"""Record a demo set: N successful expert demos per task, one file (or bag) per demo.

Layout of the output folder:

    OUT/<task>/<task>_<NNN>.<ext>            the demo (a folder for rosbag2)
    OUT/<task>/<task>_<NNN>.phases.json      the expert's phase labels (ground truth for tests;
                                             the annotator never reads it)
    OUT/recording.json                       the settings and an index of every demo

Attempts use seeds derived from the base seed, the task's position in the suite and the attempt
number, so the output is reproducible; failed attempts are skipped. A rerun on the same folder
resumes: a demo whose file and sidecar both exist is kept.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from tqdm import tqdm

from contract import atomic
from sim.env import checked_state_mode, make_env
from sim.episode import RecordedEpisode
from sim.errors import SimError
from sim.expert_eval import episode_seed
from sim.record import record_episode
from sim.render import RenderMode
from sim.tasks import TASKS, get_task
from sim.writers import FORMATS, WriterOptions, output_name, write_episode

SIDECAR_SUFFIX = ".phases.json"
INDEX_NAME = "recording.json"


@dataclass(frozen=True)
class RecordConfig:
    """What to record. `max_attempts_per_demo` bounds the seeds tried for one kept demo."""

    tasks: tuple[str, ...]
    demos_per_task: int
    fmt: str
    out: Path
    seed: int = 0
    cameras: tuple[str, ...] = ("agentview", "eye_in_hand")
    image_size: int = 84
    render: RenderMode = "cheap"
    writer: WriterOptions = field(default_factory=WriterOptions)
    max_attempts_per_demo: int = 10
    state: str = "robot"

    def __post_init__(self) -> None:
        for task in self.tasks:
            get_task(task)
        if self.fmt not in FORMATS:
            raise SimError(f"unknown format {self.fmt!r}; known: {', '.join(FORMATS)}")
        checked_state_mode(self.state)
        if self.state != "robot" and self.fmt != "hdf5":
            raise SimError(
                f"--state {self.state} is written to hdf5 only (obs/object, robomimic's key); "
                f"got --format {self.fmt}"
            )
        if self.demos_per_task < 1:
            raise SimError(f"--demos-per-task must be >= 1, got {self.demos_per_task}")

    def settings(self) -> dict[str, Any]:
        """The settings that decide the content of a demo (compared on resume)."""
        return {
            "format": self.fmt,
            "seed": self.seed,
            "cameras": list(self.cameras),
            "image_size": self.image_size,
            "render": self.render,
            "writer": asdict(self.writer),
            # Only when it is not the default, so folders recorded before it existed resume.
            **({"state": self.state} if self.state != "robot" else {}),
        }


def _sidecar(episode: RecordedEpisode, attempt: int, settings: dict[str, Any]) -> dict[str, Any]:
    return {
        "task": episode.task,
        "seed": episode.seed,
        "attempt": attempt,
        "frames": episode.length,
        "control_freq": episode.control_freq,
        "phases": episode.phase_segments(),
        "settings": settings,
    }


def _read_sidecar(sidecar: Path) -> dict[str, Any] | None:
    try:
        return dict(json.loads(sidecar.read_text(encoding="utf-8")))
    except (OSError, ValueError, TypeError):
        return None  # half-written or damaged: the demo is recorded again


def _check_settings(out: Path, settings: dict[str, Any]) -> None:
    """Refuse to resume into a folder recorded with other settings (before any work)."""
    for sidecar in sorted(out.glob(f"*/*{SIDECAR_SUFFIX}")):
        meta = _read_sidecar(sidecar)
        if meta is not None and meta.get("settings") != settings:
            raise SimError(
                f"{sidecar}: recorded with other settings ({meta.get('settings')}); "
                "record into another --out folder"
            )


def _existing(sidecar: Path, demo: Path) -> dict[str, Any] | None:
    """The sidecar of a complete earlier demo, None if it must be recorded (again)."""
    if not (sidecar.exists() and demo.exists()):
        return None
    return _read_sidecar(sidecar)


def record_demos(
    config: RecordConfig, progress: Callable[[str], None] | None = None
) -> dict[str, Any]:
    """Record `config`, resuming what a previous run left; returns the index it wrote."""
    config.out.mkdir(parents=True, exist_ok=True)
    settings = config.settings()
    _check_settings(config.out, settings)
    index: dict[str, Any] = {"settings": settings, "tasks": {}, "demos": []}
    suite = list(TASKS)
    bar = tqdm(total=len(config.tasks) * config.demos_per_task, desc="record", unit="demo")
    try:
        for task_id in config.tasks:
            task = get_task(task_id)
            folder = config.out / task.id
            folder.mkdir(exist_ok=True)
            env = make_env(
                task, config.cameras, config.image_size, config.seed, config.render, config.state
            )
            attempt = -1
            try:
                for demo_index in range(config.demos_per_task):
                    stem = f"{task.id}_{demo_index:03d}"
                    demo = folder / output_name(stem, config.fmt)
                    sidecar = folder / f"{stem}{SIDECAR_SUFFIX}"
                    meta = _existing(sidecar, demo)
                    for _ in range(config.max_attempts_per_demo):
                        if meta is not None:
                            break
                        attempt += 1
                        seed = episode_seed(config.seed, suite.index(task.id), attempt)
                        episode = record_episode(env, seed)
                        if episode is None:
                            continue
                        write_episode(episode, demo, config.fmt, config.writer)
                        meta = _sidecar(episode, attempt, settings)
                        atomic.write_text(sidecar, json.dumps(meta, indent=1) + "\n")
                    if meta is None:
                        raise SimError(
                            f"{task.id}: the expert failed {config.max_attempts_per_demo} "
                            f"attempts in a row for demo {demo_index}"
                        )
                    attempt = max(attempt, int(meta["attempt"]))
                    index["demos"].append(
                        {
                            "task": task.id,
                            "path": str(demo.relative_to(config.out)),
                            "phases": str(sidecar.relative_to(config.out)),
                            "seed": meta["seed"],
                            "frames": meta["frames"],
                        }
                    )
                    bar.update(1)
                    if progress:
                        progress(f"{task.id} demo {demo_index}")
            finally:
                env.close()
            index["tasks"][task.id] = {
                "instruction": task.instruction,
                "demos": config.demos_per_task,
                # Seeds tried, failed ones included: the expert's success rate while recording.
                "attempts": attempt + 1,
            }
    finally:
        bar.close()
    atomic.write_text(config.out / INDEX_NAME, json.dumps(index, indent=1) + "\n")
    return index
