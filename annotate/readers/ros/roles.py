"""Which topic plays which role: the topic map first, then autodetection by message type.

Autodetection (for what the topic map leaves out):

- image topics -> cameras named from the topic (`/camera/agentview/image_raw` -> agentview);
  depth topics are skipped;
- a pose type -> eef_pose (an end-effector-looking name wins when there are several);
- JointState -> joints (names without finger/gripper) and gripper (names with finger/gripper;
  the Panda's known finger gap when the names start with `panda_`, else the range observed in
  the recording);
- a vector topic (multi-array, twist) whose name mentions action/command -> action, and one
  whose name mentions gripper -> gripper when no JointState has finger joints;
- a String topic whose last name part is task_name/task_id/name -> task (the recorder's
  /task/name); another String topic -> instruction (a name with instruction/task/language/prompt
  wins; several unnamed ones are ambiguous and left out).
"""

from __future__ import annotations

import itertools
import re
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TypeVar

from annotate.errors import BadInputError
from annotate.readers.base import StreamInfo
from annotate.readers.gripper import KNOWN_GAPS, GripperSpec
from annotate.readers.ros.messages import Kind, message_kind
from annotate.readers.topic_map import REQUIRED_ROLES, RoleMap, TopicMap

T = TypeVar("T")  # a reader's undecoded message


@dataclass(frozen=True)
class TopicInfo:
    """A topic as the container lists it: name, message type, count, JSON schema fields."""

    topic: str
    type: str
    count: int
    json_fields: frozenset[str] = frozenset()

    @property
    def kind(self) -> Kind | None:
        return message_kind(self.type, self.json_fields)


@dataclass(frozen=True)
class Roles:
    """The topics (and narrowing) each role is read from; None where a role has no source.

    joint_names / gripper_names: the JointState names to pick (None: every non-finger /
    every finger name of the message); gripper_spec None: `default_gripper_spec` of the
    finger names, else the range observed.
    """

    cameras: Mapping[str, str] = field(default_factory=dict)
    eef_pose: str | None = None
    eef_field: str | None = None
    joints: str | None = None
    joint_names: tuple[str, ...] | None = None
    gripper: str | None = None
    gripper_names: tuple[str, ...] | None = None
    gripper_spec: GripperSpec | None = None
    action: str | None = None
    action_field: str | None = None
    instruction: str | None = None
    task: str | None = None
    instruction_text: str | None = None
    task_text: str | None = None
    notes: tuple[str, ...] = ()

    def missing(self, derive_actions: bool = False) -> tuple[str, ...]:
        """Required roles without a source, in `REQUIRED_ROLES` order (the action is not
        required when it is derived from the poses, `--derive-actions`)."""
        return tuple(
            role for role in REQUIRED_ROLES
            if getattr(self, role) is None and not (derive_actions and role == "action")
        )

    def topic_roles(self) -> dict[str, str]:
        """topic -> its roles joined by '+' ("joints+gripper"), for `inspect`."""
        pairs = [(f"camera:{name}", topic) for name, topic in self.cameras.items()]
        pairs += [
            (role, getattr(self, role))
            for role in ("eef_pose", "joints", "gripper", "action", "instruction", "task")
        ]
        roles: dict[str, list[str]] = {}
        for role, topic in pairs:
            if topic is not None:
                roles.setdefault(topic, []).append(role)
        return {topic: "+".join(names) for topic, names in roles.items()}

    def stream_topics(self) -> tuple[str, ...]:
        """The topics synchronised into the demo (every role but the texts), once each."""
        topics = [*self.cameras.values(), self.eef_pose, self.joints, self.gripper, self.action]
        return tuple(dict.fromkeys(t for t in topics if t is not None))


FINGER_WORDS = ("finger", "gripper")
_GENERIC_CAMERA_PARTS = {
    "camera",
    "cameras",
    "image",
    "image_raw",
    "image_color",
    "image_rect",
    "image_rect_color",
    "image_mono",
    "compressed",
    "raw",
}
_EEF_WORDS = ("eef", "ee_", "end_effector", "tcp", "tool", "hand")
_INSTRUCTION_WORDS = ("instruction", "task", "language", "prompt")
_TASK_NAMES = ("task_name", "task_id", "name")
_ACTION_WORDS = ("action", "command", "cmd")


def is_finger(joint: str) -> bool:
    return any(word in joint.lower() for word in FINGER_WORDS)


def camera_name(topic: str) -> str:
    """A camera name from its topic: the non-generic parts joined by '_'."""
    parts = [p for p in topic.strip("/").split("/") if p and p.lower() not in _GENERIC_CAMERA_PARTS]
    name = re.sub(r"[^0-9A-Za-z_]+", "_", "_".join(parts)).strip("_")
    return name or "camera"


def default_gripper_spec(names: Sequence[str]) -> GripperSpec | None:
    """The Panda's known gap for `panda_` finger joints; None: use the range observed."""
    if names and all(name.startswith("panda_") for name in names):
        return GripperSpec(mode="fingers", range=KNOWN_GAPS["panda"])
    return None


def _preferred(candidates: Sequence[TopicInfo], words: Sequence[str]) -> TopicInfo | None:
    named = [c for c in candidates if any(w in c.topic.lower() for w in words)]
    return next(iter(named or candidates), None)


def _mapped(
    role: str, mapped: RoleMap | None, topics: Mapping[str, TopicInfo], notes: list[str]
) -> str | None:
    """The topic a topic-map entry names, if the recording has it."""
    if mapped is None or mapped.topic is None:
        return None
    if mapped.topic not in topics:
        notes.append(f"topic map: {role} topic {mapped.topic} is not in the recording")
        return None
    return mapped.topic


def _cameras(
    topic_map: TopicMap,
    by_kind: Mapping[Kind, list[TopicInfo]],
    topics: Mapping[str, TopicInfo],
    notes: list[str],
) -> dict[str, str]:
    if topic_map.cameras:
        mapped = {
            name: _mapped(f"cameras.{name}", role, topics, notes)
            for name, role in topic_map.cameras.items()
        }
        return {name: topic for name, topic in sorted(mapped.items()) if topic is not None}
    cameras: dict[str, str] = {}
    for info in by_kind.get(Kind.IMAGE, []):
        if "depth" in info.topic.lower():
            continue
        name, suffix = camera_name(info.topic), 2
        while name in cameras:
            name, suffix = f"{camera_name(info.topic)}_{suffix}", suffix + 1
        cameras[name] = info.topic
    return dict(sorted(cameras.items()))


def assign_roles(
    listing: Sequence[TopicInfo],
    topic_map: TopicMap,
    joint_names: Mapping[str, Sequence[str]] | None = None,
) -> Roles:
    """Roles for the topics of one recording.

    joint_names: names of the first message of each JointState topic; a JointState topic left
    out is assumed to hold both arm and finger joints (inspect without decoding).
    """
    joint_names = joint_names or {}
    notes: list[str] = []
    topics = {info.topic: info for info in sorted(listing, key=lambda i: i.topic)}
    by_kind: dict[Kind, list[TopicInfo]] = {}
    for info in topics.values():
        if info.kind is not None and info.count > 0:
            by_kind.setdefault(info.kind, []).append(info)

    def has_arm(info: TopicInfo) -> bool:
        names = joint_names.get(info.topic)
        return names is None or any(not is_finger(n) for n in names)

    def has_fingers(info: TopicInfo) -> bool:
        names = joint_names.get(info.topic)
        return names is None or any(is_finger(n) for n in names)

    cameras = _cameras(topic_map, by_kind, topics, notes)

    eef = _mapped("eef_pose", topic_map.eef_pose, topics, notes)
    if topic_map.eef_pose is None:
        poses = by_kind.get(Kind.POSE, [])
        chosen = _preferred(poses, _EEF_WORDS)
        eef = chosen.topic if chosen else None
        if len(poses) > 1 and chosen:
            notes.append(f"several pose topics; eef_pose is {chosen.topic}")

    states = by_kind.get(Kind.JOINT_STATE, [])
    joints = _mapped("joints", topic_map.joints, topics, notes)
    if topic_map.joints is None:
        arm = [s for s in states if has_arm(s)]
        joints = arm[0].topic if arm else None

    gripper = _mapped("gripper", topic_map.gripper, topics, notes)
    spec = topic_map.gripper_spec
    if topic_map.gripper is None:
        with_fingers = [s for s in states if has_fingers(s)]
        widths = [
            v
            for v in by_kind.get(Kind.VECTOR, [])
            if any(w in v.topic.lower() for w in FINGER_WORDS)
        ]
        if with_fingers:
            gripper = with_fingers[0].topic
        elif widths:
            gripper = widths[0].topic
            spec = spec or GripperSpec(mode="width")

    action = _mapped("action", topic_map.action, topics, notes)
    if topic_map.action is None:
        commands = [
            v
            for v in by_kind.get(Kind.VECTOR, [])
            if any(w in v.topic.lower() for w in _ACTION_WORDS) and v.topic != gripper
        ]
        action = commands[0].topic if commands else None

    strings = by_kind.get(Kind.STRING, [])
    # A String topic named for the task id (the recorder's /task/name) names the task, and is
    # never the instruction, even where the topic map gives the task.
    named_task = [s.topic for s in strings if s.topic.rstrip("/").split("/")[-1] in _TASK_NAMES]
    task = _mapped("task", topic_map.task, topics, notes)
    if topic_map.task is None:
        task = named_task[0] if named_task else None
    strings = [s for s in strings if s.topic != task and s.topic not in named_task]
    instruction = _mapped("instruction", topic_map.instruction, topics, notes)
    if topic_map.instruction is None:
        named = [s for s in strings if any(w in s.topic.lower() for w in _INSTRUCTION_WORDS)]
        if named or len(strings) == 1:
            instruction = (named or strings)[0].topic
        elif strings:
            notes.append(f"{len(strings)} String topics and none names an instruction: ignored")

    return Roles(
        cameras=cameras,
        eef_pose=eef,
        eef_field=topic_map.eef_pose.field if topic_map.eef_pose else None,
        joints=joints,
        joint_names=topic_map.joints.names if topic_map.joints else None,
        gripper=gripper,
        gripper_names=topic_map.gripper.names if topic_map.gripper else None,
        gripper_spec=spec,
        action=action,
        action_field=topic_map.action.field if topic_map.action else None,
        instruction=instruction,
        task=task,
        instruction_text=topic_map.instruction.text if topic_map.instruction else None,
        task_text=topic_map.task.text if topic_map.task else None,
        notes=tuple(notes),
    )


def read_topics(roles: Roles) -> set[str]:
    """The topics a demo is built from: the synchronised streams and the text topics."""
    texts = (t for t in (roles.instruction, roles.task) if t is not None)
    return {*roles.stream_topics(), *texts}


def candidate_topics(listing: Sequence[TopicInfo], topic_map: TopicMap) -> set[str]:
    """Every topic a role can take, before the JointState names are known.

    The names only choose joints, gripper and action among the JointState and vector topics,
    so the roles without names plus those topics cover every outcome: a reader can collect
    them in one pass, take the names from each JointState topic's first message, and decode
    only the topics the final roles read.
    """
    by_names = {
        info.topic
        for info in listing
        if info.count > 0 and info.kind in (Kind.JOINT_STATE, Kind.VECTOR)
    }
    return read_topics(assign_roles(listing, topic_map)) | by_names


def settle_roles(
    listing: Sequence[TopicInfo],
    topic_map: TopicMap,
    messages: Iterator[tuple[str, T]],
    names_of: Callable[[Mapping[str, T]], Mapping[str, Sequence[str]]],
) -> tuple[Roles, Iterator[tuple[str, T]]]:
    """Roles from one pass over the (topic, undecoded message) pairs of `candidate_topics`.

    Reads `messages` only until each JointState topic has shown its first message (usually
    the first few), holding those back; `names_of` gets the first message of each JointState
    topic and returns its joint names. Returns the roles and the pairs of the topics they read,
    the held ones first, the rest still unread: so a reader decodes in one pass, holding no
    more than the messages before the roles are known.
    """
    states = {i.topic for i in listing if i.kind is Kind.JOINT_STATE and i.count > 0}
    first: dict[str, T] = {}
    held: list[tuple[str, T]] = []
    for topic, message in messages:
        held.append((topic, message))
        if topic in states:
            first.setdefault(topic, message)
        if len(first) == len(states):
            break
    roles = assign_roles(listing, topic_map, names_of(first))
    read = read_topics(roles)
    return roles, ((t, m) for t, m in itertools.chain(held, messages) if t in read)


def check_not_empty(path: str, listing: Sequence[TopicInfo], notes: Sequence[str] = ()) -> None:
    """A recording without a single message is a zero-length demo, whatever its topics."""
    if not any(info.count for info in listing):
        topics = f"{len(listing)} topics" if listing else "no topics"
        raise BadInputError(path, "; ".join([f"zero-length demo: no messages ({topics})", *notes]))


def missing_reason(roles: Roles) -> str:
    """One line for a recording that lacks required roles."""
    found = ", ".join(f"{topic} ({role})" for topic, role in roles.topic_roles().items())
    missing = roles.missing()
    text = f"missing required roles: {', '.join(missing)}"
    text += f"; found {found}" if found else "; no usable topics"
    if missing != ("action",):
        text += " (name the topics in a topic map with --topic-map)"
    if "action" in missing:
        # No topic map can name a stream that was never recorded.
        text += (
            "; a recording without an action stream can be annotated with --derive-actions "
            "(actions from the end-effector poses and the gripper opening)"
        )
    if roles.notes:
        text += "; " + "; ".join(roles.notes)
    return text


def stream_info(info: TopicInfo, start_ns: int, end_ns: int, role: str | None) -> StreamInfo:
    """`inspect`'s line for a topic; the rate from integer stamps (floats of epoch seconds
    lose the nanoseconds)."""
    span = end_ns - start_ns
    rate = (info.count - 1) * 1e9 / span if info.count > 1 and span > 0 else 0.0
    return StreamInfo(info.topic, info.type, info.count, rate, start_ns / 1e9, end_ns / 1e9, role)
