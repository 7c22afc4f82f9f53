"""Decoded ROS topics -> one synchronised canonical `Demo` (shared by the MCAP and bag readers).

The readers collect, per topic, each message with its stamp (header stamp, else log time); this
module turns the role topics into arrays and samples every stream as-of onto the reference clock
(a camera, a fixed rate, or the eef pose when there is no camera) with
`annotate.readers.sync.align`.
"""

from __future__ import annotations

import dataclasses
import functools
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from annotate.demo import Demo, Source, SyncReport, episode_id, slugify, validate
from annotate.derive import ACTION_DIM as DERIVED_ACTION_DIM
from annotate.derive import derive_actions
from annotate.errors import BadInputError
from annotate.readers.base import EpisodeShape, ReadOptions
from annotate.readers.gripper import GripperSpec, opening
from annotate.readers.ros.messages import (
    Kind,
    MessageError,
    joint_state,
    message_kind,
    to_image,
    to_pose,
    to_text,
    to_vector,
)
from annotate.readers.ros.roles import Roles, default_gripper_spec, is_finger, missing_reason
from annotate.readers.sync import Stream, align, rate_reference
from annotate.readers.topic_map import TopicMap

# What a conversion raises on a message that does not hold what its type promises.
CONVERSION_ERRORS: tuple[type[Exception], ...] = (
    MessageError,
    ValueError,
    TypeError,
    AttributeError,
    KeyError,
    IndexError,
)


@dataclass(frozen=True)
class TopicMessages:
    """The decoded messages of one topic in recording order, with stamps (ns)."""

    topic: str
    type: str
    stamps_ns: np.ndarray
    messages: Sequence[Any]


def task_from_stem(stem: str) -> str:
    """The recorder names files <task>_NNN: drop the counter."""
    return re.sub(r"_\d+$", "", stem) or stem


class _Builder:
    """One demo's assembly; every failure names the file (and topic)."""

    def __init__(self, source: Source, topics: Mapping[str, TopicMessages]) -> None:
        self.source = source
        self.topics = topics
        # JointState conversions per topic and message: joints and gripper often share one.
        self._states: dict[str, list[tuple[tuple[str, ...], np.ndarray] | None]] = {}

    def fail(self, reason: str, topic: str | None = None) -> BadInputError:
        return BadInputError(self.source.path, reason, topic=topic)

    def convert(self, topic: str, indices: np.ndarray, fn: Callable[[Any], Any]) -> list[Any]:
        messages = self.topics[topic].messages
        values = []
        for index in indices.tolist():
            try:
                values.append(fn(messages[index]))
            except CONVERSION_ERRORS as err:
                raise self.fail(f"message {index}: {err}", topic) from err
        return values

    def finite(self, topic: str, values: np.ndarray, indices: np.ndarray) -> np.ndarray:
        """`values` (of messages `indices`) if all are finite and fit the demo's float32."""
        flat = values.reshape(values.shape[0], -1)
        with np.errstate(invalid="ignore"):
            bad = ~np.isfinite(flat) | (np.abs(flat) > np.finfo(np.float32).max)
        if bad.any():
            first = int(indices[np.nonzero(bad)[0][0]])
            raise self.fail(f"NaN or infinite value in message {first}", topic)
        return values

    def stack(self, topic: str, rows: list[np.ndarray]) -> np.ndarray:
        shapes = {row.shape for row in rows}
        if len(shapes) > 1:
            raise self.fail(f"messages change shape ({sorted(shapes)[:2]})", topic)
        return np.stack(rows)

    def joint_states(
        self, topic: str, indices: np.ndarray
    ) -> list[tuple[tuple[str, ...], np.ndarray]]:
        """`joint_state` of messages `indices`, each converted once per topic."""
        messages = self.topics[topic].messages
        cache = self._states.setdefault(topic, [None] * len(messages))
        states = []
        for index in indices.tolist():
            state = cache[index]
            if state is None:
                try:
                    state = cache[index] = joint_state(messages[index])
                except CONVERSION_ERRORS as err:
                    raise self.fail(f"message {index}: {err}", topic) from err
            states.append(state)
        return states

    def joint_values(
        self, topic: str, indices: np.ndarray, names: Sequence[str] | None, fingers: bool
    ) -> tuple[np.ndarray, tuple[str, ...]]:
        """(K, J) positions of `names` (default: the finger or the arm joints) per message."""
        info = self.topics[topic]
        if message_kind(info.type) is not Kind.JOINT_STATE:
            rows = self.convert(topic, indices, lambda m: to_vector(m, info.type))
            return self.stack(topic, rows), ()
        states = self.joint_states(topic, indices)
        if names is None:
            first = states[0][0] if states else ()
            names = tuple(n for n in first if is_finger(n) == fingers)
        if not names:
            what = "finger/gripper" if fingers else "arm"
            raise self.fail(f"JointState has no {what} joints (name them in a topic map)", topic)
        layout = states[0][0] if states else ()
        same = all(have == layout for have, _ in states) and len(set(layout)) == len(layout)
        if states and same and all(n in layout for n in names):
            # The usual recording: every message names the same distinct joints in one order.
            columns = [layout.index(n) for n in names]
            return np.stack([positions for _, positions in states])[:, columns], tuple(names)
        rows = []
        for index, (have, positions) in enumerate(states):
            where = {name: position for name, position in zip(have, positions, strict=True)}
            absent = [n for n in names if n not in where]
            if absent:
                raise self.fail(f"message {indices[index]}: no joint {absent[0]!r}", topic)
            rows.append(np.array([where[n] for n in names], dtype=np.float64))
        return self.stack(topic, rows), tuple(names)

    def gripper(self, roles: Roles, picked: np.ndarray) -> np.ndarray:
        """Opening (K,) at the picked messages, normalised over the whole recording."""
        topic = roles.gripper
        assert topic is not None  # build_demo checked the required roles
        every = np.arange(len(self.topics[topic].messages))
        values, names = self.joint_values(topic, every, roles.gripper_names, fingers=True)
        self.finite(topic, values, every)
        spec = roles.gripper_spec or default_gripper_spec(names) or GripperSpec()
        if spec.mode != "fingers":
            if values.ndim != 2 or values.shape[1] != 1:
                raise self.fail(f"gripper {spec.mode} needs one value per message", topic)
            values = values[:, 0]
        return opening(values, spec)[picked]


def _reference(
    roles: Roles,
    streams: Mapping[str, Stream],
    topic_map: TopicMap,
    options: ReadOptions,
    b: _Builder,
) -> Stream:
    rate = options.sync_rate or topic_map.sync_rate
    if rate:
        start = max(float(s.times.min()) for s in streams.values())
        end = min(float(s.times.max()) for s in streams.values())
        if end < start:
            raise b.fail("the streams do not overlap in time, no common clock")
        return rate_reference(f"clock@{rate:g}Hz", start, end, rate)
    if roles.cameras:
        name = topic_map.reference or sorted(roles.cameras)[0]
        if name not in roles.cameras:
            raise b.fail(f"reference {name!r} is not a camera (cameras: {sorted(roles.cameras)})")
        return streams[roles.cameras[name]]
    assert roles.eef_pose is not None
    return streams[roles.eef_pose]


@dataclass(frozen=True)
class _Clock:
    """The kept reference times (s, from the first stamp) and each topic's message per frame."""

    times: np.ndarray
    picked: Mapping[str, np.ndarray]
    report: SyncReport


def _synchronise(
    roles: Roles,
    topics: Mapping[str, TopicMessages],
    topic_map: TopicMap,
    options: ReadOptions,
    b: _Builder,
) -> _Clock:
    stream_topics = roles.stream_topics()
    for topic in stream_topics:
        if topic not in topics or len(topics[topic].messages) == 0:
            raise b.fail("no messages (zero-length demo)", topic)
    # Integer nanoseconds from a common origin before going to float seconds: epoch seconds
    # as float64 would round the stamps to ~0.2 us and make equal stamps unequal.
    origin = min(int(topics[t].stamps_ns.min()) for t in stream_topics)
    streams = {
        t: Stream(t, (topics[t].stamps_ns.astype(np.int64) - origin) / 1e9) for t in stream_topics
    }
    reference = _reference(roles, streams, topic_map, options, b)
    default = topic_map.default_staleness or options.staleness
    others = [s for t, s in streams.items() if t != reference.name]
    alignment = align(reference, others, dict(topic_map.staleness), default)
    report = alignment.report
    if report.kept == 0:
        dropped = ", ".join(f"{t}: {n}" for t, n in report.dropped.items()) or "none"
        raise b.fail(
            f"no frame has every stream within its staleness window ({default:g} s; "
            f"dropped per stream: {dropped}); all frames are stale"
        )
    ref_times = np.asarray(reference.times, dtype=np.float64)
    if reference.name in streams:
        times = ref_times[alignment.indices[reference.name]]
    else:
        times = ref_times[alignment.keep]
    return _Clock(times, alignment.indices, report)


def _texts(roles: Roles, b: _Builder, notes: list[str]) -> tuple[str, str]:
    """(instruction, task): topic map texts, the instruction and task topics, the file name."""
    instruction, topic = roles.instruction_text, roles.instruction
    if instruction is None and topic is not None and topic in b.topics:
        every = np.arange(len(b.topics[topic].messages))
        texts = b.convert(topic, every, to_text)
        instruction = next((t for t in texts if t.strip()), "")
    if not instruction:
        instruction = ""
        notes.append("no language instruction (topic or topic map text): using ''")
    task, topic = roles.task_text, roles.task
    if task is None and topic is not None and topic in b.topics:
        every = np.arange(len(b.topics[topic].messages))
        task = next((slugify(t) for t in b.convert(topic, every, to_text) if t.strip()), None)
    task = task or (slugify(instruction) if instruction else "")
    where = Path(b.source.path)
    return instruction, task or task_from_stem(where.name if where.is_dir() else where.stem)


def build_demo(
    source: Source,
    roles: Roles,
    topics: Mapping[str, TopicMessages],
    topic_map: TopicMap,
    options: ReadOptions,
    warnings: Sequence[str] = (),
) -> Demo:
    """The synchronised, validated demo; raises `BadInputError` naming the file and topic.

    Staleness windows: the topic map's per-topic values, else its default, else
    `options.staleness`. The sync rate: `options.sync_rate`, else the topic map's.
    """
    b = _Builder(source, topics)
    if roles.missing(options.derive_actions):
        raise b.fail(missing_reason(roles))
    assert roles.eef_pose is not None and roles.gripper is not None
    clock = _synchronise(roles, topics, topic_map, options, b)
    picked = clock.picked

    images = {}
    for camera, topic in roles.cameras.items():
        decode = functools.partial(to_image, msgtype=topics[topic].type)
        frames = b.convert(topic, picked[topic], decode)
        images[camera] = b.stack(topic, frames)
    eef_field = roles.eef_field
    poses = b.convert(roles.eef_pose, picked[roles.eef_pose], lambda m: to_pose(m, eef_field))
    pose = b.finite(roles.eef_pose, np.stack(poses), picked[roles.eef_pose])
    gripper = b.gripper(roles, picked[roles.gripper])
    if roles.action is None:  # --derive-actions (checked above)
        action = derive_actions(pose[:, :3], pose[:, 3:], gripper)
    else:
        action_type, action_field = topics[roles.action].type, roles.action_field
        actions = b.convert(
            roles.action, picked[roles.action], lambda m: to_vector(m, action_type, action_field)
        )
        action = b.finite(roles.action, b.stack(roles.action, actions), picked[roles.action])
    joints = None
    if roles.joints is not None:
        values, _ = b.joint_values(
            roles.joints, picked[roles.joints], roles.joint_names, fingers=False
        )
        joints = b.finite(roles.joints, values, picked[roles.joints]).astype(np.float32)

    notes = [*warnings, *roles.notes]
    instruction, task = _texts(roles, b, notes)
    demo = Demo(
        episode_id=episode_id(source.sha256, source.key),
        task=task,
        instruction=instruction,
        timestamps=clock.times - clock.times[0],
        images=images,
        eef_pos=pose[:, :3].astype(np.float32),
        eef_quat=pose[:, 3:].astype(np.float32),
        gripper=gripper,
        joints=joints,
        actions=action.astype(np.float32),
        source=source,
        action_source="recorded" if roles.action is not None else "derived",
        sync=dataclasses.replace(clock.report, warnings=(*clock.report.warnings, *notes)),
    )
    return validate(demo)


def episode_shape(
    path: str,
    roles: Roles,
    first: Mapping[str, Any],
    types: Mapping[str, str],
    options: ReadOptions,
) -> EpisodeShape:
    """The shape of the demo `build_demo` makes with these roles, from the first message of
    the joints and action topics (`first`: topic -> decoded message, None when it has none;
    `types`: topic -> message type); raises `BadInputError` where `build_demo` would."""
    if roles.missing(options.derive_actions):
        raise BadInputError(path, missing_reason(roles))

    def width(topic: str, count: Callable[[Any, str], int]) -> int:
        """count(first message, its type), failing as `build_demo` would."""
        if first.get(topic) is None:
            raise BadInputError(path, "no messages (zero-length demo)", topic=topic)
        try:
            return count(first[topic], types.get(topic, ""))
        except CONVERSION_ERRORS as err:
            raise BadInputError(path, f"message 0: {err}", topic=topic) from err

    def arm_joints(value: Any, msgtype: str) -> int:
        if message_kind(msgtype) is not Kind.JOINT_STATE:
            return int(to_vector(value, msgtype).size)
        names = roles.joint_names or [n for n in joint_state(value)[0] if not is_finger(n)]
        return len(names)

    joints = 0 if roles.joints is None else width(roles.joints, arm_joints)
    action = DERIVED_ACTION_DIM  # --derive-actions (checked above)
    if roles.action is not None:
        field = roles.action_field
        action = width(roles.action, lambda value, kind: int(to_vector(value, kind, field).size))
    return EpisodeShape(cameras=tuple(sorted(roles.cameras)), joints=joints, action_dim=action)
