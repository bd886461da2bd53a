"""cnc_ros.wire against rclpy's own serializer (an independent implementation of CDR)."""

from __future__ import annotations

import math
import random

import pytest
import rclpy.serialization as rclpy_serialization
from geometry_msgs.msg import Vector3Stamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from cnc_ros import wire

deserialize_message = rclpy_serialization.deserialize_message
serialize_message = rclpy_serialization.serialize_message

# Names and array lengths that move every field to each possible alignment.
LAYOUTS = [
    ([], 0, 0, 0),
    (["x"], 0, 0, 1),  # a servo's command
    (["x"], 1, 1, 1),  # a servo's estimate
    (["x", "y"], 2, 2, 0),  # feedback, reference
    (["x", "y"], 2, 2, 2),  # true state
    (["x", "y"], 2, 0, 0),  # tracking error
    (["ab", "c", "defgh"], 3, 1, 2),
    (["joint_with_a_long_name", "ü"], 0, 2, 5),  # UTF-8
]


def _values(n: int, rng: random.Random) -> list[float]:
    return [rng.uniform(-1e3, 1e3) * 10 ** rng.randint(-9, 3) for _ in range(n)]


def _joint_state(names, position, velocity, effort, sec, nanosec, frame_id="") -> JointState:
    msg = JointState(name=list(names), position=position, velocity=velocity, effort=effort)
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    msg.header.frame_id = frame_id
    return msg


@pytest.mark.parametrize(("names", "n_pos", "n_vel", "n_eff"), LAYOUTS)
def test_joint_state_encoder_is_read_back_by_rclpy(names, n_pos, n_vel, n_eff):
    rng = random.Random(len(names) * 100 + n_pos * 10 + n_eff)
    enc = wire.JointStateEncoder(names, n_pos, n_vel, n_eff)
    for _ in range(20):
        pos, vel, eff = _values(n_pos, rng), _values(n_vel, rng), _values(n_eff, rng)
        sec, nanosec = rng.randint(-(2**31), 2**31 - 1), rng.randint(0, 999_999_999)
        data = enc.encode(sec, nanosec, pos, vel, eff)
        msg = deserialize_message(data, JointState)
        assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (sec, nanosec)
        assert msg.header.frame_id == ""
        assert list(msg.name) == list(names)
        # Bit for bit: the same doubles, not merely close ones.
        assert list(msg.position) == pos and list(msg.velocity) == vel and list(msg.effort) == eff
        # rclpy's own bytes of that message decode to the same (its padding bytes are not zeroed, and
        # it may pad the end, so the bytes themselves can differ).
        assert wire.decode_joint_state(serialize_message(msg)) == wire.decode_joint_state(data)


@pytest.mark.parametrize(("names", "n_pos", "n_vel", "n_eff"), LAYOUTS)
@pytest.mark.parametrize("frame_id", ["", "map", "frame_id_of_odd_length"])
def test_decode_joint_state_reads_rclpy_messages(names, n_pos, n_vel, n_eff, frame_id):
    rng = random.Random(n_vel * 7 + len(frame_id))
    for _ in range(20):
        pos, vel, eff = _values(n_pos, rng), _values(n_vel, rng), _values(n_eff, rng)
        sec, nanosec = rng.randint(0, 10**6), rng.randint(0, 999_999_999)
        data = serialize_message(_joint_state(names, pos, vel, eff, sec, nanosec, frame_id))
        expected = (sec, nanosec, tuple(names), tuple(pos), tuple(vel), tuple(eff))
        assert wire.decode_joint_state(data) == expected
        assert wire.decode_stamp(data) == (sec, nanosec)


def test_special_doubles_survive_both_ways():
    values = [math.inf, -math.inf, -0.0, 5e-324, 1.7976931348623157e308]
    enc = wire.JointStateEncoder(["a"] * 5, 5, 0, 0)
    msg = deserialize_message(enc.encode(1, 2, values, (), ()), JointState)
    assert [math.copysign(1.0, v) for v in msg.position] == [math.copysign(1.0, v) for v in values]
    assert list(msg.position) == values
    nan = wire.decode_joint_state(enc.encode(1, 2, [math.nan] * 5, (), ()))[3]
    assert all(math.isnan(v) for v in nan)


def test_encoder_refuses_arrays_of_another_length():
    enc = wire.JointStateEncoder(["x", "y"], 2, 2, 0)
    with pytest.raises(ValueError, match=r"lengths \(2, 1, 0\).*writes \(2, 2, 0\)"):
        enc.encode(0, 0, [1.0, 2.0], [3.0], [])


def test_clock_both_ways():
    for sec, nanosec in [(0, 0), (3, 1_000_000), (2**31 - 1, 999_999_999), (-5, 7)]:
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = sec, nanosec
        assert wire.decode_clock(serialize_message(msg)) == (sec, nanosec)
        back = deserialize_message(wire.encode_clock(sec, nanosec), Clock)
        assert (back.clock.sec, back.clock.nanosec) == (sec, nanosec)


def test_vector3_stamped_is_read_by_rclpy():
    rng = random.Random(3)
    for _ in range(20):
        sec, nanosec = rng.randint(0, 10**6), rng.randint(0, 999_999_999)
        x, y, z = _values(3, rng)
        back = deserialize_message(wire.encode_vector3_stamped(sec, nanosec, x, y, z), Vector3Stamped)
        assert (back.header.stamp.sec, back.header.stamp.nanosec) == (sec, nanosec)
        assert (back.vector.x, back.vector.y, back.vector.z) == (x, y, z)


def test_big_endian_messages_are_read():
    # rclpy only writes little endian; a big-endian JointState built by hand (CDR_BE: 00 00 00 00).
    import struct

    body = struct.pack(">iI", 7, 8) + struct.pack(">I", 1) + b"\x00" + b"\x00" * 3  # stamp, frame_id ""
    body += struct.pack(">I", 1) + struct.pack(">I", 2) + b"x\x00" + b"\x00" * 2  # name ["x"]
    body += struct.pack(">I", 1) + struct.pack(">d", 0.5)  # position [0.5], aligned to 8 at 32
    body += struct.pack(">I", 0) + struct.pack(">I", 0)  # velocity [], effort []
    assert wire.decode_joint_state(b"\x00\x00\x00\x00" + body) == (7, 8, ("x",), (0.5,), (), ())


@pytest.mark.parametrize(
    "data",
    [b"", b"\x00\x01", b"\x07\x01\x00\x00" + b"\x00" * 20, b"\x00\x01\x00\x00\x01\x00"],
)
def test_malformed_input_raises_wire_format_error(data):
    with pytest.raises(wire.WireFormatError):
        wire.decode_joint_state(data)


def test_truncated_joint_state_raises_wire_format_error():
    data = wire.JointStateEncoder(["x", "y"], 2, 2, 2).encode(1, 2, [1.0] * 2, [2.0] * 2, [3.0] * 2)
    for cut in range(4, len(data)):
        with pytest.raises(wire.WireFormatError):
            wire.decode_joint_state(data[:cut])


@pytest.mark.parametrize("text", ["", '{"counts": {}, "publishers": {}}', "µm ±0.5 — ünïcode"])
def test_a_string_decodes_as_rclpy_serialized_it(text):
    from std_msgs.msg import String

    assert wire.decode_string(rclpy_serialization.serialize_message(String(data=text))) == text


def test_a_string_that_is_not_utf8_or_is_cut_is_refused():
    from std_msgs.msg import String

    good = rclpy_serialization.serialize_message(String(data="abc"))
    bad = good[:8] + b"\xff" + good[9:]  # the first character's byte: not UTF-8
    with pytest.raises(wire.WireFormatError, match="not UTF-8"):
        wire.decode_string(bad)
    with pytest.raises(wire.WireFormatError, match="runs past the message"):
        wire.decode_string(good[:9])
    with pytest.raises(wire.WireFormatError, match="not a CDR message"):
        wire.decode_string(b"ab")
