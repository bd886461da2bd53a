"""Topic-level tests of the interpolator node (a subprocess), driven by a test node publishing /clock."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

rclpy = pytest.importorskip("rclpy")

from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue  # noqa: E402
from rcl_interfaces.srv import SetParameters  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import String  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from cnc_interpolator.interpolator import Interpolator, InterpolatorSettings  # noqa: E402
from cnc_interpolator.toolpath import paper_circle  # noqa: E402
from cnc_ros.harness import NodeGraph  # noqa: E402

BIN = Path(sys.executable).parent
LOOKAHEAD = 10
SETTINGS = InterpolatorSettings(dwell_before_s=0.005, dwell_after_s=0.005)
PARAMS = ["-p", "dwell_before_s:=0.005", "-p", "dwell_after_s:=0.005", "-p", f"lookahead_ticks:={LOOKAHEAD}"]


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


def _tick(msg: JointState) -> int:
    return (msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec) // 1_000_000


def _listen(g: Graph, depth: int = 1000):
    refs: list[JointState] = []
    infos: list[dict] = []
    latched = QoSProfile(
        depth=depth, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
    )
    g.node.create_subscription(JointState, "/cnc/reference", refs.append, latched)
    g.node.create_subscription(
        String, "/cnc/program_info", lambda m: infos.append(json.loads(m.data)), latched
    )
    clock = g.node.create_publisher(
        Clock, "/clock", QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    )
    return refs, infos, clock


def _publish_clock(pub, k: int) -> None:
    msg = Clock()
    msg.clock.sec, msg.clock.nanosec = divmod(k * 1_000_000, 1_000_000_000)
    pub.publish(msg)


@pytest.mark.slow
@pytest.mark.parametrize("graph", [60], indirect=True)
def test_references_follow_clock_bit_for_bit(graph):
    refs, infos, clock = _listen(graph)
    graph.start("interpolator", *PARAMS)
    assert graph.spin_until(lambda: len(refs) >= LOOKAHEAD and infos), "no initial burst"
    graph.spin_until(lambda: False, 0.3)
    assert [_tick(m) for m in refs] == list(range(LOOKAHEAD)), "more than the lookahead before any clock"
    assert graph.spin_until(lambda: clock.get_subscription_count() >= 1)

    interp = Interpolator(paper_circle(), None, SETTINGS)
    n = interp.num_samples
    info = infos[-1]
    assert info["started"] and info["start_tick"] == 0 and info["num_samples"] == n
    assert info["motion_start_tick"] == round(interp.motion_start_s / 0.001)
    assert info["motion_end_tick"] == info["motion_start_tick"] + round(interp.duration_s / 0.001)

    # Lockstep for the first ticks: clock k releases exactly tick k + lookahead.
    for k in range(5):
        _publish_clock(clock, k)
        assert graph.spin_until(lambda k=k: len(refs) >= k + LOOKAHEAD + 1)
        graph.spin_until(lambda: False, 0.02)
        assert _tick(refs[-1]) == k + LOOKAHEAD
    last_clock = n + 5
    for k in range(5, last_clock + 1):
        _publish_clock(clock, k)
        if k % 50 == 0:
            graph.spin_until(lambda k=k: len(refs) >= k + LOOKAHEAD + 1, 5.0)
    total = last_clock + LOOKAHEAD + 1
    assert graph.spin_until(lambda: len(refs) >= total, 10.0)
    graph.spin_until(lambda: False, 0.2)
    ticks = [_tick(m) for m in refs]
    assert ticks == list(range(total)), "a tick missing or duplicated"

    pos_m = (interp.position_mm * 1e-3).tolist()
    vel_m = (interp.velocity_mm_s * 1e-3).tolist()
    for k, m in enumerate(refs):
        assert list(m.name) == ["x", "y"]
        assert m.header.stamp.sec == k // 1000 and m.header.stamp.nanosec == (k % 1000) * 1_000_000
        if k < n:
            assert list(m.position) == pos_m[k], k  # bit for bit
            assert list(m.velocity) == vel_m[k], k
        else:  # past the end: the end point at rest
            assert list(m.position) == pos_m[-1]
            assert list(m.velocity) == [0.0, 0.0]


@pytest.mark.slow
@pytest.mark.parametrize("graph", [61], indirect=True)
def test_start_and_load_services(graph, tmp_path):
    refs, infos, clock = _listen(graph)
    graph.start("interpolator", *PARAMS, "-p", "autostart:=false")
    assert graph.spin_until(lambda: len(refs) >= LOOKAHEAD and infos)
    assert not infos[-1]["started"] and infos[-1]["motion_start_tick"] is None
    start_point = [float(v) * 1e-3 for v in paper_circle().start]
    for m in refs:
        assert list(m.velocity) == [0.0, 0.0]
        assert list(m.position) == start_point

    # A malformed program: success false, the GCodeError names line and column; the node keeps running.
    bad = tmp_path / "bad.ngc"
    bad.write_text("G21 G90\nG1 X10 Y0 F600\nG1 X10 Y@5\n")
    set_path = SetParameters.Request()
    set_path.parameters = [
        Parameter(
            name="path", value=ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=str(bad))
        )
    ]
    assert graph.call(SetParameters, "/interpolator/set_parameters", set_path).results[0].successful
    r = graph.call(Trigger, "/interpolator/load", Trigger.Request())
    assert not r.success
    assert f"{bad}:3:" in r.message, r.message

    good = tmp_path / "square.ngc"
    good.write_text("G21 G90 G17\nG1 X-35 Y-35 F6000\nG1 X35\nG1 Y35\nG1 X-35\nG1 Y-35\n")
    set_path.parameters[0].value.string_value = str(good)
    assert graph.call(SetParameters, "/interpolator/set_parameters", set_path).results[0].successful
    r = graph.call(Trigger, "/interpolator/load", Trigger.Request())
    assert r.success, r.message
    assert graph.spin_until(lambda: infos[-1]["path"] == str(good))

    # Advance the clock a little, then start: the program starts at the first unpublished tick.
    for k in range(3):
        _publish_clock(clock, k)
    assert graph.spin_until(lambda: len(refs) >= LOOKAHEAD + 3)
    r = graph.call(Trigger, "/interpolator/start", Trigger.Request())
    assert r.success, r.message
    assert graph.spin_until(lambda: infos[-1]["started"])
    info = infos[-1]
    first_unpublished = len(refs)
    assert info["start_tick"] == first_unpublished
    assert graph.call(Trigger, "/interpolator/start", Trigger.Request()).success is False
    r = graph.call(Trigger, "/interpolator/load", Trigger.Request())
    assert not r.success and "running" in r.message

    from cnc_interpolator.gcode import load_gcode

    program = load_gcode(good, rapid_feed_mm_s=170.0)
    interp = Interpolator(program.toolpath, program.feeds_mm_s, SETTINGS)
    s = info["start_tick"]
    for k in range(3, s + 40):
        _publish_clock(clock, k)
    assert graph.spin_until(lambda: len(refs) >= s + 40 + LOOKAHEAD)
    pos_m = (interp.position_mm * 1e-3).tolist()
    by_tick = {_tick(m): m for m in refs}
    assert len(by_tick) == len(refs)
    for k in range(s, s + 40 + LOOKAHEAD):
        assert list(by_tick[k].position) == pos_m[k - s]
    assert info["motion_start_tick"] == s + round(interp.motion_start_s / 0.001)


@pytest.mark.slow
@pytest.mark.parametrize("graph", [63], indirect=True)
def test_resting_ticks_go_out_only_hold_lookahead_ahead(graph):
    refs, infos, clock = _listen(graph, depth=5000)
    hold, lookahead = 20, 5000
    n = Interpolator(paper_circle(), None, SETTINGS).num_samples
    assert hold < n < lookahead
    graph.start(
        "interpolator",
        *PARAMS,
        "-p",
        f"lookahead_ticks:={lookahead}",
        "-p",
        f"hold_lookahead_ticks:={hold}",
    )
    # The whole program before any clock, and not one resting tick past its end (clock -1 + 20 < n - 1).
    assert graph.spin_until(lambda: len(refs) >= n and infos, 10.0)
    assert graph.spin_until(lambda: clock.get_subscription_count() >= 1)
    graph.spin_until(lambda: False, 0.3)
    assert [_tick(m) for m in refs] == list(range(n))
    assert infos[-1]["hold_lookahead_ticks"] == hold
    # Clocks up to n - 21 allow nothing new: max(k + 20, n - 1) = n - 1.
    for k in (0, n // 2, n - 21):
        _publish_clock(clock, k)
    graph.spin_until(lambda: False, 0.3)
    assert len(refs) == n
    # From clock n - 20 on, the end point at rest, 20 ticks ahead of the clock.
    _publish_clock(clock, n - 20)
    assert graph.spin_until(lambda: len(refs) >= n + 1)
    _publish_clock(clock, n + 5)
    assert graph.spin_until(lambda: len(refs) >= n + 26)
    graph.spin_until(lambda: False, 0.3)
    assert [_tick(m) for m in refs] == list(range(n + 26))
    end = [float(v) * 1e-3 for v in Interpolator(paper_circle(), None, SETTINGS).position_mm[-1]]
    for m in refs[n:]:
        assert list(m.position) == end and list(m.velocity) == [0.0, 0.0]
