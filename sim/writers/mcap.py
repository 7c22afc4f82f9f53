"""MCAP writer: the episode's ROS message stream as ROS 2 CDR through mcap_ros2 (profile ros2)."""

from __future__ import annotations

import struct
from collections import Counter
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from mcap.exceptions import McapError
from mcap.records import Schema
from mcap_ros2.writer import Writer
from rosbags.typesys import Stores, TypesysError, get_typestore

from sim.episode import RecordedEpisode
from sim.writers import topics
from sim.writers.atomic import atomic_output
from sim.writers.options import WriterOptions
from sim.writers.ros_messages import episode_messages
from sim.writers.validate import check_episode

_LIBRARY_ERRORS: tuple[type[BaseException], ...] = (
    OSError,
    McapError,
    TypesysError,
    ValueError,
    struct.error,
    cv2.error,
)

# Uncompressed bytes per chunk. mcap's 1 MiB default makes a short demo one chunk (a 64 px Lift
# demo is ~400 KiB of messages), so a truncated file (a crash, a full disk, a cut copy) salvages
# nothing; at 128 KiB a cut loses only the chunk it falls in (a few camera steps), for files
# ~10 % larger at 64 px (zstd restarts each chunk). A constant: files stay byte-reproducible.
CHUNK_SIZE = 128 * 1024


def _plain(value: Any) -> Any:
    """The values mcap_ros2's encoder accepts: bytes for uint8[], lists for other arrays."""
    if isinstance(value, Mapping):
        return {key: _plain(item) for key, item in value.items()}
    if isinstance(value, np.ndarray):
        return value.tobytes() if value.dtype == np.uint8 else value.tolist()
    if isinstance(value, list | tuple):
        return [_plain(item) for item in value]
    return value


def write_mcap(episode: RecordedEpisode, path: str | Path, options: WriterOptions) -> None:
    """Write `episode` as one .mcap file at `path` (atomically)."""
    check_episode(episode)
    # The schema text comes from the same typestore the rosbag2 writer serializes with, so the
    # MCAP and rosbag2 files describe their messages identically (ROS 2 `===`-joined .msg text).
    typestore = get_typestore(Stores.ROS2_HUMBLE)
    types = topics.topic_types(tuple(episode.images), options.image_encoding)
    with atomic_output(Path(path), library_errors=_LIBRARY_ERRORS) as tmp, tmp.open("wb") as out:
        writer = Writer(out, chunk_size=CHUNK_SIZE)
        schemas: dict[str, Schema] = {}
        for msgtype in types.values():
            if msgtype not in schemas:
                text, _ = typestore.generate_msgdef(msgtype, ros_version=2)
                schemas[msgtype] = writer.register_msgdef(msgtype, text)
        sequence: Counter[str] = Counter()
        for message in episode_messages(episode, options):
            writer.write_message(
                message.topic,
                schemas[message.msgtype],
                _plain(message.fields),
                # Explicit times: mcap_ros2 would otherwise stamp messages with the wall clock.
                log_time=message.log_time_ns,
                publish_time=message.log_time_ns,
                sequence=sequence[message.topic],
            )
            sequence[message.topic] += 1
        writer.finish()
