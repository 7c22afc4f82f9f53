"""The MCAP reader: ROS 2 (CDR) and JSON/Foxglove channels -> one canonical `Demo` per file.

A file is one episode. Topics are listed from the summary section (statistics for counts;
`inspect` takes time spans from the message indexes) without decoding; then one pass over the
chunks settles the roles on the first JointState message and decodes only the role topics:
`cdr` channels through mcap_ros2, `json` channels with `json.loads` (Foxglove schemas and
generic JSON poses). With `ReadOptions.salvage` a truncated file is read record by record up to
the first damaged one, and the report says how much was kept.
"""

from __future__ import annotations

import functools
import json
import struct
from collections.abc import Callable, Container, Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path
from typing import IO, Any

import numpy as np
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile, McapError, RecordLengthLimitExceeded
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import Channel, Chunk, ChunkIndex, Message, MessageIndex, Schema
from mcap.stream_reader import (
    CRCValidationError,
    StreamReader,
    breakup_chunk,
    get_chunk_data_stream,
)
from mcap.summary import Summary
from mcap_ros2.decoder import DecoderFactory

from annotate.demo import Demo, Source, file_sha256
from annotate.errors import BadInputError
from annotate.readers.base import EpisodeShape, Inspection, ReadOptions
from annotate.readers.ros.demo import TopicMessages, build_demo, episode_shape
from annotate.readers.ros.messages import Kind, joint_state, stamp_ns
from annotate.readers.ros.roles import (
    Roles,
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

MCAP_MAGIC = b"\x89MCAP0\r\n"
# What mcap, its decompressors and decoders raise on damaged input (zstd's own error class,
# lz4's RuntimeError; struct and EOF errors from short records).
LIBRARY_ERRORS: tuple[type[Exception], ...] = (
    McapError,
    zstandard.ZstdError,
    struct.error,
    EOFError,
    OSError,
    ValueError,
    KeyError,
    IndexError,
    TypeError,
    RuntimeError,
    AssertionError,
    MemoryError,
    ArithmeticError,  # OverflowError from absurd lengths in damaged records
)
_RECORD = struct.Struct("<BQ")  # every record: opcode, content length
_MESSAGE = struct.Struct("<HIQQ")  # a message: channel id, sequence, log time, publish time


def _reason(err: BaseException) -> str:
    return " ".join(str(err).split()) or type(err).__name__


def _plain(err: BaseException) -> str:
    """A library error as a reason a person can act on: what is wrong with the file, without
    the parser's internal numbers (a garbage length field reads as 10^19 bytes)."""
    if _cut_short(err):
        return "the file ends inside a record (cut short while recording or copying)"
    if isinstance(err, RecordLengthLimitExceeded):
        return "a record's length field is garbage (the file is cut short or overwritten there)"
    if isinstance(err, CRCValidationError):
        return "a chunk's checksum does not match its bytes (the data is corrupted)"
    return _reason(err)


class _Damaged(Exception):
    """The file's structure is damaged (`_boundary` words it and says whether --salvage helps)."""


# Named tuples of exception classes rather than `except (*LIBRARY_ERRORS, X)`: mypy cannot type a
# starred tuple in an except clause.
_READ_ERRORS: tuple[type[Exception], ...] = (*LIBRARY_ERRORS, _Damaged)
_DECODE_ERRORS: tuple[type[Exception], ...] = (*LIBRARY_ERRORS, BadInputError)


def _salvage_hint(path: Path, options: ReadOptions) -> str:
    """How the error message ends: the exact repair where --salvage reads a demo, else why not.

    It tries the salvage (the error path only: a read of the whole file once more).
    """
    try:
        frames = sum(d.length for d in McapReader().episodes(path, replace(options, salvage=True)))
    except BadInputError as err:
        if "salvaged 0 messages" in err.reason:
            why = "no chunk before the damage is complete"
        else:
            why = "its complete chunks do not hold a usable demo"
        return f"; --salvage cannot repair it ({why}): copy or record the file again"
    return f"; rerun with --salvage to read the {frames} frames in its complete chunks"


@contextmanager
def _boundary(path: Path, options: ReadOptions) -> Iterator[None]:
    try:
        yield
    except _READ_ERRORS as err:
        reason = f"cannot read MCAP: {_plain(err)}"
        if isinstance(err, _Damaged):
            reason = str(err)
        hint = "" if options.salvage else _salvage_hint(path, options)
        raise BadInputError(str(path), f"{reason}{hint}") from err


@dataclass(frozen=True)
class _Listing:
    """What a file holds, per channel id.

    `messages` only after a salvaging scan; `spans` from a linear scan (an indexed file's spans
    come from its message indexes, read only by `inspect`); `summary` for an indexed file, whose
    chunk indexes locate the messages.
    """

    schemas: Mapping[int, Schema]
    channels: Mapping[int, Channel]
    counts: Mapping[int, int]
    spans: Mapping[int, tuple[int, int]] | None = None
    summary: Summary | None = None
    messages: Sequence[Message] | None = None
    warnings: tuple[str, ...] = ()

    def schema(self, channel: Channel) -> Schema | None:
        return self.schemas.get(channel.schema_id)

    def type_of(self, channel: Channel) -> str:
        schema = self.schema(channel)
        return schema.name if schema is not None else channel.message_encoding

    def json_fields(self, channel: Channel) -> frozenset[str]:
        schema = self.schema(channel)
        if channel.message_encoding != "json" or schema is None or schema.encoding != "jsonschema":
            return frozenset()
        try:
            properties = json.loads(schema.data).get("properties", {})
        except (ValueError, AttributeError):
            return frozenset()
        return frozenset(properties) if isinstance(properties, dict) else frozenset()

    def topic_infos(self) -> list[TopicInfo]:
        infos: dict[str, TopicInfo] = {}
        for cid, channel in self.channels.items():
            count = self.counts.get(cid, 0)
            if channel.topic in infos:  # one topic over several channels
                old = infos[channel.topic]
                infos[channel.topic] = TopicInfo(old.topic, old.type, old.count + count)
            else:
                infos[channel.topic] = TopicInfo(
                    channel.topic, self.type_of(channel), count, self.json_fields(channel)
                )
        return list(infos.values())


def _cut_short(err: BaseException) -> bool:
    return isinstance(err, EndOfFile | struct.error | EOFError)


def _linear(handle: IO[bytes], path: Path, salvage: bool, keep: bool) -> _Listing:
    """Scan records in file order; with `salvage`, stop at the first damaged record."""
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    counts: dict[int, int] = {}
    spans: dict[int, tuple[int, int]] = {}
    kept: list[Message] = []
    chunks = 0
    handle.seek(0)
    stream = StreamReader(handle, emit_chunks=True, validate_crcs=True)

    def take(record: object) -> None:
        if isinstance(record, Schema):
            schemas[record.id] = record
        elif isinstance(record, Channel):
            channels[record.id] = record
        elif isinstance(record, Message) and record.channel_id in channels:
            cid, time = record.channel_id, record.log_time
            counts[cid] = counts.get(cid, 0) + 1
            low, high = spans.get(cid, (time, time))
            spans[cid] = (min(low, time), max(high, time))
            if keep:
                kept.append(record)

    good = 0  # end of the last whole record: what a salvage keeps
    try:
        for record in stream.records:
            if isinstance(record, Chunk):
                # A chunk counts only once it is whole and its CRC matches.
                for inner in breakup_chunk(record, validate_crc=True):
                    take(inner)
                chunks += 1
            else:
                take(record)
            good = handle.tell()
    except LIBRARY_ERRORS as err:
        if not salvage:
            raise
        reason = _plain(err)
        warning = (
            f"salvaged {sum(counts.values())} messages in {chunks} complete chunks "
            f"(the first {good} of {path.stat().st_size} bytes) of a damaged MCAP: {reason}"
        )
        return _Listing(schemas, channels, counts, spans, messages=kept, warnings=(warning,))
    return _Listing(schemas, channels, counts, spans, messages=kept if keep else None)


def _indexed(handle: IO[bytes], path: Path) -> _Listing | None:
    """Schemas, channels and counts from the summary section; None without an index."""
    try:
        summary = SeekingReader(handle, validate_crcs=True).get_summary()
    except LIBRARY_ERRORS as err:
        # Whatever the parser met where the footer should be, the end of the file is missing.
        raise _Damaged(
            "no valid footer at the end of the MCAP: the file is cut short (or its end is "
            "overwritten)"
        ) from err
    if summary is None or summary.statistics is None or not summary.chunk_indexes:
        return None
    counts = dict(summary.statistics.channel_message_counts)
    return _Listing(summary.schemas, summary.channels, counts, summary=summary)


def _index_spans(handle: IO[bytes], summary: Summary) -> dict[int, tuple[int, int]]:
    """First and last log time per channel, from the message indexes (no chunk is read)."""
    spans: dict[int, tuple[int, int]] = {}
    for chunk_index in summary.chunk_indexes:
        for cid, offset in chunk_index.message_index_offsets.items():
            handle.seek(offset)
            record = next(StreamReader(handle, skip_magic=True).records)
            if not isinstance(record, MessageIndex) or not record.records:
                continue
            times = [time for time, _ in record.records]
            low, high = spans.get(cid, (min(times), max(times)))
            spans[cid] = (min(low, *times), max(high, *times))
    return spans


def _listing(handle: IO[bytes], path: Path, salvage: bool, keep: bool) -> _Listing:
    head = handle.read(len(MCAP_MAGIC))
    if head != MCAP_MAGIC:
        if not head:
            raise BadInputError(str(path), "empty file")
        if MCAP_MAGIC.startswith(head):
            raise BadInputError(str(path), f"truncated MCAP: {len(head)} bytes, inside its magic")
        raise BadInputError(str(path), "not an MCAP file (wrong magic bytes)")
    handle.seek(0)
    if not salvage:
        listing = _indexed(handle, path)
        if listing is not None:
            return listing
    return _linear(handle, path, salvage, keep)


@functools.lru_cache(maxsize=256)
def _schema_decoder(
    message_encoding: str, name: str, encoding: str, data: bytes
) -> Callable[[bytes], Any] | None:
    """mcap_ros2's decoder for a schema, or None where it reads no such messages.

    Building one parses the message definitions, which costs about as much as decoding a
    short file's messages; a folder of recordings repeats the same few schemas, so each is
    built once per process (keyed by its text, not by the file's schema id).
    """
    schema = Schema(id=0, data=data, encoding=encoding, name=name)
    return DecoderFactory().decoder_for(message_encoding, schema)


class _Decoders:
    """One decoder per channel: mcap_ros2 for `cdr`, `json.loads` for `json`."""

    def __init__(self, listing: _Listing) -> None:
        self.listing = listing
        self.cache: dict[int, Callable[[bytes], Any]] = {}

    def decode(self, message: Message) -> Any:
        channel = self.listing.channels[message.channel_id]
        if channel.message_encoding == "json":
            return json.loads(message.data)
        decoder = self.cache.get(channel.id)
        if decoder is None:
            schema = self.listing.schema(channel)
            if schema is not None:
                decoder = _schema_decoder(
                    channel.message_encoding, schema.name, schema.encoding, schema.data
                )
            if decoder is None:
                encoding = schema.encoding if schema else "none"
                raise McapError(
                    f"unsupported encoding {channel.message_encoding!r} (schema {encoding!r}); "
                    "only ROS 2 cdr (ros2msg) and json are read"
                )
            self.cache[channel.id] = decoder
        return decoder(message.data)


def _chunk_messages(
    handle: IO[bytes], index: ChunkIndex, channels: Container[int]
) -> Iterator[Message]:
    """The messages of `channels` in one chunk, in record order.

    One struct pass over the decompressed records: mcap's SeekingReader parses each record
    through a stream object (most of its time for small messages) and reads every chunk
    before it yields the first message.
    """
    handle.seek(index.chunk_start_offset + _RECORD.size)
    chunk = Chunk.read(ReadDataStream(handle))
    stream, size = get_chunk_data_stream(chunk, validate_crc=True)
    records = stream.read(size)
    end = 0
    while end < size:
        opcode, length = _RECORD.unpack_from(records, end)
        start, end = end + _RECORD.size, end + _RECORD.size + length
        if end > size:
            raise McapError(f"a record of {length} bytes runs past the end of its chunk")
        if opcode != Opcode.MESSAGE:
            continue  # schemas and channels come from the summary
        if length < _MESSAGE.size:
            raise McapError(f"a message record of {length} bytes is shorter than its header")
        channel, sequence, log_time, publish_time = _MESSAGE.unpack_from(records, start)
        if channel in channels:
            data = records[start + _MESSAGE.size : end]
            yield Message(channel, log_time, data, publish_time, sequence)


def _messages(handle: IO[bytes], listing: _Listing, topics: set[str]) -> Iterator[Message]:
    """The messages of `topics` in file order (chunk by chunk), undecoded."""
    channels = {cid for cid, ch in listing.channels.items() if ch.topic in topics}
    if listing.messages is not None:
        yield from (m for m in listing.messages if m.channel_id in channels)
        return
    if listing.summary is None:  # no chunk index: mcap reads the records in file order
        handle.seek(0)
        reader = SeekingReader(handle, validate_crcs=True)
        for _, _, message in reader.iter_messages(topics=sorted(topics), log_time_order=False):
            yield message
        return
    for index in listing.summary.chunk_indexes:
        # A chunk without message indexes may hold anything; the others list their channels.
        offsets = index.message_index_offsets
        if not offsets or any(cid in offsets for cid in channels):
            yield from _chunk_messages(handle, index, channels)


def _joint_names(
    decoders: _Decoders, infos: Sequence[TopicInfo], first: Mapping[str, Message]
) -> dict[str, tuple[str, ...]]:
    """Names of the first message of each JointState topic (skipped when undecodable)."""
    names: dict[str, tuple[str, ...]] = {}
    for info in infos:
        message = first.get(info.topic)
        if info.kind is not Kind.JOINT_STATE or message is None:
            continue
        try:
            names[info.topic] = joint_state(decoders.decode(message))[0]
        except _DECODE_ERRORS:
            continue  # inspect reports the topic anyway; reading it names the error
    return names


def _roles(handle: IO[bytes], listing: _Listing, decoders: _Decoders, topic_map: TopicMap) -> Roles:
    """Roles from the listing and the first message of each JointState topic, read alone."""
    infos = listing.topic_infos()
    first: dict[str, Message] = {}
    for info in infos:
        if info.kind is not Kind.JOINT_STATE or info.count == 0:
            continue
        try:
            message = next(_messages(handle, listing, {info.topic}), None)
        except LIBRARY_ERRORS:
            continue  # a damaged chunk: the names stay unknown, reading the topic names it
        if message is not None:
            first[info.topic] = message
    return assign_roles(infos, topic_map, _joint_names(decoders, infos, first))


def _decode_topics(
    path: Path,
    listing: _Listing,
    decoders: _Decoders,
    messages: Iterable[tuple[str, Message]],
    topics: set[str],
) -> dict[str, TopicMessages]:
    """Decode the (topic, message) pairs of `topics` in file order, stamps with them."""
    stamps: dict[str, list[int]] = {t: [] for t in topics}
    decoded: dict[str, list[Any]] = {t: [] for t in topics}
    for topic, message in messages:
        try:
            value = decoders.decode(message)
            stamps[topic].append(stamp_ns(value, message.log_time))
        except LIBRARY_ERRORS as err:
            reason = f"cannot decode message logged at {message.log_time} ns: {_reason(err)}"
            raise BadInputError(str(path), reason, topic=topic) from err
        decoded[topic].append(value)
    types = {ch.topic: listing.type_of(ch) for ch in listing.channels.values()}
    return {
        t: TopicMessages(t, types.get(t, ""), np.array(stamps[t], dtype=np.int64), decoded[t])
        for t in topics
    }


class McapReader:
    """`.mcap` files written by ROS 2 (`ros2 bag record -s mcap`), Foxglove or our recorder."""

    name = "mcap"

    def probe(self, path: Path) -> bool:
        if not path.is_file():
            return False
        with open(path, "rb") as handle:
            head = handle.read(len(MCAP_MAGIC))
        return head == MCAP_MAGIC or (not head and path.suffix.lower() == ".mcap")

    def episodes(self, path: Path, options: ReadOptions) -> Iterator[Demo]:
        topic_map = load_topic_map(options.topic_map)
        with _boundary(path, options), open(path, "rb") as handle:
            listing = _listing(handle, path, options.salvage, keep=options.salvage)
            infos = listing.topic_infos()
            check_not_empty(str(path), infos, listing.warnings)
            decoders = _Decoders(listing)
            if assign_roles(infos, topic_map).missing(options.derive_actions):
                # JointState names only take roles away: report what is missing with them.
                roles = _roles(handle, listing, decoders, topic_map)
                raise BadInputError(
                    str(path), "; ".join([missing_reason(roles), *listing.warnings])
                )
            # One pass: the roles settle on the first JointState messages, then only the
            # topics they read are decoded.
            topic_of = {cid: ch.topic for cid, ch in listing.channels.items()}
            candidates = candidate_topics(infos, topic_map)
            stream = ((topic_of[m.channel_id], m) for m in _messages(handle, listing, candidates))
            roles, messages = settle_roles(
                infos, topic_map, stream, lambda first: _joint_names(decoders, infos, first)
            )
            if roles.missing(options.derive_actions):
                raise BadInputError(
                    str(path), "; ".join([missing_reason(roles), *listing.warnings])
                )
            topics = _decode_topics(path, listing, decoders, messages, read_topics(roles))
            source = Source(str(path), self.name, file_sha256(path), path.name)
            demo = build_demo(source, roles, topics, topic_map, options, listing.warnings)
        yield demo

    def shapes(self, path: Path, options: ReadOptions) -> tuple[EpisodeShape, ...]:
        """The file's shape: its roles and the first joints and action messages, read alone."""
        topic_map = load_topic_map(options.topic_map)
        with _boundary(path, options), open(path, "rb") as handle:
            listing = _listing(handle, path, options.salvage, keep=options.salvage)
            check_not_empty(str(path), listing.topic_infos(), listing.warnings)
            decoders = _Decoders(listing)
            roles = _roles(handle, listing, decoders, topic_map)
            first: dict[str, Any] = {}
            for topic in {t for t in (roles.joints, roles.action) if t is not None}:
                message = next(_messages(handle, listing, {topic}), None)
                first[topic] = None if message is None else decoders.decode(message)
            types = {ch.topic: listing.type_of(ch) for ch in listing.channels.values()}
        return (episode_shape(str(path), roles, first, types, options),)

    def inspect(self, path: Path, options: ReadOptions) -> Inspection:
        topic_map = load_topic_map(options.topic_map)
        with _boundary(path, options), open(path, "rb") as handle:
            listing = _listing(handle, path, options.salvage, keep=False)
            infos = listing.topic_infos()
            roles = _roles(handle, listing, _Decoders(listing), topic_map)
            spans = listing.spans
            if spans is None:
                assert listing.summary is not None  # an indexed listing
                spans = _index_spans(handle, listing.summary)
        by_topic: dict[str, tuple[int, int]] = {}
        for cid, (low, high) in spans.items():
            if cid not in listing.channels:
                continue  # an index naming no channel: a damaged summary
            topic = listing.channels[cid].topic
            old = by_topic.get(topic, (low, high))
            by_topic[topic] = (min(old[0], low), max(old[1], high))
        topic_roles = roles.topic_roles()
        streams = []
        for info in sorted(infos, key=lambda i: i.topic):
            low, high = by_topic.get(info.topic, (0, 0))
            streams.append(stream_info(info, low, high, topic_roles.get(info.topic)))
        unsupported = sorted(
            {
                ch.message_encoding
                for ch in listing.channels.values()
                if ch.message_encoding not in ("cdr", "json")
            }
        )
        notes = [*listing.warnings, *roles.notes]
        if unsupported:
            notes.append(f"channels with unsupported encodings {unsupported} are listed only")
        return Inspection(str(path), self.name, 1, tuple(streams), roles.missing(), tuple(notes))
