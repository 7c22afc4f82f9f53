"""rosbag1 (.bag) and rosbag2 (folder, sqlite3 or mcap storage) writers, through rosbags.

Both publish the episode's ROS message stream; ROS 1 messages are serialized with the Noetic
typestore, ROS 2 ones as CDR with the Humble typestore.
"""

from __future__ import annotations

import sqlite3
from collections import Counter
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal

import cv2
import numpy as np
from rosbags import rosbag1, rosbag2
from rosbags.interfaces import Nodetype
from rosbags.serde import SerdeError
from rosbags.typesys import Stores, TypesysError, get_typestore
from rosbags.typesys.store import Typestore

from sim.episode import RecordedEpisode
from sim.writers import topics
from sim.writers.atomic import atomic_output
from sim.writers.options import WriterOptions
from sim.writers.ros_messages import Fields, episode_messages
from sim.writers.validate import check_episode

_LIBRARY_ERRORS: tuple[type[BaseException], ...] = (
    OSError,
    rosbag1.WriterError,
    rosbag2.WriterError,
    SerdeError,
    TypesysError,
    sqlite3.Error,
    ValueError,
    cv2.error,
)

_STORAGE = {"sqlite3": rosbag2.StoragePlugin.SQLITE3, "mcap": rosbag2.StoragePlugin.MCAP}

# rosbag2 metadata v8 stores QoS profiles as a YAML string, the form Humble-era rosbag2 parses;
# v9 (Jazzy) nests them as a list.
_ROSBAG2_VERSION: Literal[8] = 8
# Every rosbag2 folder has it: an existing folder with it may be replaced by a new bag.
_ROSBAG2_MARKER = "metadata.yaml"


def _base_value(base: str, value: Any) -> Any:
    if value is not None:
        return value
    return "" if base == "string" else 0


def _sequence_value(base: str, value: Any) -> Any:
    if base == "string":
        return list(value or [])
    if isinstance(value, bytes):
        return np.frombuffer(value, dtype=np.uint8)
    return np.asarray([] if value is None else value, dtype=np.dtype(base))


def to_rosbags(typestore: Typestore, msgtype: str, fields: Fields) -> object:
    """A rosbags message object of `msgtype` from neutral fields; absent fields get ROS defaults.

    Driven by the typestore's field definitions, so the same fields build the ROS 1 variant of
    a type (e.g. Header with `seq`) as well as the ROS 2 one.
    """
    kwargs: dict[str, Any] = {}
    # rosbags types a field as a union tagged by its node type, which mypy cannot narrow by tag
    fielddefs: Any = typestore.fielddefs[msgtype][1]
    for name, (nodetype, arg) in fielddefs:
        value = fields.get(name)
        if nodetype == Nodetype.NAME:
            kwargs[name] = to_rosbags(typestore, arg, value or {})
        elif nodetype == Nodetype.BASE:
            kwargs[name] = _base_value(arg[0], value)
        else:
            (item_type, item_arg), _ = arg
            if item_type == Nodetype.BASE:
                kwargs[name] = _sequence_value(item_arg[0], value)
            else:
                kwargs[name] = [to_rosbags(typestore, item_arg, item) for item in value or []]
    return typestore.types[msgtype](**kwargs)


def _with_seq(fields: Fields, seq: int) -> Fields:
    """ROS 1 headers carry a per-topic sequence number, which ROS 1 publishers fill in."""
    header: Mapping[str, Any] | None = fields.get("header")
    return fields if header is None else {**fields, "header": {**header, "seq": seq}}


def write_rosbag1(episode: RecordedEpisode, path: str | Path, options: WriterOptions) -> None:
    """Write `episode` as one ROS 1 .bag file at `path` (atomically, uncompressed chunks)."""
    check_episode(episode)
    typestore = get_typestore(Stores.ROS1_NOETIC)
    types = topics.topic_types(tuple(episode.images), options.image_encoding)
    with (
        atomic_output(Path(path), library_errors=_LIBRARY_ERRORS) as tmp,
        rosbag1.Writer(tmp) as writer,
    ):
        connections = {
            topic: writer.add_connection(topic, msgtype, typestore=typestore)
            for topic, msgtype in types.items()
        }
        seq: Counter[str] = Counter()
        for message in episode_messages(episode, options):
            fields = _with_seq(message.fields, seq[message.topic])
            seq[message.topic] += 1
            data = typestore.serialize_ros1(
                to_rosbags(typestore, message.msgtype, fields), message.msgtype
            )
            writer.write(connections[message.topic], message.log_time_ns, data)


def write_rosbag2(episode: RecordedEpisode, path: str | Path, options: WriterOptions) -> None:
    """Write `episode` as a rosbag2 folder at `path` (atomically; replaces an existing bag)."""
    check_episode(episode)
    typestore = get_typestore(Stores.ROS2_HUMBLE)
    types = topics.topic_types(tuple(episode.images), options.image_encoding)
    storage = _STORAGE[options.rosbag2_storage]
    with (
        atomic_output(
            Path(path), folder_marker=_ROSBAG2_MARKER, library_errors=_LIBRARY_ERRORS
        ) as tmp,
        rosbag2.Writer(tmp, version=_ROSBAG2_VERSION, storage_plugin=storage) as writer,
    ):
        connections = {
            topic: writer.add_connection(topic, msgtype, typestore=typestore)
            for topic, msgtype in types.items()
        }
        for message in episode_messages(episode, options):
            data = typestore.serialize_cdr(
                to_rosbags(typestore, message.msgtype, message.fields), message.msgtype
            )
            writer.write(connections[message.topic], message.log_time_ns, data)
