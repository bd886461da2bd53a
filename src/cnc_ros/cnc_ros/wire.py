"""CDR encoding and decoding of the lockstep's per-tick messages without rclpy's message classes.

On the lockstep's critical path a tick costs the plant and each servo a few message conversions: rclpy
turns every message it takes into Python objects (``JointState`` -> ``Header`` -> ``Time``, a list of
``str``, three ``array.array``) and every message it publishes back into C structures and then into
CDR. The nodes need only a stamp and a few floats, so they take and publish the serialized bytes
(``raw=True`` subscriptions, ``Publisher.publish(bytes)``) and use this module instead: one
``struct`` call per message each way.

The layout is plain CDR (XCDR1, little endian) as rmw_fastrtps writes it for ROS 2 messages: a 4-byte
encapsulation header ``00 01 00 00`` and then the fields in order, each aligned to its own size counted
from the end of the header; a string is a ``uint32`` length that includes the terminating NUL, then the
bytes and the NUL; a sequence is a ``uint32`` count and then its elements. The tests check every
function here against rclpy's own ``serialize_message`` / ``deserialize_message``.

Only what the graph sends is covered: ``sensor_msgs/JointState``, ``rosgraph_msgs/Clock`` and
``geometry_msgs/Vector3Stamped`` (encoded only: no node of the graph reads the contour error back).
Decoders accept any content of their types (frame ids, names of any length, big-endian encapsulation);
the encoders write an empty ``frame_id``, as every node of the graph does.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence

__all__ = [
    "JointStateEncoder",
    "WireFormatError",
    "decode_clock",
    "decode_joint_state",
    "decode_stamp",
    "decode_string",
    "encode_clock",
    "encode_vector3_stamped",
]

#: Encapsulation header: representation CDR_LE, options 0.
_CDR_LE = b"\x00\x01\x00\x00"
_HEADER_LEN = 4


class WireFormatError(ValueError):
    """A serialized message that is too short, not CDR, or holds a string that is not UTF-8."""


def _endian(data: bytes) -> str:
    if len(data) < _HEADER_LEN or data[0] != 0 or data[1] not in (0, 1):
        raise WireFormatError(f"not a CDR message (encapsulation {bytes(data[:4]).hex() or 'missing'})")
    return "<" if data[1] == 1 else ">"


def _pad(offset: int, size: int) -> int:
    """Offset rounded up to ``size``, counted from the end of the encapsulation header."""
    rem = (offset - _HEADER_LEN) % size
    return offset if rem == 0 else offset + size - rem


def _string(data: bytes, offset: int, e: str) -> tuple[str, int]:
    offset = _pad(offset, 4)
    (n,) = struct.unpack_from(e + "I", data, offset)
    offset += 4
    if n == 0 or offset + n > len(data):
        raise WireFormatError(f"string of length {n} at byte {offset - 4} runs past the message")
    try:
        return data[offset : offset + n - 1].decode("utf-8"), offset + n
    except UnicodeDecodeError as exc:
        raise WireFormatError(f"string at byte {offset - 4} is not UTF-8 ({exc.reason})") from None


def _doubles(data: bytes, offset: int, e: str) -> tuple[tuple[float, ...], int]:
    offset = _pad(offset, 4)
    (n,) = struct.unpack_from(e + "I", data, offset)
    offset += 4
    if n == 0:
        return (), offset
    offset = _pad(offset, 8)
    if offset + 8 * n > len(data):
        raise WireFormatError(f"sequence of {n} doubles at byte {offset} runs past the message")
    return struct.unpack_from(f"{e}{n}d", data, offset), offset + 8 * n


def _stamp_and_frame(data: bytes, e: str) -> tuple[int, int, str, int]:
    try:
        sec, nanosec = struct.unpack_from(e + "iI", data, _HEADER_LEN)
        frame_id, offset = _string(data, _HEADER_LEN + 8, e)
    except struct.error as exc:
        raise WireFormatError(f"message of {len(data)} bytes too short for a header") from exc
    return sec, nanosec, frame_id, offset


def decode_stamp(data: bytes) -> tuple[int, int]:
    """``(sec, nanosec)`` of any message that starts with a ``std_msgs/Header`` or is a ``Clock``."""
    e = _endian(data)
    try:
        return struct.unpack_from(e + "iI", data, _HEADER_LEN)
    except struct.error as exc:
        raise WireFormatError(f"message of {len(data)} bytes too short for a stamp") from exc


def decode_clock(data: bytes) -> tuple[int, int]:
    """``(sec, nanosec)`` of a serialized ``rosgraph_msgs/Clock``."""
    return decode_stamp(data)


def decode_string(data: bytes) -> str:
    """The text of a serialized ``std_msgs/String``; :class:`WireFormatError` if it is not one, or not
    UTF-8 (rclpy's own conversion raises a bare ``RuntimeError`` out of the take for that)."""
    text, _ = _string(data, _HEADER_LEN, _endian(data))
    return text


def encode_clock(sec: int, nanosec: int) -> bytes:
    """A serialized ``rosgraph_msgs/Clock``."""
    return _CDR_LE + struct.pack("<iI", sec, nanosec)


def decode_joint_state(
    data: bytes,
) -> tuple[int, int, tuple[str, ...], tuple[float, ...], tuple[float, ...], tuple[float, ...]]:
    """A serialized ``sensor_msgs/JointState`` as ``(sec, nanosec, name, position, velocity, effort)``.

    The frame id is read past, not returned (no node of the graph uses it).

    Raises
    ------
    WireFormatError
        If ``data`` is not a whole CDR ``JointState``.
    """
    e = _endian(data)
    sec, nanosec, _frame, offset = _stamp_and_frame(data, e)
    try:
        offset = _pad(offset, 4)
        (count,) = struct.unpack_from(e + "I", data, offset)
        offset += 4
        names = []
        for _ in range(count):
            name, offset = _string(data, offset, e)
            names.append(name)
        position, offset = _doubles(data, offset, e)
        velocity, offset = _doubles(data, offset, e)
        effort, offset = _doubles(data, offset, e)
    except struct.error as exc:
        raise WireFormatError(f"JointState of {len(data)} bytes ends inside a field") from exc
    return sec, nanosec, tuple(names), position, velocity, effort


# The header with an empty frame id: stamp (8 bytes), length 1, NUL, then 3 bytes of padding to 16.
_EMPTY_FRAME = struct.pack("<I", 1) + b"\x00"


def encode_vector3_stamped(sec: int, nanosec: int, x: float, y: float, z: float) -> bytes:
    """A serialized ``geometry_msgs/Vector3Stamped`` with an empty frame id."""
    # body: 8 stamp + 5 frame id = 13, padded to 16 for the doubles.
    return (
        _CDR_LE + struct.pack("<iI", sec, nanosec) + _EMPTY_FRAME + b"\x00" * 3 + struct.pack("<3d", x, y, z)
    )


class JointStateEncoder:
    """Serializes ``sensor_msgs/JointState`` messages of fixed names and array lengths.

    Parameters
    ----------
    names
        The joint names, the same in every message.
    n_position, n_velocity, n_effort
        Lengths of the three arrays (each 0 or more; the nodes send ``len(names)`` or 0).

    Examples
    --------
    >>> enc = JointStateEncoder(["x"], 0, 0, 1)
    >>> data = enc.encode(0, 1_000_000, (), (), (0.25,))
    """

    def __init__(self, names: Sequence[str], n_position: int, n_velocity: int, n_effort: int) -> None:
        self.names = tuple(names)
        self.lengths = (int(n_position), int(n_velocity), int(n_effort))
        body = bytearray(_EMPTY_FRAME)  # after the 8-byte stamp: the body so far is 8 + len(body)
        head = 8

        def pad(size: int) -> None:
            rem = (head + len(body)) % size
            if rem:
                body.extend(b"\x00" * (size - rem))

        pad(4)
        body += struct.pack("<I", len(self.names))
        for name in self.names:
            raw = name.encode("utf-8")
            pad(4)
            body += struct.pack("<I", len(raw) + 1) + raw + b"\x00"
        fmt = ["<"]
        tail_len = head + len(body)
        self._prefix = bytes(body)
        # The three sequences: count (aligned 4) then doubles (aligned 8), packed by one struct.
        for n in self.lengths:
            rem = tail_len % 4
            if rem:
                fmt.append(f"{4 - rem}x")
                tail_len += 4 - rem
            fmt.append("I")
            tail_len += 4
            if n:
                rem = tail_len % 8
                if rem:
                    fmt.append(f"{8 - rem}x")
                    tail_len += 8 - rem
                fmt.append(f"{n}d")
                tail_len += 8 * n
        self._tail = struct.Struct("".join(fmt))
        self._stamp = struct.Struct("<iI")

    def encode(
        self,
        sec: int,
        nanosec: int,
        position: Sequence[float],
        velocity: Sequence[float],
        effort: Sequence[float],
    ) -> bytes:
        """The serialized message; each array must have the length given at construction."""
        if (len(position), len(velocity), len(effort)) != self.lengths:
            raise ValueError(
                f"JointState arrays of lengths {(len(position), len(velocity), len(effort))}; "
                f"this encoder writes {self.lengths}"
            )
        np_, nv, ne = self.lengths
        return (
            _CDR_LE
            + self._stamp.pack(sec, nanosec)
            + self._prefix
            + self._tail.pack(np_, *position, nv, *velocity, ne, *effort)
        )
