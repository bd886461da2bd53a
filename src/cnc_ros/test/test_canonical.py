"""cnc_ros.canonical against two independent CDR implementations: rclpy's serializer and rosbags'."""

from __future__ import annotations

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Vector3Stamped
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import Stores, get_typestore
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from cnc_ros.canonical import CdrCanonicalizer, message_class, starts_with_stamp

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


def _type_name(msg) -> str:
    return f"{type(msg).__module__.split('.')[0]}/msg/{type(msg).__name__}"


def _samples():
    js = [
        JointState(name=["x", "y"], position=[1.0, 2.0]),
        JointState(name=["x"], effort=[0.5]),
        JointState(name=["x"], velocity=[3.0], effort=[0.5]),
        JointState(),
    ]
    js[2].header.frame_id = "ab"
    status = DiagnosticStatus(name="a", message="b", level=b"\x01")
    status.values = [KeyValue(key="k", value="v"), KeyValue(key="kk", value="vvv")]
    diag = DiagnosticArray(status=[status, DiagnosticStatus()])
    v = Vector3Stamped()
    v.vector.x = 1.5
    c = Clock()
    c.clock.sec = 3
    return [*js, diag, v, c, String(data="{}")]


@pytest.mark.parametrize("msg", _samples(), ids=lambda m: type(m).__name__)
def test_canonical_payload_is_exact_and_decodes_everywhere(msg):
    raw = serialize_message(msg)
    canon = CdrCanonicalizer(type(msg)).canonical(raw)
    assert deserialize_message(canon, type(msg)) == msg
    decoded = TYPESTORE.deserialize_cdr(canon, _type_name(msg))  # no "CDR message size mismatch"
    # The canonical form is what an exact, zero-padding serializer writes.
    assert TYPESTORE.serialize_cdr(decoded, _type_name(msg)) == canon
    assert CdrCanonicalizer(type(msg)).canonical(canon) == canon
    assert len(canon) <= len(raw)


def test_canonical_zeroes_garbage_padding():
    msg = JointState(name=["x", "y"], position=[1.0, 2.0])
    raw = bytearray(serialize_message(msg))
    canon = CdrCanonicalizer(JointState).canonical(raw)
    # Scribble over every padding byte and the tail: the canonical form does not change.
    dirty = bytearray(raw)
    for i in range(len(canon), len(dirty)):
        dirty[i] = 0xAB
    for i in (17, 18, 19, 30, 31, 38, 39):  # the padding after frame_id, "x" and "y" in this layout
        dirty[i] = 0xCD
    assert CdrCanonicalizer(JointState).canonical(dirty) == canon
    assert len(raw) - len(canon) > 3  # the raw payload is what rosbags rejects
    with pytest.raises(Exception, match="size mismatch"):
        TYPESTORE.deserialize_cdr(bytes(raw), "sensor_msgs/msg/JointState")


def test_truncated_payload_is_refused_and_other_encapsulations_pass_through():
    canon = CdrCanonicalizer(JointState)
    raw = serialize_message(JointState(name=["x", "y"], position=[1.0, 2.0]))
    with pytest.raises(ValueError, match="truncated JointState"):
        canon.canonical(raw[:30])  # ends inside the name "y"
    xcdr2 = b"\x00\x07\x00\x00" + raw[4:]  # PL_CDR2_LE: a layout this walker does not know
    assert canon.canonical(xcdr2) == xcdr2 and canon.passed_through == 1


def test_message_class_and_leading_stamp():
    assert message_class("sensor_msgs/msg/JointState") is JointState
    assert message_class("std_msgs/String") is String
    with pytest.raises(ValueError, match="not a message type name"):
        message_class("JointState")
    # A header first, or the Clock's time: the payload starts with the stamp the recorder logs at.
    assert [starts_with_stamp(c) for c in (JointState, DiagnosticArray, Vector3Stamped, Clock, String)] == [
        True,
        True,
        True,
        True,
        False,
    ]
