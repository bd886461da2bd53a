"""The recorder: CDR canonicalisation (unit) and recording a known stream (topic level, subprocess)."""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

import pytest

rclpy = pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue  # noqa: E402
from geometry_msgs.msg import Vector3Stamped  # noqa: E402
from mcap.reader import make_reader  # noqa: E402
from mcap_ros2.decoder import DecoderFactory  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from rosbags.highlevel import AnyReader  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import String  # noqa: E402

from cnc_ros.harness import NodeGraph  # noqa: E402
from contour_monitor.analysis import mcap_file_of  # noqa: E402
from contour_monitor.mcap_writer import read_rosbag2_metadata  # noqa: E402
from contour_monitor.recorder_node import CdrCanonicalizer  # noqa: E402

BIN = Path(sys.executable).parent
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


class Graph(NodeGraph):
    """The shared harness, on this file's range of domain ids (60-79)."""

    def __init__(self, domain_id: int, tmp_path: Path) -> None:
        assert 60 <= domain_id <= 79
        super().__init__(domain_id, tmp_path)


@pytest.fixture
def graph(request, tmp_path):
    g = Graph(request.param, tmp_path)
    try:
        yield g
    finally:
        g.close()


N = 300


def _record(g: Graph, output: Path, fmt: str) -> subprocess.Popen:
    reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    latched = QoSProfile(
        depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
    )
    info = g.node.create_publisher(String, "/cnc/program_info", latched)
    info.publish(String(data='{"path": "circle"}'))  # before the recorder exists: latched
    clock = g.node.create_publisher(
        Clock, "/clock", QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    )
    fb = g.node.create_publisher(JointState, "/drive/feedback", reliable)
    contour = g.node.create_publisher(Vector3Stamped, "/monitor/contour_error", reliable)
    extra = g.node.create_publisher(String, "/extra/notes", reliable)  # found by discovery
    rec = g.start(
        "recorder", "-p", f"output:={output}", "-p", f"format:={fmt}", "-p", "discovery_period_s:=0.2"
    )
    pubs = (clock, fb, contour, extra)
    assert g.spin_until(lambda: all(p.get_subscription_count() >= 1 for p in pubs), 20.0)
    g.spin_until(lambda: False, 0.3)
    c = Clock()
    for k in range(N):
        c.clock.sec, c.clock.nanosec = divmod(k * 1_000_000, 1_000_000_000)
        clock.publish(c)
        m = JointState(name=["x", "y"], position=[k * 1e-6, -k * 1e-6], velocity=[0.1 * k, 0.0])
        m.header.stamp = c.clock
        fb.publish(m)
        v = Vector3Stamped()
        v.header.stamp = c.clock
        v.vector.x = k * 1e-9
        contour.publish(v)
        if k == 100:
            extra.publish(String(data="tick 100"))
    g.spin_until(lambda: False, 0.3)
    rec.send_signal(signal.SIGINT)
    assert rec.wait(timeout=20) == 0
    return rec


def _read_mcap(path: Path):
    out: dict[str, list] = {}
    with open(mcap_file_of(path), "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            out.setdefault(channel.topic, []).append(
                (message.log_time, message.publish_time, message.data, decoded)
            )
    return out


@pytest.mark.slow
@pytest.mark.parametrize("graph", [70], indirect=True)
def test_record_known_stream_twice(graph, tmp_path):
    first = tmp_path / "run.mcap"
    _record(graph, first, "file")
    graph.close()
    second_graph = Graph(71, tmp_path)
    try:
        second = tmp_path / "bag"
        _record(second_graph, second, "bag_directory")
    finally:
        second_graph.close()

    runs = [_read_mcap(first), _read_mcap(second)]
    for run in runs:
        assert len(run["/clock"]) == N and len(run["/drive/feedback"]) == N
        assert len(run["/monitor/contour_error"]) == N
        assert len(run["/cnc/program_info"]) == 1 and run["/cnc/program_info"][0][0] == 0
        assert len(run["/extra/notes"]) == 1 and 0 <= run["/extra/notes"][0][0] <= (N - 1) * 1_000_000
        for topic in ("/clock", "/drive/feedback", "/monitor/contour_error"):
            log_times = [t for t, _, _, _ in run[topic]]
            assert log_times == [k * 1_000_000 for k in range(N)], topic
            assert all(p == t for t, p, _, _ in run[topic])
        for k, (_, _, _, m) in enumerate(run["/drive/feedback"]):
            assert list(m.position) == [k * 1e-6, -k * 1e-6] and list(m.effort) == []
    # Identical streams give identical payloads, message for message.
    for topic in runs[0]:
        assert [d for _, _, d, _ in runs[0][topic]] == [d for _, _, d, _ in runs[1][topic]], topic

    meta = read_rosbag2_metadata(mcap_file_of(second))
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}
    assert counts["/clock"] == N and counts["/extra/notes"] == 1
    assert (second / "metadata.yaml").is_file()

    for path in (first, second):
        with AnyReader([path]) as reader:
            got: dict[str, list[int]] = {}
            for conn, t, raw in reader.messages():
                msg = reader.deserialize(raw, conn.msgtype)
                got.setdefault(conn.topic, []).append(t)
                if conn.topic == "/drive/feedback":
                    assert t == msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            assert got["/drive/feedback"] == [k * 1_000_000 for k in range(N)]
            assert len(got["/clock"]) == N
