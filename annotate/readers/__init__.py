"""Readers: every recording format into the canonical demo, chosen by format name.

One subpackage a family of formats (`hdf5`, `ros` for MCAP and bags, `lerobot`); the helpers
more than one family uses (`topic_map`, `sync`, `gripper`, `video`) sit beside them.
"""

from __future__ import annotations

from annotate.errors import AnnotateError
from annotate.readers.base import Inspection, Reader, ReadOptions, StreamInfo
from annotate.readers.detect import FORMATS, detect, iter_inputs
from annotate.readers.hdf5 import Hdf5Reader
from annotate.readers.lerobot import LeRobotReader
from annotate.readers.ros import McapReader, RosbagReader


def get_reader(fmt: str) -> Reader:
    """A reader for format `fmt` (one of `FORMATS`)."""
    readers: dict[str, Reader] = {
        "hdf5": Hdf5Reader(),
        "mcap": McapReader(),
        "rosbag1": RosbagReader("rosbag1"),
        "rosbag2": RosbagReader("rosbag2"),
        "lerobot": LeRobotReader(),
    }
    if fmt not in readers:
        raise AnnotateError(f"unknown format {fmt!r}; known: {', '.join(FORMATS)}")
    return readers[fmt]


__all__ = [
    "FORMATS",
    "Inspection",
    "ReadOptions",
    "Reader",
    "StreamInfo",
    "detect",
    "get_reader",
    "iter_inputs",
]
