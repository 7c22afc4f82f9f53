"""The reader interface: every recording format yields canonical `Demo`s one at a time."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

from annotate.demo import Demo


@dataclass(frozen=True)
class ReadOptions:
    """Settings shared by the readers (all optional).

    topic_map: YAML mapping roles to topics/fields (bags, MCAP, LeRobot); None = defaults and
        autodetection by message type.
    sync_rate: resample onto this rate (Hz) instead of the reference camera.
    staleness: default as-of window (s); a frame whose stream is older is dropped.
    typestore: rosbags type store (e.g. "ros2_humble", "ros1_noetic") for bags without embedded
        message definitions.
    salvage: read the complete chunks of a truncated MCAP file instead of failing.
    filter_key: robomimic `mask/<filter_key>` demo list to read.
    derive_actions: a bag or MCAP without an action stream gets actions derived from its
        end-effector poses and gripper opening (`annotate.derive`) instead of failing.
    """

    topic_map: Path | None = None
    sync_rate: float | None = None
    staleness: float = 0.15
    typestore: str | None = None
    salvage: bool = False
    filter_key: str | None = None
    derive_actions: bool = False


@dataclass(frozen=True)
class StreamInfo:
    """One stream of an input as `inspect` reports it; times in seconds since the epoch or 0."""

    topic: str
    type: str
    count: int
    rate_hz: float
    start: float
    end: float
    role: str | None = None


@dataclass(frozen=True)
class Inspection:
    """What an input holds and how it maps onto the canonical demo."""

    path: str
    format: str
    episodes: int
    streams: tuple[StreamInfo, ...]
    missing: tuple[str, ...] = ()
    notes: tuple[str, ...] = ()


@dataclass(frozen=True)
class EpisodeShape:
    """What an episode's streams give the shard layout, known from metadata and at most the
    first message of a stream (no frame decoded): the cameras, the number of arm joints, the
    action width, and the object observation's column names (None: the input has none)."""

    cameras: tuple[str, ...]
    joints: int
    action_dim: int
    objects: tuple[str, ...] | None = None


class Reader(Protocol):
    """A format: `probe` recognises an input cheaply, `episodes` streams its demos."""

    # Read-only, so that a reader may declare a narrower type (RosbagReader's Literal).
    @property
    def name(self) -> str:
        """The format name (one of `FORMATS`)."""
        ...

    def probe(self, path: Path) -> bool:
        """True if `path` (a file or folder) looks like this format (suffix, magic, markers)."""
        ...

    def episodes(self, path: Path, options: ReadOptions) -> Iterator[Demo]:
        """The demos in `path`, one at a time, validated; raises `BadInputError`."""
        ...

    def inspect(self, path: Path, options: ReadOptions) -> Inspection:
        """Streams, counts, rates and role mapping, without decoding every message."""
        ...

    def shapes(self, path: Path, options: ReadOptions) -> tuple[EpisodeShape, ...]:
        """The distinct shapes of the episodes `episodes` would yield, in episode order;
        raises `BadInputError` where the input cannot tell (reading it names the damage)."""
        ...
