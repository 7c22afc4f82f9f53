"""A trainer's run directory, as evaluation reads it (the layout: `contract.run_dir`).

`RunInfo` is evaluation's view of a run: its stages in order, the shards it trained on and the
held-out demos (from stages.json), the method and seed (config.yaml first), and where
evaluation writes (`eval/`, `metrics.json`, `analysis/`, `plots/`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from contract import ContractError
from contract.run_dir import CONFIG, Plan, RunDir, Stage
from evaluate.errors import EvaluateError


@dataclass(frozen=True)
class RunInfo:
    """The stream of a run: its stages in order, the shards it trained on, held-out demos."""

    path: Path
    stages: tuple[Stage, ...]
    shards: Path | None
    heldout: dict[str, tuple[str, ...]]
    method: str | None
    seed: int | None

    @property
    def layout(self) -> RunDir:
        return RunDir(self.path)

    def checkpoint(self, stage: int) -> Path:
        return self.layout.stage_checkpoint(stage)

    @property
    def eval_root(self) -> Path:
        return self.layout.eval_root

    def eval_dir(self, stage: int, root: Path | None = None) -> Path:
        """Stage `stage`'s episodes under `root` (default: RUN_DIR/eval)."""
        return self.layout.eval_dir(stage, root)

    @property
    def analysis_dir(self) -> Path:
        return self.layout.analysis_dir

    @property
    def plots_dir(self) -> Path:
        return self.layout.plots_dir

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


def _shards_path(run: Path, value: str) -> Path | None:
    """The shards folder; a relative path is tried against the run directory, then as given."""
    if not value:
        return None
    path = Path(value)
    if path.is_absolute():
        return path
    beside = run / path
    return beside if beside.exists() else path


def load_run(path: Path) -> RunInfo:
    """Read RUN_DIR's stages.json (and config.yaml for the method and seed)."""
    try:
        plan = Plan.load(RunDir(path).plan)
    except ContractError as error:
        raise EvaluateError(str(error)) from error
    config = read_config(path)
    method = config.get("method", plan.method)
    seed = config.get("seed", plan.seed)
    return RunInfo(
        path=path,
        stages=tuple(plan.stages),
        shards=_shards_path(path, plan.shards),
        heldout={task: tuple(ids) for task, ids in plan.heldout.items()},
        method=str(method) if method is not None else None,
        seed=int(seed) if seed is not None else None,
    )
