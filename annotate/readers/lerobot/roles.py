"""Which LeRobot feature (slice) plays which canonical role: topic map first, then names.

For LeRobot a topic map's `topic` names a feature (`observation.state`) and `index: [start,
stop]` the slice of its vector; what the map leaves out is found from the dimension `names` of
the `observation.*` features in `meta/info.json` (x/y/z, qx..qw or quat_*, roll/pitch/yaw,
gripper/finger, joint*), or from the feature key when it has no names (`observation.eef_pos`).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from annotate.readers.gripper import GripperSpec
from annotate.readers.lerobot.meta import NUMERIC, Meta, bad, dim_names, width
from annotate.readers.topic_map import REQUIRED_ROLES, RoleMap, TopicMap

CAMERA_PREFIXES = ("observation.images.", "observation.image.", "observation.")
POS_WORDS = {"pos", "position", "eef", "ee", "tcp", "xyz", "cartesian", "translation"}
ROT_WORDS = {"quat", "quaternion", "orientation", "orn", "ori", "rot", "rotation"}
RPY_WORDS = ("roll", "pitch", "yaw")
# Vectors that look like a pose but are not the robot's pose now.
SKIP_WORDS = {
    "vel",
    "velocity",
    "force",
    "torque",
    "acc",
    "delta",
    "target",
    "cmd",
    "command",
    "effort",
    "obj",
    "object",
}


@dataclass(frozen=True)
class Slot:
    """Where a role lives: dimensions `dims` of a flat vector feature."""

    feature: str
    dims: tuple[int, ...]

    def label(self) -> str:
        a, b = self.dims[0], self.dims[-1] + 1
        span = f"[{a}:{b}]" if self.dims == tuple(range(a, b)) else str(list(self.dims))
        return self.feature + span


@dataclass(frozen=True)
class Mapping:
    """Which feature (slice) plays which canonical role.

    eef_rot holds 4 dims (quaternion xyzw) or 3 (roll, pitch, yaw in rad, converted on read).
    """

    cameras: tuple[tuple[str, str], ...] = ()  # (camera name, feature)
    eef_pos: Slot | None = None
    eef_rot: Slot | None = None
    gripper: Slot | None = None
    gripper_spec: GripperSpec | None = None
    joints: Slot | None = None
    action: Slot | None = None
    instruction: str | None = None  # constant text
    instruction_feature: str | None = None  # a string feature; its first row per episode
    task: str | None = None

    def slots(self) -> dict[str, Slot]:
        named = {
            "eef_pos": self.eef_pos,
            "eef_rot": self.eef_rot,
            "gripper": self.gripper,
            "joints": self.joints,
            "action": self.action,
        }
        return {role: slot for role, slot in named.items() if slot is not None}

    def missing(self) -> tuple[str, ...]:
        have = {
            "eef_pose": self.eef_pos and self.eef_rot,
            "gripper": self.gripper,
            "action": self.action,
        }
        return tuple(role for role in REQUIRED_ROLES if not have.get(role))

    def roles(self) -> dict[str, str]:
        """feature -> the roles it plays, e.g. "eef_pos[0:3] eef_rot[3:7] gripper[7:8]"."""
        out: dict[str, list[str]] = {}
        for role, slot in self.slots().items():
            out.setdefault(slot.feature, []).append(role + slot.label()[len(slot.feature) :])
        for camera, feature in self.cameras:
            out.setdefault(feature, []).append(f"camera:{camera}")
        return {feature: " ".join(labels) for feature, labels in out.items()}


def camera_name(feature: str) -> str:
    """observation.images.front -> front."""
    for prefix in CAMERA_PREFIXES:
        if feature.startswith(prefix) and len(feature) > len(prefix):
            return feature[len(prefix) :]
    return feature


def _kind(name: str) -> tuple[str, str | None] | None:
    """(role, component) a dimension name suggests: ("pos", "x"), ("quat", "w"), ("joints", None).

    Checked from the most to the least specific word: "gripper_joint" is the gripper, "eef_quat_x"
    a quaternion, not a position.
    """
    tokens = [t for t in re.split(r"[^a-z0-9]+", name.lower()) if t]
    words = set(tokens)
    if not tokens or words & SKIP_WORDS:
        return None
    last = tokens[-1]
    if any(t.startswith(("grip", "finger")) for t in tokens):
        return "gripper", None
    if len(tokens) == 1 and last in ("qx", "qy", "qz", "qw"):
        return "quat", last[1]
    if words & ROT_WORDS:
        return "quat", last if last in ("x", "y", "z", "w") else None
    if words & set(RPY_WORDS):
        return "rpy", next(t for t in tokens if t in RPY_WORDS)
    if any("joint" in t for t in tokens) or re.fullmatch(r"j\d+", last):
        return "joints", None
    if last in ("x", "y", "z") and (len(tokens) == 1 or words & POS_WORDS):
        return "pos", last
    return ("pos", None) if words & POS_WORDS else None


def _pick(found: list[tuple[int, str | None]], order: tuple[str, ...]) -> tuple[int, ...] | None:
    """Dimensions for components `order`, by component name or, unnamed, in feature order."""
    named: dict[str, int] = {}
    for dim, comp in found:
        if comp is not None:
            named.setdefault(comp, dim)
    if all(c in named for c in order):
        return tuple(named[c] for c in order)
    unnamed = [dim for dim, comp in found if comp is None]
    return tuple(unnamed) if len(unnamed) == len(order) else None


def _autodetect(meta: Meta) -> dict[str, Slot]:
    """Roles from dimension names of observation.* vector features (observation.state first)."""
    keys = [
        k
        for k, s in meta.features.items()
        if k.startswith("observation.") and s.get("dtype") in NUMERIC
    ]
    keys.sort(key=lambda k: k != "observation.state")
    slots: dict[str, Slot] = {}
    for key in keys:
        spec = meta.features[key]
        # Unnamed features speak through their key: observation.eef_pos holds a position.
        names = dim_names(spec) or [key.removeprefix("observation.")] * width(spec)
        kinds: dict[str, list[tuple[int, str | None]]] = {}
        for dim, name in enumerate(names):
            kind = _kind(name)
            if kind is not None:
                kinds.setdefault(kind[0], []).append((dim, kind[1]))
        picks = {
            "eef_pos": _pick(kinds.get("pos", []), ("x", "y", "z")),
            "eef_rot": _pick(kinds.get("quat", []), ("x", "y", "z", "w"))
            or _pick(kinds.get("rpy", []), RPY_WORDS),
            "gripper": tuple(d for d, _ in kinds.get("gripper", [])) or None,
            "joints": tuple(d for d, _ in kinds.get("joints", [])) or None,
        }
        for role, dims in picks.items():
            if dims and role not in slots:
                slots[role] = Slot(key, dims)
    return slots


def _slot(meta: Meta, role: str, entry: RoleMap) -> Slot:
    features = meta.features
    if entry.topic is None or entry.topic not in features:
        raise bad(
            meta.root,
            f"topic map {role}: feature {entry.topic!r} is not in "
            f"meta/info.json features ({', '.join(features)})",
        )
    spec = features[entry.topic]
    if spec.get("dtype") not in NUMERIC:
        raise bad(
            meta.root,
            f"topic map {role}: feature {entry.topic} is {spec.get('dtype')}, not a numeric vector",
        )
    size = width(spec)
    if entry.index is not None:
        start, stop = entry.index
        if not 0 <= start < stop <= size:
            raise bad(
                meta.root,
                f"topic map {role}: index [{start}, {stop}] outside {entry.topic} (width {size})",
            )
        return Slot(entry.topic, tuple(range(start, stop)))
    if entry.names is not None:
        names = dim_names(spec) or []
        unknown = [n for n in entry.names if n not in names]
        if unknown:
            raise bad(meta.root, f"topic map {role}: {entry.topic} has no dimensions {unknown}")
        return Slot(entry.topic, tuple(names.index(n) for n in entry.names))
    return Slot(entry.topic, tuple(range(size)))


def resolve(meta: Meta, topic_map: TopicMap) -> Mapping:
    """The role mapping: the topic map where it speaks, autodetection elsewhere."""
    slots = _autodetect(meta)
    if "action" in meta.features and meta.features["action"].get("dtype") in NUMERIC:
        slots["action"] = Slot("action", tuple(range(width(meta.features["action"]))))
    if topic_map.eef_pose is not None:
        pose = _slot(meta, "eef_pose", topic_map.eef_pose)
        if len(pose.dims) not in (6, 7):
            raise bad(
                meta.root,
                "topic map eef_pose: the slice must hold 7 values (x y z qx qy "
                f"qz qw) or 6 (x y z roll pitch yaw), not {len(pose.dims)}",
            )
        slots["eef_pos"] = Slot(pose.feature, pose.dims[:3])
        slots["eef_rot"] = Slot(pose.feature, pose.dims[3:])
    for role in ("gripper", "joints", "action"):
        entry: RoleMap | None = getattr(topic_map, role)
        if entry is not None:
            slots[role] = _slot(meta, role, entry)
    images = [k for k, s in meta.features.items() if s.get("dtype") in ("video", "image")]
    if topic_map.cameras:
        for name, entry in topic_map.cameras.items():
            if entry.topic not in images:
                raise bad(
                    meta.root,
                    f"topic map cameras.{name}: {entry.topic!r} is not a "
                    f"video or image feature ({', '.join(images) or 'none'})",
                )
        cameras = tuple((name, str(entry.topic)) for name, entry in topic_map.cameras.items())
    else:
        cameras = tuple((camera_name(k), k) for k in images)
    text = topic_map.instruction
    if text is not None and text.text is None and text.topic not in meta.features:
        raise bad(meta.root, f"topic map instruction: feature {text.topic!r} not in features")
    gripper = slots.get("gripper")
    spec = topic_map.gripper_spec
    if spec is None:
        spec = GripperSpec(mode="width" if gripper is None or len(gripper.dims) == 1 else "fingers")
    if gripper is not None and spec.mode != "fingers" and len(gripper.dims) != 1:
        raise bad(
            meta.root,
            f"gripper mode {spec.mode} needs one dimension, "
            f"{gripper.label()} has {len(gripper.dims)}",
        )
    return Mapping(
        cameras=cameras,
        eef_pos=slots.get("eef_pos"),
        eef_rot=slots.get("eef_rot"),
        gripper=gripper,
        gripper_spec=spec,
        joints=slots.get("joints"),
        action=slots.get("action"),
        instruction=text.text if text is not None else None,
        instruction_feature=text.topic if text is not None and text.text is None else None,
        task=topic_map.task.text if topic_map.task is not None else None,
    )


def rpy_to_quat(rpy: np.ndarray) -> np.ndarray:
    """(T, 3) roll, pitch, yaw (rad; R = Rz(yaw) Ry(pitch) Rx(roll)) -> (T, 4) xyzw."""
    half = np.asarray(rpy, dtype=np.float64) / 2.0
    (cr, cp, cy), (sr, sp, sy) = np.cos(half).T, np.sin(half).T
    return np.stack(
        [
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy,
        ],
        axis=1,
    )
