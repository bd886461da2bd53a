"""Reading any MCAP recording record by record, whole or cut short, and saying which it is.

A recording whose writer was killed (SIGKILL, a crash, a full disk) has no summary, statistics or
footer, and may end inside a record. :func:`read_bag` does not need them: it reads the file from the
start, record by record (each chunk decompressed as it comes), keeps every schema, channel, message and
metadata record it finds, and stops at the first record it cannot read. :attr:`BagContents.complete`
says whether it reached the footer; :attr:`BagContents.problem` says, in one line, why not. A complete
file's summary statistics (the message count of each channel) are kept, so that a caller can check
them against the messages it read.

:func:`read_bag` keeps every message; given ``on_message`` it hands each one over as it is read and keeps
none, so that a long recording is read in the memory of what the caller keeps of it. The records
inside a chunk are split here (``struct`` over the decompressed bytes) rather than by the ``mcap``
library's per-field stream, which costs about 10 µs a message: a chunk is taken whole or not at all,
and one whose records do not fill it exactly is unreadable (the library would read a record that
overruns its chunk as far as it goes). An exception raised by ``on_message`` is the caller's: it
propagates as it is, never taken for a damaged file.

A path that is not a recording at all (missing, empty, not an MCAP, a directory holding no or several
``.mcap`` files) raises :class:`BagError` with one line naming it. A rosbag2 bag directory
(``metadata.yaml`` beside one ``.mcap``) is read through its ``.mcap``.

Nothing here imports rclpy.
"""

from __future__ import annotations

import heapq
import os
import struct
import zlib
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path

from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile, McapError, UnsupportedCompressionError
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Footer, Header, Message, MessageIndex, Metadata, Schema, Statistics
from mcap.stream_reader import StreamReader, get_chunk_data_stream

__all__ = ["BagContents", "BagError", "BagStream", "mcap_file_of", "messages_in_log_time_order", "read_bag"]


class BagError(ValueError):
    """The path is not a readable recording; the message names it and says why."""


def mcap_file_of(path: str | os.PathLike[str]) -> Path:
    """The ``.mcap`` file of a recording: ``path`` itself, or the single one in a bag directory."""
    p = Path(path)
    if p.is_dir():
        files = sorted(p.glob("*.mcap"))
        if len(files) != 1:
            raise BagError(f"{str(p)!r} holds {len(files)} .mcap files, expected one")
        return files[0]
    if not p.exists():
        raise BagError(f"{str(p)!r} does not exist")
    return p


@dataclass
class BagContents:
    """Every record read from one MCAP file, in file order."""

    path: Path  #: the ``.mcap`` file read
    profile: str  #: the header's profile (``ros2`` for rosbag2 and this project)
    library: str  #: the header's writer library
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    messages: list[tuple[Channel, Message]] = field(default_factory=list)  #: empty given ``on_message``
    counts: dict[str, int] = field(default_factory=dict)  #: messages read, per topic
    metadata: dict[str, list[dict[str, str]]] = field(default_factory=dict)  #: name -> records, in order
    summary_counts: dict[str, int] | None = None  #: per topic, from the summary's statistics
    counts_by_channel: dict[int, int] | None = None  #: by channel id, as the statistics record has them
    complete: bool = False  #: the footer was reached
    problem: str | None = None  #: why the file is not complete, one line
    bytes_read: int = 0  #: offset of the end of the last record read whole
    file_size: int = 0

    def topic_types(self) -> dict[str, str]:
        """Topic -> schema name (``pkg/msg/Type``; empty for a channel without schema)."""
        out = {}
        for ch in self.channels.values():
            schema = self.schemas.get(ch.schema_id)
            out[ch.topic] = schema.name if schema is not None else ""
        return out

    def message_counts(self) -> dict[str, int]:
        """Messages read, per topic."""
        return dict(self.counts)

    def last_metadata(self, name: str) -> dict[str, str] | None:
        """The last metadata record called ``name`` (rosbag2 writes one at open and one at close)."""
        records = self.metadata.get(name)
        return records[-1] if records else None


_UNREADABLE = (McapError, EOFError, struct.error, ValueError, KeyError, zlib.error, MemoryError)


def _open_stream(path: Path):
    try:
        stream = open(path, "rb")  # noqa: SIM115 - closed by read_bag
    except OSError as exc:
        raise BagError(f"cannot open {str(path)!r}: {exc.strerror or exc}") from None
    return stream


#: ``on_message(bag, channel, log_time_ns, sequence, payload)``: one message, as it is read (``bag``
#: holds the schemas, channels and metadata read so far).
OnMessage = Callable[["BagContents", Channel, int, int, bytes], None]


def read_bag(
    path: str | os.PathLike[str], on_message: OnMessage | None = None, validate_crcs: bool = False
) -> BagContents:
    """Read the recording at ``path`` (an ``.mcap`` file or a bag directory) as far as it is readable.

    Without ``on_message`` every message is kept in :attr:`BagContents.messages`; with it, each is
    handed to it in file order and none is kept. ``validate_crcs``: a chunk or data section whose CRC
    does not match ends the reading there, as a damaged record does.

    Raises
    ------
    BagError
        If ``path`` is not a recording at all: missing, empty, not an MCAP file.
    """
    stream = BagStream(path, validate_crcs)
    bag = stream.contents
    for channel, log_time, sequence, data in stream:
        if on_message is None:
            # Message's fields in their declared order: channel_id, log_time, data, publish_time, sequence
            bag.messages.append((channel, Message(channel.id, log_time, data, stream.publish_time, sequence)))
        else:
            on_message(bag, channel, log_time, sequence, data)
    return bag


def messages_in_log_time_order(
    path: str | os.PathLike[str], topics: Iterable[str] | None = None
) -> Iterator[tuple[int, Channel, bytes]]:
    """``(log time ns, channel, payload)`` of the messages of ``topics`` (None: all) of a complete
    recording, in log-time order, ties in file order (chunk by chunk, record by record), as rosbag2
    plays them.

    Through the summary's chunk indexes: the chunks are taken in the order of their first log time, a
    chunk once no message waiting can come after its first, and only the messages of the chunks whose
    times overlap the one being played wait in memory (a recording's monitor topics, written after the
    ticks they belong to, overlap the ticks' chunks), each chunk split as :func:`read_bag` splits it.
    A file without chunk indexes is left to the ``mcap`` library's reader.
    """
    wanted_topics = None if topics is None else set(topics)
    with open(mcap_file_of(path), "rb") as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        if summary is None or not summary.chunk_indexes:
            for _, channel, message in reader.iter_messages(wanted_topics, log_time_order=True):
                yield message.log_time, channel, message.data
            return
        channels = summary.channels
        wanted = {cid for cid, ch in channels.items() if wanted_topics is None or ch.topic in wanted_topics}
        chunks = sorted(summary.chunk_indexes, key=lambda c: (c.message_start_time, c.chunk_start_offset))
        waiting: list[tuple[int, int, int, int, bytes]] = []  # a heap: log time, chunk, record, channel, data
        next_chunk = 0
        while next_chunk < len(chunks) or waiting:
            while next_chunk < len(chunks) and (
                not waiting or chunks[next_chunk].message_start_time <= waiting[0][0]
            ):
                index = chunks[next_chunk]
                next_chunk += 1
                if index.message_index_offsets and not wanted & index.message_index_offsets.keys():
                    continue  # none of the topics in it
                stream.seek(index.chunk_start_offset + _RECORD_HEAD.size)
                chunk = Chunk.read(ReadDataStream(stream))
                for position, record in enumerate(_chunk_records(chunk)):
                    if isinstance(record, tuple) and record[0] in wanted:
                        channel_id, _, log_time, _, data = record
                        heapq.heappush(
                            waiting, (log_time, index.chunk_start_offset, position, channel_id, data)
                        )
            log_time, _, _, channel_id, data = heapq.heappop(waiting)
            yield log_time, channels[channel_id], data


class BagStream:
    """One pass over the recording at ``path``: iterating yields each message as ``(channel, log time
    ns, sequence, payload)`` in file order; :attr:`contents` holds the header, schemas, channels and
    metadata read so far (never the messages) and, once the iteration is over, whether the footer was
    reached and why not. The file is open from the construction to the end of the iteration.

    Raises
    ------
    BagError
        At construction, if ``path`` is not a recording at all: missing, empty, not an MCAP file.
    """

    def __init__(self, path: str | os.PathLike[str], validate_crcs: bool = False) -> None:
        mcap = mcap_file_of(path)
        size = mcap.stat().st_size
        if size == 0:
            raise BagError(f"{str(mcap)!r} is empty (0 bytes): not even an MCAP header was written")
        self._stream = _open_stream(mcap)
        self._validate_crcs = validate_crcs
        self._records = _StreamReader(
            self._stream, emit_chunks=True, record_size_limit=size, validate_crcs=validate_crcs
        ).records
        try:
            first = next(self._records)
        except _UNREADABLE as exc:
            self._stream.close()
            raise BagError(f"{str(mcap)!r} is not an MCAP file ({exc or type(exc).__name__})") from None
        if not isinstance(first, Header):
            self._stream.close()
            raise BagError(f"{str(mcap)!r} does not start with an MCAP header")
        self.contents = BagContents(mcap, first.profile, first.library, file_size=size)
        self.publish_time = 0  #: the publish time of the message last yielded

    def __iter__(self) -> Iterator[tuple[Channel, int, int, bytes]]:
        try:
            yield from self._messages()
        finally:
            self._stream.close()

    def _messages(self) -> Iterator[tuple[Channel, int, int, bytes]]:
        """The messages after the header, until the footer or the first unreadable record."""
        bag, stream = self.contents, self._stream
        counts, channels = bag.counts, bag.channels
        read = 0
        try:
            for record in self._records:
                if isinstance(record, Chunk):
                    inner_records = _chunk_records(record, self._validate_crcs)
                elif isinstance(record, Message):
                    m = record
                    inner_records = [(m.channel_id, m.sequence, m.log_time, m.publish_time, m.data)]
                else:
                    _note(bag, record)
                    bag.bytes_read = stream.tell()
                    continue
                for inner in inner_records:
                    if not isinstance(inner, tuple):
                        _define(bag, inner)
                        continue
                    channel_id, sequence, log_time, self.publish_time, data = inner
                    channel = channels.get(channel_id)
                    if channel is None:
                        bag.problem = f"a message of channel {channel_id}, which no channel record defines"
                        return
                    counts[channel.topic] = counts.get(channel.topic, 0) + 1
                    read += 1
                    yield channel, log_time, sequence, data
                bag.bytes_read = stream.tell()
        except _UNREADABLE as exc:
            if isinstance(exc, EndOfFile):
                at_end = bag.bytes_read == bag.file_size
                ending = ": the file ends there" if at_end else ": the rest is a record cut short"
            else:
                ending = f", the rest unreadable ({str(exc) or type(exc).__name__})"
            bag.problem = (
                f"cut short: no footer or summary; read sequentially, {read} messages up to byte "
                f"{bag.bytes_read} of {bag.file_size}{ending}"
            )
            return
        _finish(bag)


def _note(bag: BagContents, record) -> None:
    """A record outside the messages: a definition, metadata, the statistics, the footer."""
    if isinstance(record, Schema | Channel):
        _define(bag, record)
    elif isinstance(record, Metadata):
        bag.metadata.setdefault(record.name, []).append(dict(record.metadata))
    elif isinstance(record, Statistics):
        bag.counts_by_channel = dict(record.channel_message_counts)
    elif isinstance(record, Footer):
        bag.complete = True


_SKIPPED_INDEX = MessageIndex(channel_id=0, records=[])


class _StreamReader(StreamReader):
    """The ``mcap`` library's record stream, without parsing the indexes: a file is read from the
    start, so they are not needed, and parsing a chunk's message indexes cost as much as its messages."""

    def _read_record(self, opcode: int, length: int):
        if opcode in (Opcode.MESSAGE_INDEX, Opcode.CHUNK_INDEX):
            self._stream.read(length)
            return _SKIPPED_INDEX  # yielded, so that the bytes read count it
        return super()._read_record(opcode, length)


_MESSAGE_HEAD = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_RECORD_HEAD = struct.Struct("<BQ")  # opcode, length


def _chunk_bytes(chunk: Chunk, validate_crc: bool) -> bytes:
    """The records of a chunk, decompressed by the ``mcap`` library; a compression it does not know
    is unreadable (the library would take such a chunk as uncompressed)."""
    if chunk.compression not in ("", "zstd", "lz4"):
        raise UnsupportedCompressionError(chunk.compression)
    data, size = get_chunk_data_stream(chunk, validate_crc=validate_crc)
    return data.read(size)


def _chunk_records(chunk: Chunk, validate_crc: bool = False) -> list:
    """The schemas, channels and messages of a chunk, in order: a :class:`Schema` or :class:`Channel`
    record, or a message as ``(channel id, sequence, log time, publish time, payload)``. Raises
    ``ValueError`` for a record that runs past the chunk's end, so that the chunk is taken whole or
    not at all."""
    data = _chunk_bytes(chunk, validate_crc)
    out: list = []
    pos, end = 0, len(data)
    message, schema, channel = Opcode.MESSAGE, Opcode.SCHEMA, Opcode.CHANNEL
    while pos < end:
        opcode, length = _RECORD_HEAD.unpack_from(data, pos)
        body, pos = pos + 9, pos + 9 + length
        if pos > end:
            raise ValueError(f"a record of {length} bytes runs past the end of its chunk")
        if opcode == message:
            if length < _MESSAGE_HEAD.size:
                raise ValueError(f"a message record of {length} bytes")
            out.append((*_MESSAGE_HEAD.unpack_from(data, body), data[body + _MESSAGE_HEAD.size : pos]))
        elif opcode in (schema, channel):
            try:
                record = (Schema if opcode == schema else Channel).read(
                    ReadDataStream(BytesIO(data[body:pos]))
                )
            except (McapError, struct.error, ValueError) as exc:
                kind = "schema" if opcode == schema else "channel"
                raise ValueError(
                    f"a {kind} record of a chunk is damaged ({exc or type(exc).__name__})"
                ) from None
            out.append(record)
    return out


def _define(bag: BagContents, record: Schema | Channel) -> None:
    if isinstance(record, Schema):
        bag.schemas[record.id] = record
    else:
        bag.channels[record.id] = record


def _finish(bag: BagContents) -> None:
    """After the last record read: why the file is incomplete, or the summary's counts by topic."""
    if not bag.complete:
        bag.problem = f"cut short: the file ends after {bag.bytes_read} bytes without a footer"
    elif bag.counts_by_channel is not None:
        bag.summary_counts = {
            bag.channels[cid].topic: n for cid, n in bag.counts_by_channel.items() if cid in bag.channels
        }
