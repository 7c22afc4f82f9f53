"""The ROS bag readers: ROS 1 `.bag` files and ROS 2 bag folders (sqlite3 or mcap storage).

A bag (file or folder, split bags included) is one episode. `inspect` lists topics with the raw
rosbags readers, which need no message types, so it works on any valid bag; messages are
decoded through `rosbags.highlevel.AnyReader`, with the `ReadOptions.typestore` for bags that
carry no message definitions. `episodes` opens the bag once, with AnyReader, and reads it in one
pass (the raw listing only explains a bag that does not open). A rosbag2 storage that yields
fewer messages than its metadata.yaml promises was cut short and is refused.
"""

from __future__ import annotations

import contextlib
import sqlite3
import struct
from collections.abc import Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path, PurePath
from typing import Any, Literal, NoReturn

import apsw
import numpy as np
import yaml
from rosbags import rosbag1, rosbag2
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.interfaces import Connection
from rosbags.serde import SerdeError
from rosbags.typesys import Stores, TypesysError, get_typestore
from rosbags.typesys.store import Typestore

try:  # the zstd rosbags decompresses mcap chunks with (stdlib from Python 3.14)
    from compression.zstd import ZstdError  # type: ignore[import-not-found]
except ImportError:
    from backports.zstd import ZstdError

from annotate.demo import Demo, Source, file_sha256
from annotate.errors import BadInputError
from annotate.readers.base import EpisodeShape, Inspection, ReadOptions
from annotate.readers.ros.demo import TopicMessages, build_demo, episode_shape
from annotate.readers.ros.messages import Kind, canonical_type, joint_state, stamp_ns
from annotate.readers.ros.roles import (
    TopicInfo,
    assign_roles,
    candidate_topics,
    check_not_empty,
    missing_reason,
    read_topics,
    settle_roles,
    stream_info,
)
from annotate.readers.topic_map import TopicMap, load_topic_map

BagFormat = Literal["rosbag1", "rosbag2"]
ROSBAG1_MAGIC = b"#ROSBAG V2.0\n"
SQLITE_MAGIC = b"SQLite format 3\x00"
METADATA = "metadata.yaml"
# What rosbags and its storage back ends raise on damaged bags (apsw, rosbags' sqlite binding,
# for .db3 files; the mcap storage's struct/EOF/zstd errors; lz4 for compressed ROS 1 chunks).
LIBRARY_ERRORS: tuple[type[Exception], ...] = (
    AnyReaderError,
    rosbag1.ReaderError,
    rosbag2.ReaderError,
    SerdeError,
    TypesysError,
    apsw.Error,
    ZstdError,
    sqlite3.Error,
    yaml.YAMLError,
    struct.error,
    EOFError,
    OSError,
    ValueError,
    KeyError,
    IndexError,
    TypeError,
    AttributeError,
    RuntimeError,
    AssertionError,
    MemoryError,
    ArithmeticError,  # OverflowError from absurd lengths in damaged records
)
# A named tuple, not `except (BadInputError, *LIBRARY_ERRORS)`: mypy cannot type a starred tuple
# in an except clause.
_OPEN_ERRORS: tuple[type[Exception], ...] = (BadInputError, *LIBRARY_ERRORS)
_NO_DEFINITIONS = "no type definitions"
_YAML_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def _reason(err: BaseException) -> str:
    # rosbags quotes whole message definitions in parse errors: keep the line readable.
    text = " ".join(str(err).split()) or type(err).__name__
    if "index looks damaged" in text:  # rosbags' words for a ROS 1 bag without its index
        return (
            "the bag's index at its end is missing or damaged (a recording stopped without "
            "closing the bag, or a copy cut short); rebuild it with ROS 1's `rosbag reindex` "
            "if the recording matters, or copy the bag again"
        )
    return text if len(text) <= 240 else text[:237] + "..."


@contextmanager
def _boundary(path: Path, what: str) -> Iterator[None]:
    try:
        yield
    except LIBRARY_ERRORS as err:
        raise BadInputError(str(path), f"cannot read {what}: {_reason(err)}") from err


def bag_path(path: Path) -> Path:
    """The bag a path stands for: a storage file inside a rosbag2 folder means the folder."""
    if path.is_file() and path.suffix != ".bag" and (path.parent / METADATA).is_file():
        return path.parent
    return path


def typestore_for(path: Path, name: str | None) -> Typestore | None:
    """The rosbags type store named by `--typestore` ("ros2_humble", "ROS1_NOETIC")."""
    if name is None:
        return None
    try:
        return get_typestore(Stores(name.lower()))
    except ValueError as err:
        known = ", ".join(s.value for s in Stores if s not in (Stores.EMPTY, Stores.LATEST))
        raise BadInputError(str(path), f"unknown typestore {name!r}; known: {known}") from err


def _raw_reader(path: Path, fmt: BagFormat) -> rosbag1.Reader | rosbag2.Reader:
    return rosbag1.Reader(path) if fmt == "rosbag1" else rosbag2.Reader(path)


def _bag_info(bag: Path) -> dict[str, Any]:
    """metadata.yaml's `rosbag2_bagfile_information` (errors are the caller's to translate)."""
    text = (bag / METADATA).read_text(encoding="utf-8")
    try:
        # libyaml's loader where PyYAML has it: the pure-Python one takes milliseconds per bag.
        info = yaml.load(text, Loader=_YAML_LOADER)
    except yaml.YAMLError:
        info = yaml.safe_load(text)  # as before: its error message (libyaml words it otherwise)
    info = info["rosbag2_bagfile_information"]
    if not isinstance(info, dict):
        raise ValueError(f"{METADATA} holds no rosbag2_bagfile_information mapping")
    return info


def _storage_files(bag: Path, info: dict[str, Any]) -> list[Path]:
    return [bag / PurePath(name).name for name in info["relative_file_paths"]]


def _metadata(bag: Path) -> dict[str, Any] | None:
    """A rosbag2 folder's bag information; None for a bag file."""
    return _bag_info(bag) if bag.is_dir() else None


def _reads_storage_files(info: dict[str, Any] | None) -> bool:
    """Whether AnyReader gets the storage files, not the folder (see `storage_paths`)."""
    if info is None:
        return False
    compressed = str(info.get("compression_mode") or "").lower() not in ("", "none")
    return info.get("storage_identifier") == "mcap" and not compressed


def storage_paths(bag: Path, info: dict[str, Any] | None) -> list[Path]:
    """What to hand AnyReader: the bag, or an uncompressed mcap-storage bag's .mcap files.

    rosbags matches a folder's messages to metadata.yaml's topics by QoS profile too; when a
    recorder wrote other QoS into the .mcap than into metadata.yaml (ros2/rosbag2's own talker
    test bag) the folder reads as empty, while the storage files read fine on their own.
    `info` is the folder's `_metadata`.
    """
    if info is None or not _reads_storage_files(info):
        return [bag]
    return _storage_files(bag, info)


def _topic_infos(connections: Sequence[Connection]) -> list[TopicInfo]:
    """One entry per topic: ROS 1 bags hold a connection per publisher (/tf from ten nodes)."""
    infos: dict[str, TopicInfo] = {}
    for conn in connections:
        msgtype = canonical_type(conn.msgtype)
        old = infos.get(conn.topic)
        count = conn.msgcount + (old.count if old else 0)
        infos[conn.topic] = TopicInfo(conn.topic, msgtype if old is None else old.type, count)
    return list(infos.values())


def _spans(reader: rosbag1.Reader | rosbag2.Reader) -> dict[str, tuple[int, int]]:
    """First and last log time per topic: ROS 1 from its index, rosbag2 by a raw pass."""
    spans: dict[str, tuple[int, int]] = {}

    def add(topic: str, low: int, high: int) -> None:
        old = spans.get(topic, (low, high))
        spans[topic] = (min(old[0], low), max(old[1], high))

    if isinstance(reader, rosbag1.Reader):
        for conn in reader.connections:
            times = [entry.time for entry in reader.indexes.get(conn.id, [])]
            if times:
                add(conn.topic, min(times), max(times))
    else:
        for conn, time, _ in reader.messages():
            add(conn.topic, time, time)
    return spans


def check_sqlite_size(path: Path) -> None:
    """Refuse a .db3 shorter than its header says: sqlite reads a cut file's lost tail pages
    as empty, so a cut that spares the messages' pages would otherwise go unnoticed."""
    with open(path, "rb") as handle:
        header = handle.read(100)
    if len(header) < 100 or not header.startswith(SQLITE_MAGIC):
        raise BadInputError(str(path), "not an SQLite database (truncated or damaged .db3)")
    page_size = int.from_bytes(header[16:18], "big")
    page_size = 65536 if page_size == 1 else page_size
    pages = int.from_bytes(header[28:32], "big")
    # The page count is trusted only when the writer kept it current (SQLite file format,
    # "in-header database size": valid-for number == change counter).
    current = header[92:96] == header[24:28]
    size = path.stat().st_size
    if current and pages and size < pages * page_size:
        raise BadInputError(
            str(path), f"truncated .db3: {size} bytes, its header says {pages * page_size}"
        )


def _sqlite_files(bag: Path, info: dict[str, Any] | None) -> list[Path]:
    if info is None:
        return [bag] if bag.suffix == ".db3" else []
    if info.get("storage_identifier") != "sqlite3":
        return []
    # A missing file is left to rosbags, which names every missing one.
    return [file for file in _storage_files(bag, info) if file.exists()]


def _rosbag2_spans(bag: Path, info: dict[str, Any] | None) -> dict[str, tuple[int, int]]:
    spans: dict[str, tuple[int, int]] = {}
    for path in storage_paths(bag, info):
        with rosbag2.Reader(path) as reader:
            for topic, (low, high) in _spans(reader).items():
                old = spans.get(topic, (low, high))
                spans[topic] = (min(old[0], low), max(old[1], high))
    return spans


RawMessage = tuple[Connection, int, bytes]  # what AnyReader.messages yields


class _Decoder:
    """AnyReader over one bag, opened with the typestore fallback."""

    def __init__(self, reader: AnyReader) -> None:
        self.reader = reader

    def connections(self, topics: set[str]) -> list[Connection]:
        return [c for c in self.reader.connections if c.topic in topics]

    def first(self, topic: str) -> Any | None:
        for conn, _, raw in self.reader.messages(connections=self.connections({topic})):
            return self.reader.deserialize(raw, conn.msgtype)
        return None

    def joint_names(self, infos: Sequence[TopicInfo]) -> dict[str, tuple[str, ...]]:
        """Names of each JointState topic's first message, each read alone (`inspect`)."""
        names: dict[str, tuple[str, ...]] = {}
        for info in infos:
            if info.kind is Kind.JOINT_STATE and info.count > 0:
                first = self.first(info.topic)
                if first is not None:
                    names[info.topic] = joint_state(first)[0]
        return names

    def names_of(self, first: Mapping[str, RawMessage]) -> dict[str, tuple[str, ...]]:
        """Names of the JointState messages `first` (per topic, as `messages` yields them)."""
        return {
            topic: joint_state(self.reader.deserialize(raw, conn.msgtype))[0]
            for topic, (conn, _, raw) in first.items()
        }


def _open_any(path: Path, info: dict[str, Any] | None, typestore: Typestore | None) -> _Decoder:
    """The open AnyReader of bag `path` (`info`: its `_metadata`); the caller closes it."""
    try:
        reader = AnyReader(storage_paths(path, info), default_typestore=typestore)
        reader.open()
    except AnyReaderError as err:
        if _NO_DEFINITIONS in str(err).lower():
            raise BadInputError(
                str(path),
                "the bag has no embedded message definitions: pass --typestore "
                "(e.g. ros2_humble, ros1_noetic) to decode it",
            ) from err
        raise
    return _Decoder(reader)


@contextmanager
def _any_reader(
    path: Path, info: dict[str, Any] | None, typestore: Typestore | None
) -> Iterator[_Decoder]:
    decoder = _open_any(path, info, typestore)
    try:
        yield decoder
    finally:
        decoder.reader.close()


class RosbagReader:
    """ROS 1 bags (name "rosbag1") or ROS 2 bags (name "rosbag2"): one instance per format."""

    def __init__(self, name: BagFormat = "rosbag2") -> None:
        if name not in ("rosbag1", "rosbag2"):
            raise ValueError(f"RosbagReader is rosbag1 or rosbag2, not {name!r}")
        self.name: BagFormat = name

    def probe(self, path: Path) -> bool:
        if self.name == "rosbag2":
            if path.is_dir():
                return (path / METADATA).is_file()
            return path.is_file() and (path.suffix == ".db3" or _head(path) == SQLITE_MAGIC)
        return path.is_file() and (
            _head(path).startswith(ROSBAG1_MAGIC) or path.suffix.lower() == ".bag"
        )

    def _checked(self, bag: Path) -> dict[str, Any] | None:
        """The checks before opening a bag; returns its `_metadata`."""
        if bag.is_file() and bag.stat().st_size == 0:
            raise BadInputError(str(bag), "empty file")
        with _boundary(bag, self.name):
            info = _metadata(bag) if self.name == "rosbag2" else None
            if self.name == "rosbag2":
                for storage in _sqlite_files(bag, info):
                    check_sqlite_size(storage)
        return info

    def _listing(
        self, bag: Path, info: dict[str, Any] | None, spans: bool
    ) -> tuple[list[TopicInfo], dict[str, tuple[int, int]]]:
        """Topics from the raw readers, which need no message types; with `spans` the first
        and last log time per topic (for rosbag2 a pass over every message)."""
        with _boundary(bag, self.name):
            with _raw_reader(bag, self.name) as reader:
                infos = _topic_infos(reader.connections)
                if spans and self.name == "rosbag1":
                    return infos, _spans(reader)
            return infos, _rosbag2_spans(bag, info) if spans else {}

    def _refuse(
        self, bag: Path, info: dict[str, Any] | None, topic_map: TopicMap, err: Exception
    ) -> NoReturn:
        """Why a bag does not open: what its listing lacks first, else `err` itself."""
        infos, _ = self._listing(bag, info, spans=False)
        check_not_empty(str(bag), infos)
        roles = assign_roles(infos, topic_map)
        if roles.missing():
            raise BadInputError(str(bag), missing_reason(roles)) from err
        if isinstance(err, BadInputError):
            raise err
        raise BadInputError(str(bag), f"cannot read {self.name}: {_reason(err)}") from err

    def episodes(self, path: Path, options: ReadOptions) -> Iterator[Demo]:
        topic_map = load_topic_map(options.topic_map)
        bag = bag_path(path)
        info = self._checked(bag)
        # The bag is opened once, by AnyReader, whose connections list it. Where it does not
        # open (no definitions, a bad --typestore, damage), `_refuse` lists it with the raw
        # readers so that an empty bag or missing roles are named first, as `inspect` would.
        try:
            decoder = _open_any(bag, info, typestore_for(bag, options.typestore))
        except _OPEN_ERRORS as err:
            self._refuse(bag, info, topic_map, err)
        with _boundary(bag, self.name), contextlib.closing(decoder.reader):
            infos = self._infos(bag, info, decoder)
            check_not_empty(str(bag), infos)
            # JointState names only take roles away: what the types lack is missing anyway.
            roles = assign_roles(infos, topic_map)
            if roles.missing(options.derive_actions):
                raise BadInputError(str(bag), missing_reason(roles))
            candidates = decoder.connections(candidate_topics(infos, topic_map))
            stream = ((c.topic, (c, t, raw)) for c, t, raw in decoder.reader.messages(candidates))
            roles, messages = settle_roles(infos, topic_map, stream, decoder.names_of)
            if roles.missing(options.derive_actions):
                raise BadInputError(str(bag), missing_reason(roles))
            promised = {i.topic: i.count for i in infos}
            topics = self._decode(bag, decoder, messages, read_topics(roles), promised)
        source = Source(str(bag), self.name, file_sha256(bag), bag.name)
        yield build_demo(source, roles, topics, topic_map, options)

    def _infos(self, bag: Path, info: dict[str, Any] | None, decoder: _Decoder) -> list[TopicInfo]:
        """The topics and counts: AnyReader's connections, metadata.yaml's for a folder.

        AnyReader reads an mcap-storage folder's .mcap files (`storage_paths`), so their
        listing comes from the folder's raw reader, as metadata.yaml counts them.
        """
        if not _reads_storage_files(info):
            return _topic_infos(decoder.reader.connections)
        with _raw_reader(bag, self.name) as reader:
            return _topic_infos(reader.connections)

    def _decode(
        self,
        bag: Path,
        decoder: _Decoder,
        messages: Iterable[tuple[str, RawMessage]],
        wanted: set[str],
        promised: dict[str, int],
    ) -> dict[str, TopicMessages]:
        stamps: dict[str, list[int]] = {t: [] for t in wanted}
        decoded: dict[str, list[Any]] = {t: [] for t in wanted}
        for topic, (conn, time, raw) in messages:
            try:
                message = decoder.reader.deserialize(raw, conn.msgtype)
                stamps[topic].append(stamp_ns(message, time))
            except LIBRARY_ERRORS as err:
                reason = f"cannot decode message logged at {time} ns: {_reason(err)}"
                raise BadInputError(str(bag), reason, topic=topic) from err
            decoded[topic].append(message)
        if self.name == "rosbag2":
            # rosbag2 counts come from metadata.yaml: a storage file cut short reads "fine"
            # as long as sqlite finds intact pages, so compare.
            for topic in wanted:
                if len(decoded[topic]) < promised.get(topic, 0):
                    raise BadInputError(
                        str(bag),
                        f"{METADATA} promises {promised[topic]} messages, the storage holds "
                        f"{len(decoded[topic])} (truncated bag?)",
                        topic=topic,
                    )
        types = {c.topic: canonical_type(c.msgtype) for c in decoder.connections(wanted)}
        return {
            t: TopicMessages(t, types.get(t, ""), np.array(stamps[t], dtype=np.int64), decoded[t])
            for t in wanted
        }

    def shapes(self, path: Path, options: ReadOptions) -> tuple[EpisodeShape, ...]:
        """The bag's shape: its roles and the first joints and action messages, read alone."""
        topic_map = load_topic_map(options.topic_map)
        bag = bag_path(path)
        info = self._checked(bag)
        typestore = typestore_for(bag, options.typestore)
        with _boundary(bag, self.name), _any_reader(bag, info, typestore) as decoder:
            infos = self._infos(bag, info, decoder)
            check_not_empty(str(bag), infos)
            roles = assign_roles(infos, topic_map, decoder.joint_names(infos))
            wanted = {t for t in (roles.joints, roles.action) if t is not None}
            first = {topic: decoder.first(topic) for topic in wanted}
            types = {c.topic: canonical_type(c.msgtype) for c in decoder.connections(wanted)}
        return (episode_shape(str(bag), roles, first, types, options),)

    def inspect(self, path: Path, options: ReadOptions) -> Inspection:
        topic_map = load_topic_map(options.topic_map)
        bag = bag_path(path)
        info = self._checked(bag)
        infos, spans = self._listing(bag, info, spans=True)
        notes: list[str] = []
        try:
            typestore = typestore_for(bag, options.typestore)
            with _boundary(bag, self.name), _any_reader(bag, info, typestore) as decoder:
                roles = assign_roles(infos, topic_map, decoder.joint_names(infos))
        except BadInputError as err:
            # Listing worked, decoding does not: report the topics by type alone.
            notes.append(f"messages not decoded ({err.reason}); roles from message types only")
            roles = assign_roles(infos, topic_map)
        topic_roles = roles.topic_roles()
        streams = tuple(
            stream_info(info, *spans.get(info.topic, (0, 0)), topic_roles.get(info.topic))
            for info in sorted(infos, key=lambda i: i.topic)
        )
        return Inspection(str(bag), self.name, 1, streams, roles.missing(), (*notes, *roles.notes))


def _head(path: Path) -> bytes:
    with open(path, "rb") as handle:
        return handle.read(16)
