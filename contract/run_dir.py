"""The run directory: what a training run writes and evaluation reads back.

```
RUN_DIR/
  config.yaml            the resolved training config
  stages.json            method, seed, shards, the stages (tasks, train and replay episode ids,
                         skill base version), held-out ids per task, pretraining
  skillbase.json         the skill base the run last trained with (a copy)
  checkpoints/stage_XX.pt  the policy after stage XX; last.pt the resumable in-stage state
  offline/stage_XX.json  offline metrics of every task seen by stage XX
  normalizer/stage_XX.json  the state/action statistics stage XX trained with
  threads.json           the torch thread count chosen at the start (`threads: null`)
  tb/                    TensorBoard logs
  eval/stage_XX/         what evaluation stores per stage (episodes, summary)
  metrics.json           R and the continual-learning metrics
  analysis/, plots/      the analyses and figures of evaluation
```

`train/` writes everything above `eval/`, `evaluate/` the rest; both name the paths through
`RunDir`, and the stream of stages through `Plan`.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from contract import atomic
from contract.errors import ContractError
from contract.manifest import SKILLBASE_COPY

STAGES = "stages.json"
CONFIG = "config.yaml"
METRICS = "metrics.json"
EVAL = "eval"


@dataclass(frozen=True)
class Stage:
    """One stage of a stream: the tasks it learns, the episode ids it trains on (its tasks'
    demos minus the held-out ones) and those it replays from earlier tasks."""

    index: int
    tasks: tuple[str, ...]
    train: tuple[str, ...] = ()
    replay: tuple[str, ...] = ()

    def episodes(self) -> tuple[str, ...]:
        return self.train + self.replay

    def to_json(self) -> dict[str, Any]:
        return {
            "index": self.index,
            "tasks": list(self.tasks),
            "train": list(self.train),
            "replay": list(self.replay),
        }

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> Stage:
        return cls(
            index=int(data["index"]),
            tasks=tuple(str(t) for t in data["tasks"]),
            train=tuple(str(e) for e in data.get("train", ())),
            replay=tuple(str(e) for e in data.get("replay", ())),
        )


def _stage_name(stage: int) -> str:
    return f"stage_{stage:02d}"


@dataclass(frozen=True)
class RunDir:
    """The paths of run directory `root`."""

    root: Path

    @property
    def config(self) -> Path:
        return self.root / CONFIG

    @property
    def plan(self) -> Path:
        return self.root / STAGES

    @property
    def skillbase(self) -> Path:
        return self.root / SKILLBASE_COPY

    @property
    def tensorboard(self) -> Path:
        return self.root / "tb"

    @property
    def last(self) -> Path:
        return self.root / "checkpoints" / "last.pt"

    @property
    def pretrain(self) -> Path:
        return self.root / "checkpoints" / "pretrain.pt"

    def stage_checkpoint(self, stage: int) -> Path:
        return self.root / "checkpoints" / f"{_stage_name(stage)}.pt"

    def offline_metrics(self, stage: int) -> Path:
        return self.root / "offline" / f"{_stage_name(stage)}.json"

    @property
    def threads(self) -> Path:
        """The torch thread count chosen at the run's start (`threads: null`), kept for resumes."""
        return self.root / "threads.json"

    def normalizer(self, stage: int) -> Path:
        """The state/action statistics stage `stage` trained and is evaluated with."""
        return self.root / "normalizer" / f"{_stage_name(stage)}.json"

    def completed_stages(self) -> list[int]:
        folder = self.root / "checkpoints"
        if not folder.is_dir():
            return []
        return sorted(int(p.stem[6:]) for p in folder.glob("stage_*.pt"))

    @property
    def metrics(self) -> Path:
        return self.root / METRICS

    @property
    def eval_root(self) -> Path:
        return self.root / EVAL

    def eval_dir(self, stage: int, root: Path | None = None) -> Path:
        """Stage `stage`'s evaluation under `root` (default: RUN_DIR/eval)."""
        return (root or self.eval_root) / _stage_name(stage)

    @property
    def analysis_dir(self) -> Path:
        return self.root / "analysis"

    @property
    def plots_dir(self) -> Path:
        return self.root / "plots"


@dataclass
class Plan:
    """stages.json: what a run learns, in which order, from which episodes. method and seed are
    None in a hand-written stages.json without them (evaluation then reads config.yaml)."""

    method: str | None
    seed: int | None
    shards: str
    stages: list[Stage]
    heldout: dict[str, list[str]]
    skillbase_versions: dict[int, int] = field(default_factory=dict)
    pretrain: dict[str, Any] | None = None

    def to_json(self) -> dict[str, Any]:
        return {
            "method": self.method,
            "seed": self.seed,
            "shards": self.shards,
            "stages": [
                {**s.to_json(), "skillbase_version": self.skillbase_versions.get(s.index)}
                for s in self.stages
            ],
            "heldout": self.heldout,
            "pretrain": self.pretrain,
        }

    def save(self, path: Path) -> None:
        atomic.write_text(path, json.dumps(self.to_json(), indent=1) + "\n")

    @classmethod
    def load(cls, path: Path) -> Plan:
        """Read stages.json at `path`; `ContractError` naming it when it is missing or damaged.
        The stages must be numbered 0, 1, ... in order, each with at least one task."""
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError as exc:
            raise ContractError(f"{path}: not found (not a run directory?)") from exc
        except (OSError, ValueError) as exc:
            raise ContractError(f"{path}: unreadable JSON ({exc})") from exc
        if not isinstance(data, dict):
            raise ContractError(f"{path}: expected a JSON object")
        raw = data.get("stages")
        if not isinstance(raw, list) or not raw:
            raise ContractError(f"{path}: 'stages' must be a non-empty list")
        stages = [_stage(path, position, entry) for position, entry in enumerate(raw)]
        try:
            return cls(
                method=None if data.get("method") is None else str(data["method"]),
                seed=None if data.get("seed") is None else int(data["seed"]),
                shards=str(data.get("shards") or ""),
                stages=stages,
                heldout={
                    str(k): [str(e) for e in v] for k, v in (data.get("heldout") or {}).items()
                },
                skillbase_versions={
                    int(s["index"]): int(s["skillbase_version"])
                    for s in raw
                    if s.get("skillbase_version") is not None
                },
                pretrain=data.get("pretrain"),
            )
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise ContractError(f"{path}: damaged stages.json ({exc})") from exc


def _stage(path: Path, position: int, entry: Any) -> Stage:
    try:
        stage = Stage.from_json({"index": position, **entry})
    except (KeyError, TypeError, ValueError):
        raise ContractError(f"{path}: stage {position} needs 'tasks'") from None
    if stage.index != position or not stage.tasks:
        raise ContractError(
            f"{path}: stage {position} has index {stage.index} and tasks {list(stage.tasks)}; "
            "stages must be numbered 0, 1, ... in order and train on at least one task"
        )
    return stage
