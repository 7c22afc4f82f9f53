"""The run directory: where a run's config, plan, checkpoints, logs and metrics live.

```
RUN_DIR/
  config.yaml            the resolved TrainConfig
  stages.json            method, shards, the stages (tasks, train and replay episode ids),
                         held-out ids per task, skill base version per stage
  skillbase.json         the skill base the run last trained with (a copy)
  checkpoints/stage_XX.pt  the policy after stage XX; last.pt the resumable in-stage state
  offline/stage_XX.json  offline metrics of every task seen by stage XX
  normalizer/stage_XX.json  the state/action statistics stage XX trained with
  threads.json           the torch thread count chosen at the start (`threads: null`)
  tb/                    TensorBoard logs
```
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from train.errors import TrainError
from train.stream import Stage


def atomic_write_text(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    with open(tmp, "w", encoding="utf-8") as handle:
        handle.write(text)
        handle.flush()
        os.fsync(handle.fileno())
    os.replace(tmp, path)


@dataclass(frozen=True)
class RunDir:
    root: Path

    @property
    def config(self) -> Path:
        return self.root / "config.yaml"

    @property
    def plan(self) -> Path:
        return self.root / "stages.json"

    @property
    def skillbase(self) -> Path:
        return self.root / "skillbase.json"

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
        return self.root / "checkpoints" / f"stage_{stage:02d}.pt"

    def offline_metrics(self, stage: int) -> Path:
        return self.root / "offline" / f"stage_{stage:02d}.json"

    @property
    def threads(self) -> Path:
        """The torch thread count chosen at the run's start (`threads: null`), kept for resumes."""
        return self.root / "threads.json"

    def normalizer(self, stage: int) -> Path:
        """The state/action statistics stage `stage` trained and is evaluated with."""
        return self.root / "normalizer" / f"stage_{stage:02d}.json"

    def completed_stages(self) -> list[int]:
        folder = self.root / "checkpoints"
        if not folder.is_dir():
            return []
        return sorted(int(p.stem[6:]) for p in folder.glob("stage_*.pt"))


@dataclass
class Plan:
    """stages.json: what a run learns, in which order, from which episodes."""

    method: str
    seed: int
    shards: str
    stages: list[Stage]
    heldout: dict[str, list[str]]
    skillbase_versions: dict[int, int]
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
        atomic_write_text(path, json.dumps(self.to_json(), indent=1) + "\n")

    @classmethod
    def load(cls, path: Path) -> Plan:
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
            return cls(
                method=str(data["method"]),
                seed=int(data["seed"]),
                shards=str(data["shards"]),
                stages=[Stage.from_json(s) for s in data["stages"]],
                heldout={k: list(v) for k, v in data["heldout"].items()},
                skillbase_versions={
                    int(s["index"]): int(s["skillbase_version"])
                    for s in data["stages"]
                    if s.get("skillbase_version") is not None
                },
                pretrain=data.get("pretrain"),
            )
        except FileNotFoundError as exc:
            raise TrainError(f"{path}: not a run directory (no stages.json)") from exc
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise TrainError(f"{path}: damaged stages.json ({exc})") from exc
