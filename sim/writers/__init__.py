"""Demo file writers: one `RecordedEpisode` -> an hdf5, mcap, rosbag1 or rosbag2 recording.

`write_episode(episode, path, fmt, options)` picks the writer from `FORMATS`; every writer
builds its output under a temporary name and moves it into place only when it is complete.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from types import MappingProxyType
from typing import Protocol

from sim.episode import RecordedEpisode
from sim.errors import SimError
from sim.writers.hdf5 import write_hdf5
from sim.writers.mcap import write_mcap
from sim.writers.options import WriterOptions
from sim.writers.rosbag import write_rosbag1, write_rosbag2


class EpisodeWriter(Protocol):
    def __call__(
        self, episode: RecordedEpisode, path: str | Path, options: WriterOptions
    ) -> None: ...


FORMATS: Mapping[str, EpisodeWriter] = MappingProxyType(
    {
        "hdf5": write_hdf5,
        "mcap": write_mcap,
        "rosbag1": write_rosbag1,
        "rosbag2": write_rosbag2,
    }
)

# File suffix of each format; rosbag2 is a folder named after the stem.
_SUFFIXES: Mapping[str, str] = MappingProxyType(
    {"hdf5": ".hdf5", "mcap": ".mcap", "rosbag1": ".bag", "rosbag2": ""}
)


def _check_format(fmt: str) -> None:
    if fmt not in FORMATS:
        raise SimError(f"unknown demo format {fmt!r}; known: {', '.join(FORMATS)}")


def output_name(stem: str, fmt: str) -> str:
    """The file (or, for rosbag2, folder) name a demo called `stem` gets in format `fmt`."""
    _check_format(fmt)
    return f"{stem}{_SUFFIXES[fmt]}"


def write_episode(
    episode: RecordedEpisode,
    path: str | Path,
    fmt: str,
    options: WriterOptions | None = None,
) -> Path:
    """Write `episode` to `path` in format `fmt`; returns `path` as a Path.

    Raises SimError (naming the file) when the episode is malformed or the write fails; no
    file is then left under `path`, nor a temporary one beside it.
    """
    _check_format(fmt)
    target = Path(path)
    FORMATS[fmt](episode, target, WriterOptions() if options is None else options)
    return target


__all__ = [
    "FORMATS",
    "EpisodeWriter",
    "WriterOptions",
    "output_name",
    "write_episode",
]
