"""What the topic-level node tests share on top of ``cnc_ros.harness``.

The node tests of cnc_interpolator and contour_monitor (``src/*/test/test_*_node.py``) and
tests/test_contour_bound_engine.py drive their node through a :class:`~cnc_ros.harness.NodeGraph` on a
ROS domain of their own block, 60-79 (each file its own ids), so that they never see another test's
nodes; and they stand in for the node's peers with publishers offering the contract's QoS, as the
peers do.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path

from sensor_msgs.msg import JointState
from std_msgs.msg import String

from cnc_ros.contract import topic
from cnc_ros.harness import NodeGraph

#: The ROS domain ids of the node tests; the other graph tests take theirs outside this block.
NODE_TEST_DOMAINS = range(60, 80)


@contextlib.contextmanager
def node_graph(domain_id: int, tmp_path: Path) -> Iterator[NodeGraph]:
    """The shared harness on one of the node tests' domains; every process it started is stopped after."""
    assert domain_id in NODE_TEST_DOMAINS, f"domain {domain_id} is outside the node tests' 60-79"
    graph = NodeGraph(domain_id, tmp_path)
    try:
        yield graph
    finally:
        graph.close()


def contract_publishers(graph: NodeGraph, *topics: tuple[type, str]) -> list:
    """A publisher of each ``(message type, topic)``, offering the QoS of the contract's publisher."""
    return [graph.node.create_publisher(msg_type, name, topic(name).qos) for msg_type, name in topics]


def monitor_input_publishers(graph: NodeGraph) -> list:
    """What the monitor node reads, as the interpolator and the plant publish it: program info,
    reference, encoder feedback and true state, in that order."""
    return contract_publishers(
        graph,
        (String, "/cnc/program_info"),
        (JointState, "/cnc/reference"),
        (JointState, "/drive/feedback"),
        (JointState, "/drive/true_state"),
    )
