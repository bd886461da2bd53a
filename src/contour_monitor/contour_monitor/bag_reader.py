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

import os
import struct
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path

from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile, McapError, UnsupportedCompressionError
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Footer, Header, Message, MessageIndex, Metadata, Schema, Statistics
from mcap.stream_reader import StreamReader, get_chunk_data_stream

__all__ = ["BagContents", "BagError", "mcap_file_of", "read_bag"]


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


def read_bag(path: str | os.PathLike[str], on_message: OnMessage | None = None) -> BagContents:
    """Read the recording at ``path`` (an ``.mcap`` file or a bag directory) as far as it is readable.

    Without ``on_message`` every message is kept in :attr:`BagContents.messages`; with it, each is
    handed to it in file order and none is kept.

    Raises
    ------
    BagError
        If ``path`` is not a recording at all: missing, empty, not an MCAP file.
    """
    mcap = mcap_file_of(path)
    size = mcap.stat().st_size
    if size == 0:
        raise BagError(f"{str(mcap)!r} is empty (0 bytes): not even an MCAP header was written")
    with _open_stream(mcap) as stream:
        records = _StreamReader(stream, emit_chunks=True, record_size_limit=size).records
        try:
            first = next(records)
        except _UNREADABLE as exc:
            raise BagError(f"{str(mcap)!r} is not an MCAP file ({exc or type(exc).__name__})") from None
        if not isinstance(first, Header):
            raise BagError(f"{str(mcap)!r} does not start with an MCAP header")
        bag = BagContents(mcap, first.profile, first.library, file_size=size)
        try:
            _read_records(bag, records, stream, on_message)
        except _CallerError as exc:
            raise exc.__cause__ from None
    return bag


class _CallerError(Exception):
    """Carries an exception of ``on_message`` past the handlers of a damaged file (its ``__cause__``)."""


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


def _chunk_bytes(chunk: Chunk) -> bytes:
    """The records of a chunk, decompressed by the ``mcap`` library; a compression it does not know
    is unreadable (the library would take such a chunk as uncompressed)."""
    if chunk.compression not in ("", "zstd", "lz4"):
        raise UnsupportedCompressionError(chunk.compression)
    data, size = get_chunk_data_stream(chunk)
    return data.read(size)


def _chunk_records(chunk: Chunk) -> list:
    """The schemas, channels and messages of a chunk, in order: a :class:`Schema` or :class:`Channel`
    record, or a message as ``(channel id, sequence, log time, publish time, payload)``. Raises
    ``ValueError`` for a record that runs past the chunk's end, so that the chunk is taken whole or
    not at all."""
    data = _chunk_bytes(chunk)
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


def _read_records(bag: BagContents, records, stream, on_message: OnMessage | None) -> None:
    """Read the records after the header into ``bag`` until the footer or the first unreadable one."""
    counts_by_channel: dict[int, int] | None = None
    counts = bag.counts
    read = 0

    def take(channel_id: int, sequence: int, log_time: int, publish_time: int, data: bytes) -> bool:
        nonlocal read
        channel = bag.channels.get(channel_id)
        if channel is None:
            bag.problem = f"a message of channel {channel_id}, which no channel record defines"
            return False
        counts[channel.topic] = counts.get(channel.topic, 0) + 1
        read += 1
        if on_message is None:
            # Message's fields in their declared order: channel_id, log_time, data, publish_time, sequence
            bag.messages.append((channel, Message(channel_id, log_time, data, publish_time, sequence)))
        else:
            try:
                on_message(bag, channel, log_time, sequence, data)
            except Exception as exc:
                raise _CallerError from exc
        return True

    try:
        for record in records:
            if isinstance(record, Chunk):
                for inner in _chunk_records(record):
                    if isinstance(inner, tuple):
                        if not take(*inner):
                            return
                    else:
                        _define(bag, inner)
            elif isinstance(record, Message):
                if not take(
                    record.channel_id, record.sequence, record.log_time, record.publish_time, record.data
                ):
                    return
            elif isinstance(record, Schema | Channel):
                _define(bag, record)
            elif isinstance(record, Metadata):
                bag.metadata.setdefault(record.name, []).append(dict(record.metadata))
            elif isinstance(record, Statistics):
                counts_by_channel = dict(record.channel_message_counts)
            elif isinstance(record, Footer):
                bag.complete = True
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
    _finish(bag, counts_by_channel)


def _define(bag: BagContents, record: Schema | Channel) -> None:
    if isinstance(record, Schema):
        bag.schemas[record.id] = record
    else:
        bag.channels[record.id] = record


def _finish(bag: BagContents, counts_by_channel: dict[int, int] | None) -> None:
    """After the last record read: why the file is incomplete, or the summary's counts by topic."""
    if not bag.complete:
        bag.problem = f"cut short: the file ends after {bag.bytes_read} bytes without a footer"
    elif counts_by_channel is not None:
        bag.summary_counts = {
            bag.channels[cid].topic: n for cid, n in counts_by_channel.items() if cid in bag.channels
        }
