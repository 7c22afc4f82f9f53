"""`PolicySpec`: everything needed to rebuild a policy's modules (saved in every checkpoint).

LeRobot-style: configuration here, modeling in `policy.py`. The expert counts are part of the
spec because they grow stage by stage; a checkpoint's spec rebuilds exactly its shapes.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from train.config import ModelConfig, TrainConfig
from train.methods import AdapterKind


@dataclass(frozen=True)
class PolicySpec:
    """Everything that fixes a policy's architecture: the inputs it reads, the model sizes, the
    adapter kind and its growth history; stored in every checkpoint to rebuild it."""

    cameras: tuple[str, ...]
    image_size: int
    state_dim: int
    action_dim: int
    chunk: int
    model: ModelConfig
    adapter: AdapterKind = "none"
    execution: bool = True
    transition: bool = True
    # Experts per growth step (a checkpoint's parameter lists have exactly these chunks).
    skill_chunks: tuple[int, ...] = ()  # execution experts / skill-head outputs (DETE)
    task_chunks: tuple[int, ...] = ()  # task experts (Task-MoE)
    # What each state input is (the shards' layout), so that an evaluator builds an
    # environment observing the same; empty in checkpoints written before it was kept.
    state_names: tuple[str, ...] = ()

    @property
    def skills(self) -> int:
        """Execution experts (skill-head outputs), over every growth step."""
        return sum(self.skill_chunks)

    @property
    def tasks(self) -> int:
        """Task experts, over every growth step."""
        return sum(self.task_chunks)

    @classmethod
    def for_method(
        cls,
        config: TrainConfig,
        cameras: tuple[str, ...],
        image_size: int,
        state_dim: int,
        action_dim: int,
        state_names: tuple[str, ...] = (),
    ) -> PolicySpec:
        """The spec of a fresh policy for `config`'s method: no experts yet,
        they grow stage by stage."""
        preset = config.preset
        return cls(
            cameras=cameras,
            image_size=image_size,
            state_dim=state_dim,
            action_dim=action_dim,
            chunk=config.data.chunk,
            model=config.model,
            adapter=preset.adapter,
            execution=preset.execution,
            transition=preset.transition,
            state_names=state_names,
        )

    def to_json(self) -> dict[str, Any]:
        """The spec as plain JSON values (tuples as lists, the language path as
        a string), as checkpoints store it."""
        data = dataclasses.asdict(self)
        data["cameras"] = list(self.cameras)
        data["skill_chunks"] = list(self.skill_chunks)
        data["task_chunks"] = list(self.task_chunks)
        data["state_names"] = list(self.state_names)
        model = data["model"]
        model["language_path"] = str(model["language_path"]) if model["language_path"] else None
        return data

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> PolicySpec:
        """The spec `to_json` wrote; one without `state_names` reads as ()."""
        from pathlib import Path

        model = dict(data["model"])
        if model.get("language_path"):
            model["language_path"] = Path(model["language_path"])
        fields = {
            **data,
            "cameras": tuple(data["cameras"]),
            "skill_chunks": tuple(int(n) for n in data["skill_chunks"]),
            "task_chunks": tuple(int(n) for n in data["task_chunks"]),
            "state_names": tuple(str(n) for n in data.get("state_names", ())),
            "model": ModelConfig(**model),
        }
        return cls(**fields)
