"""The QoS a recording's metadata holds is what the graph's publishers offer (issue #8).

The graph's nodes are built in this process, on a domain of their own (93), beside a recorder: every
publisher is then visible twice, as the graph reports it to the recorder
(``get_publishers_info_by_topic``: reliability, durability, liveliness and the durations) and as its
node created it (``Publisher.qos_profile``: history and depth, which DDS discovery does not carry, so
the graph reports them as ``UNKNOWN`` / 0). The recorder's ``offered_qos_profiles`` of every recorded
contract topic must equal both.
"""

from __future__ import annotations

import time

import pytest
import rclpy
import yaml
from mcap.reader import make_reader
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy

from axis_servo.servo_node import ServoNode
from cnc_core.config import load_config
from cnc_interpolator.interpolator_node import InterpolatorNode
from cnc_ros.contract import contract_topics
from contour_monitor.monitor_node import MonitorNode
from contour_monitor.recorder_node import RecorderNode
from drive_plant_sim.plant_node import PlantNode

DOMAIN = 93
pytestmark = pytest.mark.slow  # builds every node of the graph (the servo designs among them)


@pytest.fixture
def context(monkeypatch):
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=DOMAIN)
    nodes: list = []
    try:
        yield ctx, nodes
    finally:
        for node in nodes:
            node.destroy_node()
        ctx.try_shutdown()


def _duration(d) -> dict[str, int]:
    return {"sec": d.nanoseconds // 1_000_000_000, "nsec": d.nanoseconds % 1_000_000_000}


def test_recording_metadata_holds_the_qos_the_live_publishers_offer(context, tmp_path):
    ctx, nodes = context
    axes = load_config().axis_names
    publishers = [PlantNode(context=ctx), InterpolatorNode(context=ctx), MonitorNode(context=ctx)]
    publishers += [ServoNode(namespace=f"/axis_{a}", context=ctx) for a in axes]
    nodes += publishers
    output = tmp_path / "qos.mcap"
    recorder = RecorderNode(context=ctx, parameter_overrides=[Parameter("output", value=str(output))])
    nodes.append(recorder)
    recorded = [name for name, spec in contract_topics(axes).items() if spec.recorded]

    deadline = time.monotonic() + 60.0
    while not all(recorder.get_publishers_info_by_topic(t) for t in recorded) and time.monotonic() < deadline:
        time.sleep(0.05)
    live = {t: [info.qos_profile for info in recorder.get_publishers_info_by_topic(t)] for t in recorded}
    own = {
        t: [p.qos_profile for n in publishers for p in n.publishers if p.topic_name == t] for t in recorded
    }
    recorder.close()
    with open(output, "rb") as f:
        summary = make_reader(f).get_summary()
    metadata = {
        c.topic: yaml.safe_load(c.metadata["offered_qos_profiles"]) for c in summary.channels.values()
    }

    for name in recorded:
        assert live[name], f"no live publisher of {name}"
        assert len(live[name]) == len(own[name]), name
        (profile,) = metadata[name]
        for q in live[name]:
            assert profile["reliability"] == q.reliability.name.lower(), name
            assert profile["durability"] == q.durability.name.lower(), name
            assert profile["liveliness"] == q.liveliness.name.lower(), name
            for key in ("deadline", "lifespan", "liveliness_lease_duration"):
                assert profile[key] == _duration(getattr(q, key)), (name, key)
            # What discovery cannot tell: if it ever does, it must agree too.
            if q.history != HistoryPolicy.UNKNOWN:
                assert (profile["history"], profile["depth"]) == (q.history.name.lower(), q.depth), name
        for q in own[name]:
            assert (profile["history"], profile["depth"]) == (q.history.name.lower(), q.depth), name
    # The depths issue #8 found wrong in the metadata (100 and 1000): the publishers keep 10 000 samples.
    assert (
        metadata["/drive/feedback"][0]["depth"] == 10_000
        and metadata["/axis_x/estimate"][0]["depth"] == 10_000
    )
