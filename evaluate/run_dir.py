"""A trainer's run directory, as evaluation reads it.

    RUN_DIR/stages.json               {"stages": [{"index": 0, "tasks": ["lift"], ...}, ...],
                                       "shards": "<path>", "heldout": {task: [episode_id, ...]},
                                       optionally "method", "seed"}
    RUN_DIR/config.yaml               the trainer's resolved config (`method`, `seed` read here)
    RUN_DIR/checkpoints/stage_XX.pt   one checkpoint per finished stage
    RUN_DIR/eval/stage_XX/            what `evaluate_stage` writes (per-task JSON lines, summary);
                                      `sce-eval --work-dir` writes it elsewhere and moves it here
    RUN_DIR/metrics.json              what `evaluate_run` writes
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from evaluate.errors import EvaluateError

STAGES = "stages.json"
CONFIG = "config.yaml"
METRICS = "metrics.json"
EVAL = "eval"


@dataclass(frozen=True)
class Stage:
    index: int
    tasks: tuple[str, ...]


@dataclass(frozen=True)
class RunInfo:
    """The stream of a run: its stages in order, the shards it trained on, held-out demos."""

    path: Path
    stages: tuple[Stage, ...]
    shards: Path | None
    heldout: dict[str, tuple[str, ...]]
    method: str | None
    seed: int | None

    def checkpoint(self, stage: int) -> Path:
        return self.path / "checkpoints" / f"stage_{stage:02d}.pt"

    @property
    def eval_root(self) -> Path:
        return self.path / EVAL

    def eval_dir(self, stage: int, root: Path | None = None) -> Path:
        """Stage `stage`'s episodes under `root` (default: RUN_DIR/eval)."""
        return (root or self.eval_root) / f"stage_{stage:02d}"

    @property
    def analysis_dir(self) -> Path:
        return self.path / "analysis"

    @property
    def plots_dir(self) -> Path:
        return self.path / "plots"

    @property
    def tasks(self) -> list[str]:
        """Every task of the stream, in the order the stages introduce them."""
        order: list[str] = []
        for stage in self.stages:
            order.extend(t for t in stage.tasks if t not in order)
        return order

    def introduced(self) -> dict[str, int]:
        """Task -> the first stage that trains on it."""
        first: dict[str, int] = {}
        for stage in self.stages:
            for task in stage.tasks:
                first.setdefault(task, stage.index)
        return first

    def tasks_seen(self, stage: int) -> list[str]:
        """The tasks introduced up to and including `stage`, in introduction order."""
        return [t for t, s in self.introduced().items() if s <= stage]

    def finished_stages(self) -> list[int]:
        """Stages whose checkpoint exists, in order (a stage still training has none)."""
        return [s.index for s in self.stages if self.checkpoint(s.index).exists()]


def _read_json(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise EvaluateError(f"{path}: not found (is this a run directory?)") from None
    except (OSError, ValueError) as error:
        raise EvaluateError(f"{path}: unreadable JSON: {error}") from error
    if not isinstance(data, dict):
        raise EvaluateError(f"{path}: expected a JSON object")
    return data


def read_config(path: Path) -> dict[str, Any]:
    """RUN_DIR/config.yaml as a mapping ({} when absent)."""
    config = path / CONFIG
    if not config.exists():
        return {}
    try:
        data = yaml.safe_load(config.read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError) as error:
        raise EvaluateError(f"{config}: unreadable YAML: {error}") from error
    return data if isinstance(data, dict) else {}


def _shards_path(run: Path, value: object) -> Path | None:
    """The shards folder; a relative path is tried against the run directory, then as given."""
    if not value:
        return None
    path = Path(str(value))
    if path.is_absolute():
        return path
    beside = run / path
    return beside if beside.exists() else path


def load_run(path: Path) -> RunInfo:
    """Read RUN_DIR's stages.json (and config.yaml for the method and seed)."""
    data = _read_json(path / STAGES)
    raw = data.get("stages")
    if not isinstance(raw, list) or not raw:
        raise EvaluateError(f"{path / STAGES}: 'stages' must be a non-empty list")
    stages = []
    for position, entry in enumerate(raw):
        try:
            index = int(entry.get("index", position))
            tasks = tuple(str(t) for t in entry["tasks"])
        except (AttributeError, KeyError, TypeError, ValueError):
            raise EvaluateError(f"{path / STAGES}: stage {position} needs 'tasks'") from None
        if index != position or not tasks:
            raise EvaluateError(
                f"{path / STAGES}: stage {position} has index {index} and tasks {list(tasks)}; "
                "stages must be numbered 0, 1, ... in order and train on at least one task"
            )
        stages.append(Stage(index, tasks))
    config = read_config(path)
    heldout = {str(t): tuple(str(e) for e in ids) for t, ids in (data.get("heldout") or {}).items()}
    method = config.get("method", data.get("method"))
    seed = config.get("seed", data.get("seed"))
    return RunInfo(
        path=path,
        stages=tuple(stages),
        shards=_shards_path(path, data.get("shards")),
        heldout=heldout,
        method=str(method) if method is not None else None,
        seed=int(seed) if seed is not None else None,
    )
