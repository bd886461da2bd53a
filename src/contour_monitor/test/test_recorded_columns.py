"""recorded_columns.py: a payload is read as mcap_ros2 reads it, or left to it; the memory a message takes.

The payloads are serialized by rclpy (what the nodes publish) and then cut, overwritten and flipped by
hypothesis. For every one, the column must hold what ``mcap_ros2``'s decoder (an independent reader of
the same CDR) gives, bit for bit, or count it undecodable exactly when ``mcap_ros2`` refuses it.
"""

from __future__ import annotations

import math
import struct
import tracemalloc

import numpy as np
import rclpy.serialization as rclpy_serialization
from geometry_msgs.msg import Vector3Stamped
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from contour_monitor.analysis import read_recording
from contour_monitor.mcap_writer import Ros2McapWriter
from contour_monitor.message_definitions import full_message_definition
from contour_monitor.recorded_columns import CLOCK, JOINT_STATE, VECTOR3_STAMPED, column_for, decoding_for


def _column(type_name: str):
    schema = Schema(
        id=1, name=type_name, encoding="ros2msg", data=full_message_definition(type_name).encode()
    )
    column = column_for(type_name, decoding_for(type_name, "cdr", schema, DecoderFactory()))
    reference = DecoderFactory().decoder_for("cdr", schema)
    return column, reference


def _bits(values) -> list[bytes]:
    return [struct.pack("<d", v) for v in values]


def _held(column, i: int):
    """What the column holds of message ``i``: stamp (ns) and fields."""
    stamp = column.stamp_ns[i]
    if column.type_name == JOINT_STATE:
        lengths, starts, values = column.field_arrays()
        fields = [_bits(values[s : s + n]) for s, n in zip(starts[i], lengths[i], strict=True)]
        return stamp, column.names[column.name_id[i]], fields
    if column.type_name == VECTOR3_STAMPED:
        return stamp, _bits(column.xyz()[i])
    return (stamp,)


def _expected(type_name: str, m):
    """The same, from an ``mcap_ros2`` object."""
    if type_name == JOINT_STATE:
        s = m.header.stamp
        fields = [_bits(getattr(m, f)) for f in ("position", "velocity", "effort")]
        return s.sec * 10**9 + s.nanosec, tuple(m.name), fields
    if type_name == VECTOR3_STAMPED:
        s = m.header.stamp
        return s.sec * 10**9 + s.nanosec, _bits((m.vector.x, m.vector.y, m.vector.z))
    return (m.clock.sec * 10**9 + m.clock.nanosec,)


def _check_against_mcap_ros2(type_name: str, payloads: list[bytes]) -> int:
    """Feed ``payloads`` to one column in order; each must agree with mcap_ros2. Returns how many it took."""
    column, reference = _column(type_name)
    taken = 0
    for data in payloads:
        before = column.undecodable
        column.add(0, 0, data)
        try:
            expected = _expected(type_name, reference(data))
        except Exception:  # noqa: BLE001 - any refusal of mcap_ros2's is a refusal
            assert column.undecodable == before + 1, data
            continue
        assert column.undecodable == before, data
        assert _held(column, taken) == expected, data
        taken += 1
    assert len(column) == taken
    return taken


finite = st.floats(allow_nan=True, allow_infinity=True, width=64)
names = st.lists(st.text(max_size=6), max_size=4)


@st.composite
def joint_states(draw):
    m = JointState()
    m.header.stamp.sec = draw(st.integers(-(2**31), 2**31 - 1))
    m.header.stamp.nanosec = draw(st.integers(0, 2**32 - 1))
    m.header.frame_id = draw(st.text(max_size=5))
    m.name = draw(names)
    m.position = draw(st.lists(finite, max_size=4))
    m.velocity = draw(st.lists(finite, max_size=4))
    m.effort = draw(st.lists(finite, max_size=4))
    return rclpy_serialization.serialize_message(m)


@st.composite
def vectors(draw):
    m = Vector3Stamped()
    m.header.stamp.sec = draw(st.integers(0, 2**31 - 1))
    m.header.frame_id = draw(st.text(max_size=5))
    m.vector.x, m.vector.y, m.vector.z = (draw(finite) for _ in range(3))
    return rclpy_serialization.serialize_message(m)


@st.composite
def mutated(draw, payloads):
    """A payload, then cut short, overwritten at a few bytes, or its encapsulation made big-endian."""
    data = bytearray(draw(payloads))
    for _ in range(draw(st.integers(0, 3))):
        kind = draw(st.sampled_from(["cut", "byte", "big-endian", "none"]))
        if kind == "cut" and data:
            del data[draw(st.integers(0, len(data) - 1)) :]
        elif kind == "byte" and data:
            data[draw(st.integers(0, len(data) - 1))] = draw(st.integers(0, 255))
        elif kind == "big-endian" and len(data) > 1:
            data[1] = 0
    return bytes(data)


SETTINGS = settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@SETTINGS
@given(st.lists(st.one_of(joint_states(), mutated(joint_states())), min_size=1, max_size=6))
def test_a_joint_state_is_read_as_mcap_ros2_reads_it(payloads):
    _check_against_mcap_ros2(JOINT_STATE, payloads)


@SETTINGS
@given(st.lists(st.one_of(vectors(), mutated(vectors())), min_size=1, max_size=6))
def test_a_vector3_stamped_is_read_as_mcap_ros2_reads_it(payloads):
    _check_against_mcap_ros2(VECTOR3_STAMPED, payloads)


def _clock(sec: int) -> bytes:
    m = Clock()
    m.clock.sec = sec
    return rclpy_serialization.serialize_message(m)


@SETTINGS
@given(st.lists(mutated(st.builds(_clock, st.integers(0, 2**31 - 1))), min_size=1, max_size=4))
def test_a_clock_is_read_as_mcap_ros2_reads_it(payloads):
    _check_against_mcap_ros2(CLOCK, payloads)


def test_the_graph_s_messages_of_one_layout_are_read_by_it_and_strays_in_between_too():
    """A feedback stream with a stray of other names and lengths between its messages, as the bad-input
    test injects: every message agrees with mcap_ros2, and the stream's own layout is taken up again."""

    def feedback(k: int, names=("x", "y"), n=2) -> bytes:
        m = JointState(name=list(names), position=[k * 1e-3] * n, velocity=[0.5] * n, effort=[math.nan] * n)
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(k * 1_000_000, 10**9)
        return rclpy_serialization.serialize_message(m)

    payloads = [feedback(k) for k in range(50)]
    good = feedback(20)
    not_utf8 = good.replace(b"y\x00", b"\xff\x00")  # mcap_ros2 refuses it
    big_endian = good[:1] + b"\x00" + good[2:]  # read big-endian, its lengths run past the end
    cut = good[:-3]
    payloads[20:20] = [feedback(20, ("x", "z")), feedback(21, ("x",), 1), b"\x00\x01\x00\x00"]
    payloads[30:30] = [not_utf8, big_endian, cut]
    assert _check_against_mcap_ros2(JOINT_STATE, payloads) == 52  # the 50, and the two other strays


def test_a_joint_state_under_another_definition_goes_to_mcap_ros2():
    """A schema text other than the standard one (here with a comment added) is not read by this module."""
    text = "# recorded by someone else\n" + full_message_definition(JOINT_STATE)
    schema = Schema(id=1, name=JOINT_STATE, encoding="ros2msg", data=text.encode())
    column = column_for(JOINT_STATE, decoding_for(JOINT_STATE, "cdr", schema, DecoderFactory()))
    m = JointState(name=["x"], position=[1.5])
    column.add(0, 0, rclpy_serialization.serialize_message(m))
    assert column._layout is None  # never read here
    assert column.names == [("x",)] and list(column.values) == [1.5]


def test_a_long_recording_is_read_in_about_a_hundred_bytes_a_message(tmp_path):
    """The read-back took about 1.3 KB a message when it kept mcap_ros2's objects (9 GB for a 10-minute
    run); the columns of a two-axis JointState are 7 int64 and 6 float64 (104 bytes)."""
    path = tmp_path / "long.mcap"
    ticks = 20_000
    with Ros2McapWriter(path) as w:
        for topic in ("/drive/feedback", "/drive/true_state", "/cnc/reference"):
            w.add_topic(topic, JOINT_STATE)
        m = JointState(name=["x", "y"], position=[0.0, 0.0], velocity=[0.0, 0.0], effort=[0.0, 0.0])
        for k in range(ticks):
            m.header.stamp.sec, m.header.stamp.nanosec = divmod(k * 1_000_000, 10**9)
            m.position = [k * 1e-6, -k * 1e-6]
            data = rclpy_serialization.serialize_message(m)
            for topic in ("/drive/feedback", "/drive/true_state", "/cnc/reference"):
                w.write(topic, data, k * 1_000_000)
    tracemalloc.start()
    rec = read_recording(path)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert rec.ticks == ticks
    np.testing.assert_array_equal(rec.feedback_position_mm[:, 0], np.arange(ticks) * 1e-6 * 1e3)
    arrays = sum(getattr(rec, f).nbytes for f in ("reference_mm", "feedback_position_mm", "true_position_mm"))
    per_message = (peak - arrays) / (3 * ticks)
    # the per-tick arrays of the Recording (all its signals, NaN where not recorded) count too: 36 float64
    # a tick here, 96 bytes a message; with the columns, under 400 bytes a message in all
    print(f"{per_message:.0f} bytes a message")
    assert per_message < 400, per_message


def _feedback(k: int) -> bytes:
    m = JointState(name=["x", "y"], position=[k * 1e-3, 0.0], velocity=[0.0, 0.0], effort=[0.0, 0.0])
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(k * 1_000_000, 10**9)
    return rclpy_serialization.serialize_message(m)


def _write_channels(path, channels: list[tuple[str, bytes]], ticks: int = 10) -> None:
    """``/drive/feedback`` on one channel per ``(schema name, schema text)``, in turn: each channel
    carries ``ticks`` messages (ticks 0, 1, ...) of the graph's feedback."""
    from mcap.writer import Writer

    with open(path, "wb") as stream:
        w = Writer(stream)
        w.start(profile="ros2", library="test")
        ids = []
        for name, text in channels:
            ids.append(w.register_channel("/drive/feedback", "cdr", w.register_schema(name, "ros2msg", text)))
        for cid in ids:
            for k in range(ticks):
                w.add_message(cid, log_time=k * 1_000_000, data=_feedback(k), publish_time=0, sequence=k)
        w.finish()


STANDARD = full_message_definition(JOINT_STATE).encode()


def test_a_joint_state_schema_mcap_ros2_cannot_parse_makes_its_messages_undecodable(tmp_path):
    """As with mcap_ros2's objects: the file is read to its end, the topic's messages counted, none
    taken, and nothing raised."""
    path = tmp_path / "unparsable.mcap"
    _write_channels(path, [(JOINT_STATE, b"foo bar baz\n")])
    rec = read_recording(path)
    assert rec.complete
    assert "/drive/feedback: 10 messages could not be decoded: left out" in rec.problems, rec.problems
    assert rec.ticks == 0


def test_a_topic_whose_last_channel_is_of_another_type_is_left_out(tmp_path):
    path = tmp_path / "retyped.mcap"
    _write_channels(path, [(JOINT_STATE, STANDARD), ("std_msgs/msg/String", b"string data\n")])
    rec = read_recording(path)
    assert any(p.startswith("/drive/feedback is recorded as std_msgs/msg/String") for p in rec.problems)
    assert rec.ticks == 0  # nothing of the topic is used, the channel of the right type neither


def test_a_channel_of_another_type_before_the_topic_s_own_is_undecodable(tmp_path):
    path = tmp_path / "stray_channel.mcap"
    _write_channels(path, [("std_msgs/msg/String", b"string data\n"), (JOINT_STATE, STANDARD)])
    rec = read_recording(path)
    assert "/drive/feedback: 10 messages could not be decoded: left out" in rec.problems, rec.problems
    assert rec.ticks == 10
    np.testing.assert_array_equal(rec.feedback_position_mm[:, 0], np.arange(10) * 1e-3 * 1e3)
