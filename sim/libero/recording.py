"""Record LIBERO demos: the scripted experts over the tasks' fixed initial states, one file per
task in LIBERO's own HDF5 layout (`sim.libero.dataset`).

Layout of the output folder (the official datasets' names, so the files can be swapped):

    OUT/<libero suite>/<task name>_demo.hdf5          e.g. libero_goal/turn_on_the_stove_demo.hdf5
    OUT/<libero suite>/<task name>_demo.phases.json   the expert's phase labels per demo (ground
                                                      truth for tests; the annotator never reads it)
    OUT/recording.json                                the settings and an index of every file

Demo i comes from the i-th successful fixed initial state, trying states `first_state`,
`first_state + 1`, ... (LIBERO's protocol: seed, reset, `set_init_state`, wait steps); the
expert's noise is seeded by the state index, so a state always gives the same demo. A rerun
keeps a task's file when it was recorded with the same settings.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tqdm import tqdm

from sim.env import CONTROL_FREQ
from sim.errors import SimError
from sim.libero.dataset import LiberoFileHeader, libero_dataset, read_settings
from sim.libero.env import LiberoEnv, bddl_path, make_libero_env
from sim.libero.experts import EXPERT_TASKS, make_libero_expert
from sim.libero.suites import INIT_STATES_PER_TASK, LiberoTaskSpec, get_libero_task, suite_tasks
from sim.model_xml import portable_path
from sim.observation import CAMERAS
from sim.record import record_episode
from sim.render import RenderMode
from sim.writers.atomic import atomic_output

INDEX_NAME = "recording.json"
SIDECAR_SUFFIX = ".phases.json"


def parse_libero_tasks(text: str) -> tuple[str, ...]:
    """Task ids from `libero-goal:8,libero-goal.turn-on-the-stove` or a suite name.

    A suite name (`libero-goal`) stands for its tasks that have a scripted expert.
    """
    ids: list[str] = []
    for part in (p.strip() for p in text.split(",")):
        if not part:
            continue
        if part in ("libero-goal", "libero-long"):
            ids += [s.id for s in suite_tasks(part) if s.id in EXPERT_TASKS]
        else:
            ids.append(get_libero_task(part).id)
    if not ids:
        raise SimError(f"no LIBERO task with a scripted expert in {text!r}")
    return tuple(dict.fromkeys(ids))


@dataclass(frozen=True)
class LiberoRecordConfig:
    """What to record: `demos_per_task` demos per task from fixed states `first_state`...

    image_size: square side in pixels (LIBERO's datasets use 128).
    """

    tasks: tuple[str, ...]
    out: Path
    demos_per_task: int = INIT_STATES_PER_TASK
    first_state: int = 0
    cameras: tuple[str, ...] = ("agentview", "eye_in_hand")
    image_size: int = 128
    render: RenderMode = "cheap"

    def __post_init__(self) -> None:
        for task in self.tasks:
            if get_libero_task(task).id not in EXPERT_TASKS:
                raise SimError(f"no scripted expert for LIBERO task {task!r}")
        if not 1 <= self.demos_per_task <= INIT_STATES_PER_TASK:
            raise SimError(
                f"--demos-per-task must be within 1..{INIT_STATES_PER_TASK}, "
                f"got {self.demos_per_task}"
            )
        if not 0 <= self.first_state < INIT_STATES_PER_TASK:
            raise SimError(
                f"--first-state must be within 0..{INIT_STATES_PER_TASK - 1}, "
                f"got {self.first_state}"
            )
        unknown = [c for c in self.cameras if c not in CAMERAS]
        if unknown:
            raise SimError(f"unknown camera(s) {unknown}; known: {', '.join(CAMERAS)}")

    def settings(self) -> dict[str, Any]:
        """What decides a file's content (compared on resume)."""
        return {
            "demos_per_task": self.demos_per_task,
            "first_state": self.first_state,
            "cameras": list(self.cameras),
            "image_size": self.image_size,
            "render": self.render,
        }

    def path(self, task: LiberoTaskSpec) -> Path:
        return self.out / task.libero_suite / f"{task.name}_demo.hdf5"


def _header(env: LiberoEnv, config: LiberoRecordConfig) -> LiberoFileHeader:
    """The `data` attributes LIBERO's `create_dataset.py` writes, for this environment."""
    from libero.libero.envs.bddl_utils import get_problem_info
    from robosuite import load_controller_config

    bddl = bddl_path(env.task)
    env_kwargs = {
        "robots": ["Panda"],
        "controller_configs": load_controller_config(default_controller="OSC_POSE"),
        "bddl_file_name": portable_path(str(bddl)),  # libero/...: the same on every install
        "has_renderer": False,
        "has_offscreen_renderer": True,
        "ignore_done": True,
        "use_camera_obs": bool(config.cameras),
        "camera_depths": False,
        "camera_names": [CAMERAS[c] for c in config.cameras],
        "reward_shaping": True,
        "control_freq": CONTROL_FREQ,
        "camera_heights": config.image_size,
        "camera_widths": config.image_size,
    }
    return LiberoFileHeader(
        task=env.task.id,
        env_name=env.task.env_name,
        bddl_file=portable_path(str(bddl)),
        bddl_content=bddl.read_text(encoding="utf-8"),
        problem_info=dict(get_problem_info(str(bddl))),
        env_kwargs=env_kwargs,
        settings=config.settings(),
    )


def _write_json(path: Path, value: Any) -> None:
    with atomic_output(path) as tmp:
        tmp.write_text(json.dumps(value, indent=1) + "\n", encoding="utf-8")


def _record_task(
    task: LiberoTaskSpec, config: LiberoRecordConfig, bar: tqdm
) -> dict[str, Any]:
    """Record one task's file and its phase sidecar; returns the task's index entry."""
    path = config.path(task)
    env = make_libero_env(task, config.cameras, config.image_size, render=config.render)
    failed: list[int] = []
    demos: list[dict[str, Any]] = []
    start = time.perf_counter()
    try:
        with libero_dataset(path, _header(env, config)) as writer:
            for index in range(config.first_state, INIT_STATES_PER_TASK):
                if len(demos) == config.demos_per_task:
                    break
                episode = record_episode(env, index, make_libero_expert(task.id))
                if episode is None:
                    failed.append(index)
                    continue
                key = writer.add(episode, index)
                demos.append(
                    {
                        "key": key,
                        "init_index": index,
                        "frames": episode.length,
                        "phases": episode.phase_segments(),
                    }
                )
                bar.update(1)
            if not demos:
                raise SimError(
                    f"{task.id}: the expert failed from every fixed initial state tried "
                    f"({config.first_state}-{INIT_STATES_PER_TASK - 1})"
                )
    finally:
        env.close()
    _write_json(
        path.with_name(path.stem + SIDECAR_SUFFIX),
        {"task": task.id, "settings": config.settings(), "demos": demos},
    )
    return {
        "path": str(path.relative_to(config.out)),
        "instruction": task.instruction,
        "demos": len(demos),
        "frames": sum(d["frames"] for d in demos),
        "failed_states": failed,
        "seconds": round(time.perf_counter() - start, 1),
    }


def _previous_index(path: Path, settings: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """The task entries of an earlier run's index with the same settings ({} otherwise)."""
    try:
        previous = json.loads(path.read_text(encoding="utf-8"))
        return dict(previous["tasks"]) if previous.get("settings") == settings else {}
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return {}


def record_libero(
    config: LiberoRecordConfig, progress: Callable[[str], None] | None = None
) -> dict[str, Any]:
    """Record every task of `config` (keeping files already recorded alike); returns the index.

    Raises SimError before any work if a task's existing file was recorded with other settings.
    """
    settings = config.settings()
    specs = [get_libero_task(t) for t in config.tasks]
    kept = _previous_index(config.out / INDEX_NAME, settings)
    todo: list[LiberoTaskSpec] = []
    for spec in specs:
        path = config.path(spec)
        if not path.exists():
            todo.append(spec)
            continue
        existing = read_settings(path)
        if existing != settings:
            raise SimError(
                f"{path}: recorded with other settings ({existing}); "
                "record into another --out folder"
            )
        if spec.id not in kept:
            todo.append(spec)  # complete file but no index entry: recorded again
    # Tasks recorded into the folder by earlier runs stay in the index.
    index: dict[str, Any] = {"settings": settings, "tasks": dict(kept)}
    bar = tqdm(total=len(todo) * config.demos_per_task, desc="libero-record", unit="demo")
    try:
        for spec in specs:
            if spec in todo:
                (config.out / spec.libero_suite).mkdir(parents=True, exist_ok=True)
                index["tasks"][spec.id] = _record_task(spec, config, bar)
            else:
                index["tasks"][spec.id] = kept[spec.id]
            if progress:
                progress(f"{spec.id}: {index['tasks'][spec.id]['demos']} demos")
    finally:
        bar.close()
    _write_json(config.out / INDEX_NAME, index)
    return index
