"""What each continual-learning method is: a preset of explicit fields, decoded here only.

Every other module reads these fields (`TrainConfig.preset`), never the method's name, so a new
method or ablation is one more entry in `PRESETS`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

AdapterKind = Literal["none", "dete", "task-moe"]


@dataclass(frozen=True)
class MethodPreset:
    """replay: earlier tasks' replay demos join every later stage (paper Sec. 4.1: 5 per task);
    adapter: the experts beside the decoder blocks ("none": the backbone alone);
    execution / transition: DETE's two branches (the w/o EEB and w/o TEB ablations drop one);
    shared_skills: a skill is the skill base's, shared by every task that uses it (False: the
        w/o CSG ablation, a skill per task and segment position, so no expert is shared);
    single_stage: every task in one stage with the whole stream's update budget (the multitask
        upper bound)."""

    replay: bool
    adapter: AdapterKind = "none"
    execution: bool = True
    transition: bool = True
    shared_skills: bool = True
    single_stage: bool = False


PRESETS: dict[str, MethodPreset] = {
    "sequential": MethodPreset(replay=False),
    "er": MethodPreset(replay=True),
    "task-moe": MethodPreset(replay=True, adapter="task-moe"),
    "sce": MethodPreset(replay=True, adapter="dete"),
    "sce-no-csg": MethodPreset(replay=True, adapter="dete", shared_skills=False),
    "sce-no-teb": MethodPreset(replay=True, adapter="dete", transition=False),
    "sce-no-eeb": MethodPreset(replay=True, adapter="dete", execution=False),
    "multitask": MethodPreset(replay=False, single_stage=True),
}
