"""The stage stream: which tasks each stage learns and which episodes it may read.

Stage t sees the demos of its own tasks (minus the held-out ones) and, for methods with replay,
a fixed replay memory of whole demos per earlier task. Both choices are drawn reproducibly from
the seed and keyed on the task id, so they do not change when tasks are appended later.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import yaml

from contract.reader import Shards
from contract.run_dir import Stage
from train.errors import TrainError


def _rng(seed: int, *keys: str) -> np.random.Generator:
    digest = hashlib.sha256("/".join((str(seed), *keys)).encode()).digest()
    return np.random.default_rng(int.from_bytes(digest[:8], "little"))


def read_stages_file(path: Path) -> list[list[str]]:
    """A YAML list of stages, each a task id or a list of task ids (`stages:` key optional)."""
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError) as exc:
        raise TrainError(f"{path}: cannot read stages file: {exc}") from exc
    if isinstance(data, dict):
        data = data.get("stages")
    if not isinstance(data, list) or not data:
        raise TrainError(f"{path}: a stages file is a non-empty list of stages")
    groups = [[str(t)] if isinstance(t, str) else [str(x) for x in t] for t in data]
    seen = [t for g in groups for t in g]
    if len(seen) != len(set(seen)):
        raise TrainError(f"{path}: a task appears in more than one stage")
    return groups


def split_heldout(
    index: Shards, task: str, per_task: int, seed: int
) -> tuple[list[str], list[str]]:
    """(train ids, held-out ids) of one task; at least one demo always stays for training."""
    refs = sorted(index.by_task(task), key=lambda e: (e.source_name, e.episode_id))
    ids = [e.episode_id for e in refs]
    keep = min(per_task, max(0, len(ids) - 1))
    order = _rng(seed, "heldout", task).permutation(len(ids))
    heldout = [ids[i] for i in sorted(order[:keep])]
    held = set(heldout)
    return [i for i in ids if i not in held], heldout


def plan_stages(
    index: Shards,
    groups: list[list[str]],
    replay_per_task: int,
    heldout_per_task: int,
    seed: int,
    done: list[Stage] | None = None,
) -> tuple[list[Stage], dict[str, list[str]]]:
    """Stages for `groups` (after the already `done` ones) and the held-out ids per task."""
    known = set(index.task_order)
    for group in groups:
        for task in group:
            if task not in known:
                raise TrainError(
                    f"{index.root}: task {task!r} is not in the shards "
                    f"({', '.join(index.task_order)})"
                )
    stages = list(done or [])
    trained: dict[str, list[str]] = {}
    heldout: dict[str, list[str]] = {}
    replay: dict[str, list[str]] = {}
    for group in groups:
        for task in group:
            trained[task], heldout[task] = split_heldout(index, task, heldout_per_task, seed)
            order = _rng(seed, "replay", task).permutation(len(trained[task]))
            replay[task] = [trained[task][i] for i in sorted(order[:replay_per_task])]
    earlier = [t for s in stages for t in s.tasks]
    for group in groups[len(stages) :]:
        stage = Stage(
            index=len(stages),
            tasks=tuple(group),
            train=tuple(i for t in group for i in trained[t]),
            replay=tuple(i for t in earlier for i in replay[t]),
        )
        stages.append(stage)
        earlier += group
    return stages, heldout


def default_groups(index: Shards, multitask: bool) -> list[list[str]]:
    """One task per stage in manifest order; multitask learns them all in one stage."""
    tasks = list(index.task_order)
    return [tasks] if multitask else [[t] for t in tasks]
