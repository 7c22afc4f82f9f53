"""The topic map: which stream (topic, message field, feature slice) plays which role.

A YAML file, every key optional; what it leaves out is autodetected by message type:

```yaml
reference: agentview        # camera that sets the clock (default: the first camera)
sync_rate: null             # Hz; resample onto a fixed rate instead of a camera
staleness: {default: 0.15, /robot/action: 0.1}   # as-of windows (s), per topic
cameras:
  agentview: {topic: /camera/agentview/image_raw}
eef_pose: {topic: /robot/eef_pose}
joints: {topic: /robot/joint_states, names: [panda_joint1, panda_joint2]}
gripper: {topic: /robot/joint_states, names: [panda_finger_joint1, panda_finger_joint2],
          mode: fingers, range: [0.0, 0.08]}
action: {topic: /robot/action}
instruction: {topic: /task/instruction}   # or {text: "open the drawer"}
task: {text: open-drawer}
```

For LeRobot datasets `topic` names a feature (`observation.state`) and `index: [start, stop]`
the slice of its vector that holds the role.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from annotate.errors import AnnotateError
from annotate.readers.gripper import GripperSpec

ROLES = ("cameras", "eef_pose", "joints", "gripper", "action", "instruction", "task")
REQUIRED_ROLES = ("eef_pose", "gripper", "action")


@dataclass(frozen=True)
class RoleMap:
    """Where one role comes from. Only `topic` or `text` is needed; the rest narrows it."""

    topic: str | None = None
    field: str | None = None  # dotted message field, e.g. "pose" or "position"
    names: tuple[str, ...] | None = None  # joint names to pick from a JointState
    index: tuple[int, int] | None = None  # [start, stop) slice of a vector feature
    text: str | None = None  # a constant instead of a stream (instruction, task)


@dataclass(frozen=True)
class TopicMap:
    """A parsed topic map (see the module docstring); an empty one means autodetect all."""

    cameras: dict[str, RoleMap] = field(default_factory=dict)
    eef_pose: RoleMap | None = None
    joints: RoleMap | None = None
    gripper: RoleMap | None = None
    gripper_spec: GripperSpec | None = None
    action: RoleMap | None = None
    instruction: RoleMap | None = None
    task: RoleMap | None = None
    reference: str | None = None
    sync_rate: float | None = None
    staleness: dict[str, float] = field(default_factory=dict)
    default_staleness: float | None = None


def _role(path: Path, name: str, raw: Any) -> RoleMap:
    if isinstance(raw, str):
        return RoleMap(topic=raw)
    if not isinstance(raw, dict):
        raise AnnotateError(f"{path}: {name} must be a topic name or a mapping")
    unknown = set(raw) - {"topic", "field", "names", "index", "text", "mode", "range"}
    if unknown:
        raise AnnotateError(f"{path}: {name} has unknown keys {sorted(unknown)}")
    index = raw.get("index")
    if index is not None and (len(index) != 2 or not all(isinstance(i, int) for i in index)):
        raise AnnotateError(f"{path}: {name}.index must be [start, stop]")
    names = raw.get("names")
    return RoleMap(
        topic=raw.get("topic"),
        field=raw.get("field"),
        names=tuple(str(n) for n in names) if names is not None else None,
        index=(int(index[0]), int(index[1])) if index is not None else None,
        text=raw.get("text"),
    )


def _gripper_spec(path: Path, raw: Any) -> GripperSpec | None:
    if not isinstance(raw, dict) or not ({"mode", "range"} & set(raw)):
        return None
    mode = raw.get("mode", "fingers")
    if mode not in ("fingers", "width", "command"):
        raise AnnotateError(f"{path}: gripper.mode must be fingers, width or command")
    span = raw.get("range")
    if span is not None and (len(span) != 2 or float(span[0]) == float(span[1])):
        raise AnnotateError(f"{path}: gripper.range must be [closed, open] with closed != open")
    return GripperSpec(mode=mode, range=(float(span[0]), float(span[1])) if span else None)


def parse_topic_map(data: dict[str, Any], path: Path = Path("<topic map>")) -> TopicMap:
    """Validate a loaded YAML mapping into a `TopicMap`; one-line `AnnotateError` otherwise."""
    known = {*ROLES, "reference", "sync_rate", "staleness"}
    unknown = set(data) - known
    if unknown:
        raise AnnotateError(f"{path}: unknown keys {sorted(unknown)}; known: {sorted(known)}")
    cameras_raw = data.get("cameras") or {}
    if not isinstance(cameras_raw, dict):
        raise AnnotateError(f"{path}: cameras must map camera names to topics")
    staleness_raw = data.get("staleness") or {}
    if isinstance(staleness_raw, int | float):
        staleness_raw = {"default": staleness_raw}
    try:
        staleness = {str(k): float(v) for k, v in staleness_raw.items()}
        sync_rate = float(data["sync_rate"]) if data.get("sync_rate") is not None else None
    except (TypeError, ValueError, AttributeError) as err:
        raise AnnotateError(f"{path}: staleness and sync_rate must be numbers ({err})") from err
    if any(v <= 0 for v in staleness.values()) or (sync_rate is not None and sync_rate <= 0):
        raise AnnotateError(f"{path}: staleness and sync_rate must be positive")

    def optional(name: str) -> RoleMap | None:
        return _role(path, name, data[name]) if data.get(name) is not None else None

    return TopicMap(
        cameras={str(k): _role(path, f"cameras.{k}", v) for k, v in cameras_raw.items()},
        eef_pose=optional("eef_pose"),
        joints=optional("joints"),
        gripper=optional("gripper"),
        gripper_spec=_gripper_spec(path, data.get("gripper")),
        action=optional("action"),
        instruction=optional("instruction"),
        task=optional("task"),
        reference=data.get("reference"),
        sync_rate=sync_rate,
        default_staleness=staleness.pop("default", None),
        staleness=staleness,
    )


def load_topic_map(path: Path | None) -> TopicMap:
    """Read a topic map file; None gives the empty map (autodetect everything)."""
    if path is None:
        return TopicMap()
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8")) or {}
    except (OSError, yaml.YAMLError) as err:
        reason = " ".join(str(err).split())
        raise AnnotateError(f"{path}: cannot read topic map: {reason}") from err
    if not isinstance(data, dict):
        raise AnnotateError(f"{path}: a topic map must be a YAML mapping")
    return parse_topic_map(data, path)
