"""`TrainConfig`: every setting of one `sce-train` run, loadable from YAML, saved in the run.

The YAML file (`--config`) has one section per concern; `--set section.field=value` and the
dedicated CLI flags override single fields:

```yaml
method: sce
data: {chunk: 8, replay_per_task: 5, heldout_per_task: 2}
model: {hidden: 128, layers: 4, adapter_dim: 32}
optim: {steps_per_stage: 2000, batch_size: 64, lr: 3.0e-4}
```
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, get_args

import yaml

from train.errors import TrainError
from train.methods import PRESETS, MethodPreset
from train.normalize import BOUNDED_MIN_STD, MIN_STD

Method = Literal[
    "sequential", "er", "task-moe", "sce", "sce-no-csg", "sce-no-teb", "sce-no-eeb", "multitask"
]
METHODS: tuple[str, ...] = tuple(PRESETS)
Trainable = Literal["all", "adapters", "adapters+language"]
NormalizerFit = Literal["first-states", "first", "fixed", "per-stage"]
TrainRouting = Literal["label", "predicted", "schedule"]


@dataclass(frozen=True)
class DataConfig:
    """What a stage reads and how samples are cut.

    chunk: H, the action-chunk length (the episode's end is padded and masked).
    replay_per_task: whole demos kept per earlier task (methods with replay).
    heldout_per_task: demos per task never trained on (offline metrics, drift analysis).
    image_size: side the frames are resized to (None: as stored).
    cameras: cameras the policy sees (None: every camera of the shards).
    augment_shift: random-shift augmentation in pixels (0: off, the default: measured best on
    the simulated suite, docs/TRAINING.md).
    cache_frames_mb: decoded frames are kept in memory up to this size.
    workers: DataLoader worker processes decoding JPEGs (0: in the training process).
    normalizer: how states and actions are scaled, the same at every stage for every method.
        "first-states" (the default) fits the states' mean and std once, on the first data the
        policy trains on (the pretraining corpus, else stage 1), and keeps them, and leaves the
        actions in the controller's fixed bounds ([-1, 1]); "first" fits the actions that way
        too; "fixed" keeps the stored units (SI states, actions in [-1, 1]); "per-stage" refits
        both on each stage's data (current tasks + replay), the older behaviour. Actions not
        in [-1, 1] (absolute joint targets) want "first". docs/TRAINING.md has the measurement
        behind the default.
    min_std: the least std a fitted dimension gets. A dimension the first task holds still
        (lift's gripper rotation) reaches later tasks enlarged by up to 1/min_std.
    bounded_min_std: the least std of a fitted state dimension whose range is known in advance
        (quaternion components, gripper opening, joint angles: `contract.layout.bounded_state`);
        positions keep `min_std`. Set it to `min_std` for the floor of every dimension alike.
    """

    chunk: int = 8
    replay_per_task: int = 5
    heldout_per_task: int = 2
    image_size: int | None = None
    cameras: tuple[str, ...] | None = None
    augment_shift: int = 0
    cache_frames_mb: int = 2048
    workers: int = 0
    normalizer: NormalizerFit = "first-states"
    min_std: float = MIN_STD
    bounded_min_std: float = BOUNDED_MIN_STD

    def __post_init__(self) -> None:
        if self.normalizer not in get_args(NormalizerFit):
            choices = ", ".join(get_args(NormalizerFit))
            raise TrainError(f"data.normalizer must be one of {choices}, got {self.normalizer!r}")
        if not self.min_std > 0:
            raise TrainError(f"data.min_std must be > 0, got {self.min_std}")
        if not self.bounded_min_std > 0:
            raise TrainError(f"data.bounded_min_std must be > 0, got {self.bounded_min_std}")
        if self.chunk < 1:
            raise TrainError(f"data.chunk must be >= 1, got {self.chunk}")
        if self.replay_per_task < 0 or self.heldout_per_task < 0:
            raise TrainError("data.replay_per_task and data.heldout_per_task must be >= 0")


@dataclass(frozen=True)
class ModelConfig:
    """The policy's sizes (LeRobot-style configuration; `train/model/` holds the modeling).

    hidden: width of the condition and decoder tokens; layers: decoder blocks.
    vision_channels: channels of the small CNN; language: "learned" (token embedding) or
    "frozen" (a sentence-embedding model from `language_path`, never trained).
    adapter_dim: bottleneck width of every adapter (DETE experts and Task-MoE experts alike).
    transition_experts: N, the transition expert pool of Eq. (5).
    flow_steps: Euler steps of the flow-matching sampler at inference.
    execution_routing: how inference picks the execution expert: "hard", the argmax of p
    (Eq. 3), or "soft", the p-weighted sum of all execution experts.
    train_routing: which execution expert a training sample goes through: "label", the
        annotated skill (teacher forcing); "predicted", the argmax of the skill head's p, as at
        inference; "schedule", per sample the label with a probability that falls linearly from
        1 at a stage's first step to 0 at its last (scheduled sampling), else the prediction.
    detach_skill_probs: stop the flow loss's gradient at p where DETE reads it (W_p p of Eq. 4
        and soft routing), so that only lambda L_skill trains the skill head.
    """

    hidden: int = 128
    layers: int = 4
    heads: int = 4
    vision_channels: int = 32
    language: Literal["learned", "frozen"] = "learned"
    language_path: Path | None = None
    adapter_dim: int = 32
    transition_experts: int = 4
    flow_steps: int = 10
    execution_routing: Literal["hard", "soft"] = "hard"
    train_routing: TrainRouting = "label"
    detach_skill_probs: bool = False

    def __post_init__(self) -> None:
        if self.train_routing not in get_args(TrainRouting):
            choices = ", ".join(get_args(TrainRouting))
            raise TrainError(
                f"model.train_routing must be one of {choices}, got {self.train_routing!r}"
            )
        if self.execution_routing not in ("hard", "soft"):
            raise TrainError(
                f"model.execution_routing must be hard or soft, got {self.execution_routing!r}"
            )
        if self.hidden % self.heads:
            raise TrainError(f"model.hidden ({self.hidden}) must divide by heads ({self.heads})")
        if self.language == "frozen" and self.language_path is None:
            raise TrainError("model.language=frozen needs model.language_path (a local folder)")


@dataclass(frozen=True)
class OptimConfig:
    """The update budget and optimiser, the same for every method.

    steps_per_stage: optimiser updates per stage (multitask: this times the number of stages).
    skill_weight: lambda of the objective L = L_flow + lambda L_skill (Sec. 3.5).
    trainable: after the first stage, train "all" parameters (the default: every method trains
        the same parameters, as the paper's shared protocol, Sec. 4.1), only the "adapters" and
        heads, or "adapters+language": those and the learned language encoder. Methods without
        adapters train everything whatever this says.
    trunk_lr_scale: after the first stage, the learning rate of every parameter outside the
        adapters and the skill head is lr times this (1: the same rate; e.g. 0.1 lets the trunk
        move slowly while new experts learn at the full rate). Applies to every method.
    checkpoint_every: steps between resumable checkpoints inside a stage.
    """

    steps_per_stage: int = 2000
    batch_size: int = 64
    lr: float = 3e-4
    weight_decay: float = 1e-4
    warmup_steps: int = 100
    skill_weight: float = 0.1
    trainable: Trainable = "all"
    trunk_lr_scale: float = 1.0
    grad_clip: float = 1.0
    checkpoint_every: int = 250
    log_every: int = 25

    def __post_init__(self) -> None:
        if self.steps_per_stage < 1 or self.batch_size < 1:
            raise TrainError("optim.steps_per_stage and optim.batch_size must be >= 1")
        if self.trainable not in get_args(Trainable):
            choices = ", ".join(get_args(Trainable))
            raise TrainError(f"optim.trainable must be one of {choices}, got {self.trainable!r}")
        if not 0 <= self.trunk_lr_scale <= 1:
            raise TrainError(f"optim.trunk_lr_scale must be in [0, 1], got {self.trunk_lr_scale}")


@dataclass(frozen=True)
class TrainConfig:
    """The resolved settings of a run (saved as RUN_DIR/config.yaml).

    threads: torch intra-op threads per training process. None (the default) takes the cores
    that are idle when training starts, less the DataLoader workers (`train.cores`); a number is
    capped at the cores the process may use.
    """

    method: Method = "sce"
    seed: int = 0
    device: str = "auto"
    threads: int | None = None
    data: DataConfig = field(default_factory=DataConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise TrainError(f"unknown method {self.method!r}; choose one of {', '.join(METHODS)}")

    def to_json(self) -> dict[str, Any]:
        """The config as plain JSON values (paths as strings, tuples as lists)."""
        return _plain(dataclasses.asdict(self))

    @property
    def preset(self) -> MethodPreset:
        """What the method is (`train.methods`): the only place its name is decoded."""
        return PRESETS[self.method]


_SECTIONS: dict[str, type] = {"data": DataConfig, "model": ModelConfig, "optim": OptimConfig}


def _plain(value: Any) -> Any:
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, tuple | list):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    return value


def _coerce(cls: type, name: str, value: Any) -> Any:
    """Turn YAML/CLI values into the field's type (tuples, paths, numbers from strings)."""
    hint = {f.name: f.type for f in dataclasses.fields(cls)}[name]
    text = str(hint)
    if value is None:
        return None
    if "tuple" in text:
        if isinstance(value, str):
            value = [v for v in value.split(",") if v]
        return tuple(str(v) for v in value)
    if "Path" in text:
        return Path(value)
    if isinstance(value, str):
        if text.startswith("int"):
            return int(value)
        if text.startswith("float"):
            return float(value)
        if text.startswith("bool"):
            return value.lower() in ("1", "true", "yes")
        if "int" in text and value.lower() != "none":
            return int(value)
        if value.lower() == "none":
            return None
    if text.startswith("float") and isinstance(value, int):
        return float(value)
    return value


def config_from_dict(data: dict[str, Any]) -> TrainConfig:
    """Build a config from a nested dict (a YAML document), rejecting unknown keys."""
    top = {f.name for f in dataclasses.fields(TrainConfig)}
    unknown = set(data) - top
    if unknown:
        raise TrainError(f"unknown config keys: {', '.join(sorted(unknown))}")
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        if key in _SECTIONS:
            cls = _SECTIONS[key]
            names = {f.name for f in dataclasses.fields(cls)}
            bad = set(value or {}) - names
            if bad:
                raise TrainError(f"unknown keys in {key}: {', '.join(sorted(bad))}")
            kwargs[key] = cls(**{k: _coerce(cls, k, v) for k, v in (value or {}).items()})
        else:
            kwargs[key] = _coerce(TrainConfig, key, value)
    return TrainConfig(**kwargs)


def override(config: TrainConfig, assignments: list[str]) -> TrainConfig:
    """Apply `section.field=value` (or `field=value` for top-level fields) overrides."""
    data = config.to_json()
    for item in assignments:
        if "=" not in item:
            raise TrainError(f"override {item!r} is not of the form key=value")
        key, raw = item.split("=", 1)
        value: Any = yaml.safe_load(raw) if raw else None
        parts = key.split(".")
        if len(parts) == 1:
            data[parts[0]] = value
        elif len(parts) == 2 and parts[0] in _SECTIONS:
            data.setdefault(parts[0], {})[parts[1]] = value
        else:
            raise TrainError(f"unknown config key {key!r}")
    return config_from_dict(data)


def load_config(path: Path | None, section: str | None = None) -> TrainConfig:
    """The config of a YAML file (None: the defaults); `section` picks one top-level key, so
    DVC's `params.yaml` can hold the trainer's config beside the other stages' settings."""
    if path is None:
        return TrainConfig()
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8")) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise TrainError(f"{path}: cannot read config: {exc}") from exc
    if section is not None:
        if not isinstance(data, dict) or not isinstance(data.get(section), dict):
            raise TrainError(f"{path}: no mapping {section!r} in the config file")
        data = data[section]
    if not isinstance(data, dict):
        raise TrainError(f"{path}: a config must be a mapping")
    try:
        return config_from_dict(data)
    except TrainError as exc:
        raise TrainError(f"{path}: {exc}") from exc


def dump_config(config: TrainConfig) -> str:
    """The config as YAML, keys in field order (`load_config` reads it back)."""
    return yaml.safe_dump(config.to_json(), sort_keys=False)
