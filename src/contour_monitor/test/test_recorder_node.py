"""The recorder node (a subprocess) recording a known stream: log times, order, payloads, QoS metadata.

The canonical payloads themselves are tested in cnc_ros/test/test_canonical.py, the log order in
test_log_order.py; here the node is fed over DDS and its file read back by mcap_ros2 and rosbags.
"""

from __future__ import annotations

import json
import signal
from pathlib import Path

import pytest
import yaml
from geometry_msgs.msg import Vector3Stamped
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosbags.highlevel import AnyReader
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from cnc_ros.contract import reader_qos, topic
from cnc_ros.harness import NodeGraph
from contour_monitor.analysis import mcap_file_of
from contour_monitor.mcap_writer import read_rosbag2_metadata

from node_harness import contract_publishers, node_graph

N = 300
#: What the test's publisher of a topic outside the contract offers (found by discovery).
EXTRA_QOS = QoSProfile(depth=7, reliability=ReliabilityPolicy.RELIABLE)
#: The contract's recorded topics this test does not publish, in the contract's order (docs/node_graph.md).
UNPUBLISHED = (
    "/drive/true_state, /axis_x/command, /axis_y/command, /axis_x/estimate, /axis_y/estimate, "
    "/cnc/reference, /monitor/tracking_error, /monitor/statistics, /diagnostics"
)


def _record(g: NodeGraph, output: Path, fmt: str) -> str:
    """Publish a known stream with the contract's QoS to a recorder writing ``output``; its output."""
    info, clock, fb, contour = contract_publishers(
        g,
        (String, "/cnc/program_info"),
        (Clock, "/clock"),
        (JointState, "/drive/feedback"),
        (Vector3Stamped, "/monitor/contour_error"),
    )
    info.publish(String(data='{"path": "circle"}'))  # before the recorder exists: latched
    extra = g.node.create_publisher(String, "/extra/notes", EXTRA_QOS)  # found by discovery
    progress: list[dict] = []
    g.node.create_subscription(
        String,
        "/recorder/progress",
        lambda m: progress.append(json.loads(m.data)),
        reader_qos("/recorder/progress"),
    )
    rec = g.start(
        "recorder", "-p", f"output:={output}", "-p", f"format:={fmt}", "-p", "discovery_period_s:=0.2"
    )
    pubs = (clock, fb, contour, extra)
    assert g.spin_until(lambda: all(p.get_subscription_count() >= 1 for p in pubs), 60.0), rec.tail()
    # The latched program info is logged at the clock when it arrives: before the first /clock, at 0.
    assert g.spin_until(lambda: progress and progress[-1]["counts"].get("/cnc/program_info") == 1, 60.0)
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
    expected = {"/clock": N, "/drive/feedback": N, "/monitor/contour_error": N, "/extra/notes": 1}

    def holds_everything() -> bool:
        counts = progress[-1]["counts"] if progress else {}
        return all(counts.get(t, 0) >= n for t, n in expected.items())

    assert g.spin_until(holds_everything, 60.0), (progress[-1:], rec.tail())
    # The contract topics without a publisher: the recorder names them, and again a few seconds later.
    waiting = f"waiting for a publisher of {UNPUBLISHED}\n"
    assert g.spin_until(lambda: rec.output().count(waiting) >= 2, 60.0), rec.tail()
    rec.send_signal(signal.SIGINT)
    assert rec.wait(timeout=60) == 0, rec.tail()
    return rec.output()


def _read_mcap(path: Path):
    out: dict[str, list] = {}
    qos: dict[str, list[dict]] = {}
    with open(mcap_file_of(path), "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            out.setdefault(channel.topic, []).append(
                (message.log_time, message.publish_time, message.data, decoded)
            )
            qos[channel.topic] = yaml.safe_load(channel.metadata["offered_qos_profiles"])
    return out, qos


@pytest.fixture(scope="module")
def two_recordings(tmp_path_factory):
    """The same stream recorded twice, into a file (domain 70) and a bag directory (domain 71)."""
    tmp_path = tmp_path_factory.mktemp("recorder")
    paths = (tmp_path / "run.mcap", tmp_path / "bag")
    outputs = []
    for domain, path, fmt in ((70, paths[0], "file"), (71, paths[1], "bag_directory")):
        with node_graph(domain, tmp_path) as g:
            outputs.append(_record(g, path, fmt))
    return paths, outputs


@pytest.mark.slow
def test_record_known_stream_twice(two_recordings):
    (first, second), outputs = two_recordings
    runs = [_read_mcap(first), _read_mcap(second)]
    for (run, _), output in zip(runs, outputs, strict=True):
        assert len(run["/clock"]) == N and len(run["/drive/feedback"]) == N, output
        assert len(run["/monitor/contour_error"]) == N
        assert len(run["/cnc/program_info"]) == 1 and run["/cnc/program_info"][0][0] == 0
        assert len(run["/extra/notes"]) == 1 and 0 <= run["/extra/notes"][0][0] <= (N - 1) * 1_000_000
        for name in ("/clock", "/drive/feedback", "/monitor/contour_error"):
            log_times = [t for t, _, _, _ in run[name]]
            assert log_times == [k * 1_000_000 for k in range(N)], name
            assert all(p == t for t, p, _, _ in run[name])
        for k, (_, _, _, m) in enumerate(run["/drive/feedback"]):
            assert list(m.position) == [k * 1e-6, -k * 1e-6] and list(m.effort) == []
        assert f"wrote {3 * N + 2} messages" in output
    # Identical streams give identical payloads, message for message.
    for name in runs[0][0]:
        assert [d for _, _, d, _ in runs[0][0][name]] == [d for _, _, d, _ in runs[1][0][name]], name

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


@pytest.mark.slow
def test_qos_metadata_is_what_the_publishers_offer(two_recordings):
    (first, _), _ = two_recordings
    _, qos = _read_mcap(first)
    # Contract topics: the profile this test's publishers were created with (the contract's).
    for name in ("/clock", "/drive/feedback", "/monitor/contour_error", "/cnc/program_info"):
        spec = topic(name).qos
        (profile,) = qos[name]
        assert profile["history"] == "keep_last" and profile["depth"] == spec.depth, name
        assert profile["reliability"] == "reliable", name
        assert profile["durability"] == spec.durability.name.lower(), name
    assert qos["/drive/feedback"][0]["depth"] == 10_000 and qos["/cnc/program_info"][0]["depth"] == 1
    assert qos["/cnc/program_info"][0]["durability"] == "transient_local"
    # A discovered topic: what discovery reports of its publisher (DDS does not carry the history).
    (extra,) = qos["/extra/notes"]
    assert (extra["reliability"], extra["durability"], extra["history"]) == (
        "reliable",
        "volatile",
        "unknown",
    )
