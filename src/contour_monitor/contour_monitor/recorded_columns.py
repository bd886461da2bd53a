"""The per-tick messages of a recording, decoded as they are read into columns of numbers.

A 10-minute run records about 7 million per-tick messages. Decoded by ``mcap_ros2`` into Python
objects and kept, they took about 1.3 KB and 32 µs each, so that reading such a run back took 9 GB.
Here each message of the three per-tick types (``sensor_msgs/JointState``,
``geometry_msgs/Vector3Stamped``, ``rosgraph_msgs/Clock``) goes into typed arrays as it is read
(about 140 bytes and 6 µs a message in all, ``bench/read_back.py``); the low-rate topics
(diagnostics, statistics, the program's description) are kept as ``mcap_ros2`` objects.

The CDR payload (XCDR1, little-endian) is read exactly as ``mcap_ros2``'s ``CdrReader`` reads it:
alignment counted from the end of the 4-byte encapsulation header, a string's length counting its
NUL, an empty string of length 0 or 1, bytes past the last field ignored. Messages of one topic
nearly all share one layout (the same frame id and joint names, so the same offsets), which is
unpacked by one precompiled ``struct`` once it has been checked. Whatever is not read that way (a
big-endian payload, one that runs short or is not UTF-8, a schema other than the standard
``ros2msg`` definition) is decoded by ``mcap_ros2``, so that it is accepted or refused as
``mcap_ros2`` would; a schema ``mcap_ros2`` cannot parse makes its channel's messages undecodable.

Nothing here imports rclpy.
"""

from __future__ import annotations

import struct
from array import array
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from mcap_ros2.decoder import DecoderFactory

from contour_monitor.message_definitions import full_message_definition

__all__ = [
    "UNDECODABLE",
    "Columns",
    "Decoding",
    "JointColumns",
    "ObjectColumn",
    "StampColumns",
    "VectorColumns",
    "column_for",
    "decoding_for",
]

_STAMP = struct.Struct("<iI")  # builtin_interfaces/Time: int32 sec, uint32 nanosec
_U32 = struct.Struct("<I")
_STAMP_END = 12  # encapsulation header (4) + stamp (8): where every layout's fixed bytes begin

JOINT_STATE = "sensor_msgs/msg/JointState"
VECTOR3_STAMPED = "geometry_msgs/msg/Vector3Stamped"
CLOCK = "rosgraph_msgs/msg/Clock"

#: The fields of each type, in CDR order: the stamp, then strings, then numbers.
_FIELDS = {
    JOINT_STATE: ("stamp", "string", "strings", "f64s", "f64s", "f64s"),
    VECTOR3_STAMPED: ("stamp", "string", "f64", "f64", "f64"),
    CLOCK: ("stamp",),
}


class _NotReadHereError(Exception):
    """The payload is not one this module reads itself: ``mcap_ros2`` decides."""


def _aligned(offset: int, size: int) -> int:
    return offset + (-(offset - 4)) % size


def _string(data: bytes, offset: int) -> tuple[int, str]:
    offset = _aligned(offset, 4)
    (length,) = _U32.unpack_from(data, offset)
    offset += 4
    if length <= 1:
        return offset + length, ""
    if offset + length > len(data):
        raise _NotReadHereError
    return offset + length, data[offset : offset + length - 1].decode("utf-8")


def _strings(data: bytes, offset: int) -> tuple[int, tuple[str, ...]]:
    """A ``string[]`` at ``offset``: the offset after it, and its strings."""
    offset = _aligned(offset, 4)
    (n,) = _U32.unpack_from(data, offset)
    offset += 4
    if n > len(data):
        raise _NotReadHereError
    names = []
    for _ in range(n):
        offset, text = _string(data, offset)
        names.append(text)
    return offset, tuple(names)


def _numbers_struct(items: list[tuple[int, str]], start: int) -> struct.Struct:
    """One struct for the numbers at ``(offset, code)`` from ``start`` on, the padding between skipped."""
    fmt, at = "<", start
    for item_offset, code in items:
        fmt += "x" * (item_offset - at) + code
        at = item_offset + struct.calcsize("<" + code)
    return struct.Struct(fmt)


@dataclass(frozen=True)
class _Layout:
    """Payloads of one size whose bytes from the stamp's end to ``numbers_at`` are ``fixed``."""

    size: int
    numbers_at: int
    fixed: bytes
    strings: tuple
    numbers: struct.Struct  #: unpacked at ``numbers_at``: sequence lengths and values, padding skipped
    lengths: tuple[tuple[int, int], ...]  #: (index in the unpacked tuple, the length it must hold)
    #: Where each number field is in the unpacked tuple: ``(start, end)`` of a sequence, an index of
    #: a single number.
    fields: tuple[tuple[int, int] | int, ...]


def _read(data: bytes, fields: tuple[str, ...]) -> tuple[tuple[int, int], list, _Layout]:
    """The stamp, the fields after it and the payload's layout, read as ``CdrReader`` reads them."""
    if len(data) < _STAMP_END or not data[1] & 1:
        raise _NotReadHereError
    stamp = _STAMP.unpack_from(data, 4)
    offset = fixed_end = _STAMP_END
    values: list = []
    strings: list = []
    items: list[tuple[int, str]] = []  # the numbers' (offset, struct code), from fixed_end on
    lengths: list[tuple[int, int]] = []
    number_fields: list[tuple[int, int] | int] = []
    unpacked = 0
    for f in fields[1:]:
        if f == "string":
            offset, text = _string(data, offset)
            strings.append(text)
        elif f == "strings":
            offset, names = _strings(data, offset)
            strings.append(names)
        elif f == "f64s":
            offset = _aligned(offset, 4)
            (n,) = _U32.unpack_from(data, offset)
            items.append((offset, "I"))
            lengths.append((unpacked, n))
            unpacked += 1
            offset += 4
            if n:
                offset = _aligned(offset, 8)
                if offset + 8 * n > len(data):
                    raise _NotReadHereError
                values.append(struct.unpack_from(f"<{n}d", data, offset))
                items.append((offset, f"{n}d"))
                offset += 8 * n
            else:
                values.append(())
            number_fields.append((unpacked, unpacked + n))
            unpacked += n
        else:  # f64
            offset = _aligned(offset, 8)
            values.append(struct.unpack_from("<d", data, offset)[0])
            items.append((offset, "d"))
            number_fields.append(unpacked)
            unpacked += 1
            offset += 8
        if f in ("string", "strings"):
            fixed_end = offset
    layout = _Layout(
        len(data),
        fixed_end,
        data[_STAMP_END:fixed_end],
        tuple(strings),
        _numbers_struct(items, fixed_end),
        tuple(lengths),
        tuple(number_fields),
    )
    return stamp, strings + values, layout


class Columns:
    """One topic's messages: log time, sequence and stamp of each, in file order, and its fields.

    :meth:`add` takes a payload; one it cannot read (nor ``mcap_ros2``) is counted in
    :attr:`undecodable` and left out.
    """

    type_name = ""

    def __init__(self, decoding: Decoding):
        self.log_time = array("q")
        self.sequence = array("q")
        self.stamp_ns = array("q")
        self.undecodable = 0
        self.decoding = decoding  #: of the payloads :meth:`add` is given without one
        self._layout: _Layout | None = None

    def __len__(self) -> int:
        return len(self.stamp_ns)

    def add(self, log_time: int, sequence: int, data: bytes, decoding: Decoding | None = None) -> None:
        """One message: ``data`` read as ``decoding`` says (its channel's; default :attr:`decoding`)."""
        fields = self._fields(data, decoding or self.decoding)
        if fields is None:
            self.undecodable += 1
            return
        (sec, nanosec), rest = fields
        self.log_time.append(log_time)
        self.sequence.append(sequence)
        self.stamp_ns.append(sec * 1_000_000_000 + nanosec)
        self._keep(rest)

    def _fields(self, data: bytes, decoding: Decoding):
        if decoding.fast:
            layout = self._layout
            if layout is not None and len(data) == layout.size and data[1] & 1:
                fields = self._in_layout(data, layout)
                if fields is not None:
                    return fields
            try:
                stamp, rest, self._layout = _read(data, _FIELDS[self.type_name])
                return stamp, rest
            except (_NotReadHereError, struct.error, UnicodeDecodeError):
                pass
        try:
            return self._from_object(decoding.decode(data))
        except Exception:  # noqa: BLE001 - a malformed message of any kind is counted, never raised
            return None

    @staticmethod
    def _in_layout(data: bytes, layout: _Layout):
        """The stamp and fields of a payload of ``layout``'s size, if it has its fixed bytes and the
        lengths of its sequences (else None)."""
        if data[_STAMP_END : layout.numbers_at] != layout.fixed:
            return None
        numbers = layout.numbers.unpack_from(data, layout.numbers_at)
        if any(numbers[i] != n for i, n in layout.lengths):
            return None
        rest = [*layout.strings]
        for f in layout.fields:
            rest.append(numbers[f] if isinstance(f, int) else numbers[f[0] : f[1]])
        return _STAMP.unpack_from(data, 4), rest

    def order(self) -> np.ndarray:
        """Indices of the messages in the order their readers took them: log time (file order on
        ties), or the recorder's order of arrival (its sequence numbers) where they are distinct."""
        log = np.frombuffer(self.log_time, dtype=np.int64)
        order = np.argsort(log, kind="stable")
        seq = np.frombuffer(self.sequence, dtype=np.int64)[order]
        if len(seq) and np.all(np.diff(seq) >= 0):
            return order
        if len(np.unique(seq)) == len(seq):
            return order[np.argsort(seq, kind="stable")]
        return order

    def ticks(self, period: int) -> np.ndarray:
        """The tick of each message's stamp (:func:`cnc_core.timebase.stamp_to_tick`)."""
        return (np.frombuffer(self.stamp_ns, dtype=np.int64) + period // 2) // period

    def _keep(self, rest) -> None:
        raise NotImplementedError

    def _from_object(self, m):
        raise NotImplementedError


class JointColumns(Columns):
    """``sensor_msgs/JointState``: the joint names (as an index into :attr:`names`) and the lengths
    and values of position, velocity and effort."""

    type_name = JOINT_STATE

    def __init__(self, decoding: Decoding):
        super().__init__(decoding)
        self.names: list[tuple[str, ...]] = []
        self._name_ids: dict[tuple[str, ...], int] = {}
        self.name_id = array("q")
        self.lengths = array("q")  # 3 a message
        self.values = array("d")

    def _keep(self, rest) -> None:
        _frame, names, position, velocity, effort = rest
        names = tuple(names)
        nid = self._name_ids.get(names)
        if nid is None:
            nid = self._name_ids[names] = len(self.names)
            self.names.append(names)
        self.name_id.append(nid)
        self.lengths.extend((len(position), len(velocity), len(effort)))
        values = self.values
        values.extend(position)
        values.extend(velocity)
        values.extend(effort)

    def _from_object(self, m):
        stamp = m.header.stamp
        fields = [m.header.frame_id, list(m.name)]
        fields += [[float(v) for v in getattr(m, f)] for f in ("position", "velocity", "effort")]
        return (stamp.sec, stamp.nanosec), fields

    def field_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(lengths, starts, values)``: per message and field (position, velocity, effort) the length
        and the start in ``values``, both ``n × 3``."""
        lengths = np.frombuffer(self.lengths, dtype=np.int64).reshape(-1, 3)
        ends = np.cumsum(lengths.ravel()).reshape(-1, 3)
        return lengths, ends - lengths, np.frombuffer(self.values, dtype=np.float64)


class VectorColumns(Columns):
    """``geometry_msgs/Vector3Stamped``: x, y, z, ``n × 3``."""

    type_name = VECTOR3_STAMPED

    def __init__(self, decoding: Decoding):
        super().__init__(decoding)
        self.values = array("d")

    def _keep(self, rest) -> None:
        self.values.extend(rest[1:4])

    def _from_object(self, m):
        v = m.vector
        return (m.header.stamp.sec, m.header.stamp.nanosec), [
            m.header.frame_id,
            float(v.x),
            float(v.y),
            float(v.z),
        ]

    def xyz(self) -> np.ndarray:
        return np.frombuffer(self.values, dtype=np.float64).reshape(-1, 3)


class StampColumns(Columns):
    """``rosgraph_msgs/Clock``: the time it gives is the stamp."""

    type_name = CLOCK

    def _keep(self, rest) -> None:
        pass

    def _from_object(self, m):
        return (m.clock.sec, m.clock.nanosec), []


class ObjectColumn:
    """A low-rate topic: its messages decoded by ``mcap_ros2`` and kept as objects."""

    def __init__(self, decoding: Decoding):
        self.log_time = array("q")
        self.sequence = array("q")
        self.objects: list = []
        self.undecodable = 0
        self.decoding = decoding

    def __len__(self) -> int:
        return len(self.objects)

    def add(self, log_time: int, sequence: int, data: bytes, decoding: Decoding | None = None) -> None:
        try:
            m = (decoding or self.decoding).decode(data)
        except Exception:  # noqa: BLE001 - a malformed message of any kind is counted, never raised
            self.undecodable += 1
            return
        self.log_time.append(log_time)
        self.sequence.append(sequence)
        self.objects.append(m)

    order = Columns.order

    def in_order(self) -> list:
        return [self.objects[i] for i in self.order()]


_COLUMNS = {JOINT_STATE: JointColumns, VECTOR3_STAMPED: VectorColumns, CLOCK: StampColumns}


@dataclass(frozen=True)
class Decoding:
    """How the payloads of one channel are read: here (``fast``, falling back to ``mcap_ros2`` for
    what is not read here) or by ``mcap_ros2`` alone; with no ``mcap_ros2`` decoder, every payload
    not read here is undecodable."""

    fast: bool
    decode_object: Callable[[bytes], object] | None

    def decode(self, data: bytes):
        if self.decode_object is None:
            raise ValueError("no CDR decoder for its encoding and schema")
        return self.decode_object(data)


#: A channel whose payloads are all undecodable (a schema of another type on a topic this reads).
UNDECODABLE = Decoding(False, None)


def decoding_for(type_name: str, message_encoding: str, schema, factory: DecoderFactory) -> Decoding:
    """How a channel of ``type_name`` (the type the analysis expects of its topic) is read: here only
    where it is CDR under the standard ``ros2msg`` definition of its type; else by ``mcap_ros2``."""
    try:
        decoder = factory.decoder_for(message_encoding, schema)
    except Exception:  # noqa: BLE001 - a schema mcap_ros2 cannot parse makes its messages undecodable
        decoder = None
    fast = (
        type_name in _COLUMNS
        and message_encoding == "cdr"
        and schema is not None
        and schema.encoding == "ros2msg"
        and schema.data.decode("utf-8", "replace") == _standard_definition(type_name)
    )
    return Decoding(fast, decoder)


def _standard_definition(type_name: str) -> str | None:
    try:
        return full_message_definition(type_name)  # cached
    except ValueError:  # its interface files are not installed: no payload is read here
        return None


def column_for(type_name: str, decoding: Decoding):
    """A new column for a topic of ``type_name``, its payloads read as ``decoding`` (its first
    channel's, :func:`decoding_for`) unless :meth:`Columns.add` is given another channel's."""
    return _COLUMNS.get(type_name, ObjectColumn)(decoding)
