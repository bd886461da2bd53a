"""Topic-level tests of the interpolator node (a subprocess), driven by a test node publishing /clock.

No test sleeps to see that nothing more arrives. How many references the node has sent is read from
the node itself where that count is settled: in its report while it waits for the first /clock, and in
the answer of ~/start or ~/load once the last reference the clock allows has arrived (references of one
writer arrive in order, and no clock follows).
"""

from __future__ import annotations

import json
import re

import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import SetBool, Trigger

from cnc_core.config import apply_overrides, load_config
from cnc_interpolator.build import build_interpolator
from cnc_ros.harness import NodeGraph, NodeProcess

from node_harness import contract_publishers, node_graph

LOOKAHEAD = 10
TIMEOUT_S = 30.0  # generous: a busy two-core machine
# Short rests keep the run short; Table 2's window must fit in the rest before the motion.
OVERRIDES = [
    "simulation.dwell_before_s=0.005",
    "simulation.dwell_after_s=0.005",
    "simulation.record_before_s=0.0",
]
CONFIG = apply_overrides(load_config(), OVERRIDES)
PARAMS = [arg for o in OVERRIDES for arg in ("-p", o.replace("=", ":="))] + [
    "-p",
    f"lookahead_ticks:={LOOKAHEAD}",
]
TS_NS = 1_000_000  # the shipped machine's Ts = 1 ms


@pytest.fixture
def graph(request, tmp_path):
    with node_graph(request.param, tmp_path) as g:
        yield g


def _tick(msg: JointState) -> int:
    return (msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec) // TS_NS


class Listener:
    """The test's side of the graph: /clock out; /cnc/reference and /cnc/program_info in."""

    def __init__(self, g: NodeGraph, depth: int = 1000) -> None:
        self.refs: list[JointState] = []
        self.infos: list[dict] = []
        latched = QoSProfile(
            depth=depth, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
        )
        g.node.create_subscription(JointState, "/cnc/reference", self.refs.append, latched)
        g.node.create_subscription(String, "/cnc/program_info", self._on_info, latched)
        (self._clock,) = contract_publishers(g, (Clock, "/clock"))  # as the plant offers it

    def _on_info(self, msg: String) -> None:
        self.infos.append(json.loads(msg.data))

    def ticks(self) -> list[int]:
        return [_tick(m) for m in self.refs]

    def matched(self) -> bool:
        return self._clock.get_subscription_count() >= 1

    def publish_clock(self, k: int) -> None:
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(k * TS_NS, 1_000_000_000)
        self._clock.publish(msg)


def _waiting_reports(node: NodeProcess) -> list[str]:
    return re.findall(r"waiting for /clock \(the plant\): ticks up to (-?\d+)", node.output())


def _set_string(graph: NodeGraph, name: str, value: str) -> bool:
    request = SetParameters.Request()
    request.parameters = [
        Parameter(name=name, value=ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value))
    ]
    return graph.call(SetParameters, "/interpolator/set_parameters", request).results[0].successful


def _sent_so_far(graph: NodeGraph) -> int:
    """How many references the node has sent, from the answer of ~/load (the program must be over)."""
    r = graph.call(Trigger, "/interpolator/load", Trigger.Request())
    assert r.success, r.message
    return int(re.fullmatch(r"loaded .*, started at tick (\d+)", r.message).group(1))


@pytest.mark.slow
@pytest.mark.parametrize("graph", [60], indirect=True)
def test_references_follow_clock_bit_for_bit(graph):
    interp = build_interpolator("circle", CONFIG)
    n = interp.num_samples
    assert n > LOOKAHEAD
    listener = Listener(graph)
    node = graph.start("interpolator", *PARAMS)
    assert graph.spin_until(lambda: len(listener.refs) >= LOOKAHEAD and listener.infos, TIMEOUT_S)
    # With no plant it says every few seconds what it waits for, and what it has sent: the lookahead
    # for clock -1 (ticks 0-9; the program is longer).
    assert graph.spin_until(lambda: len(_waiting_reports(node)) >= 2, TIMEOUT_S)
    assert set(_waiting_reports(node)) == {str(LOOKAHEAD - 1)}
    assert graph.spin_until(listener.matched, TIMEOUT_S)

    info = listener.infos[-1]
    assert info["started"] and info["start_tick"] == 0 and info["num_samples"] == n
    assert info["program_ticks"] == n and info["lookahead_ticks"] == LOOKAHEAD
    assert (info["motion_start_tick"], info["motion_end_tick"]) == (5, 5 + round(interp.duration_s / 0.001))

    # Lockstep for the first ticks: clock k releases tick k + lookahead.
    for k in range(5):
        listener.publish_clock(k)
        assert graph.spin_until(lambda k=k: len(listener.refs) >= k + LOOKAHEAD + 1, TIMEOUT_S)
    last_clock = n + 5
    for k in range(5, last_clock + 1):
        listener.publish_clock(k)
        if k % 50 == 0:
            graph.spin_until(lambda k=k: len(listener.refs) >= k + LOOKAHEAD + 1, TIMEOUT_S)
    total = last_clock + LOOKAHEAD + 1  # past the end the end point is held, hold ticks (capped: 10) ahead
    assert graph.spin_until(lambda: len(listener.refs) >= total, TIMEOUT_S)
    assert _sent_so_far(graph) == total
    assert listener.ticks() == list(range(total)), "a tick missing or duplicated"

    pos_m = (interp.position_mm * 1e-3).tolist()
    vel_m = (interp.velocity_mm_s * 1e-3).tolist()
    for k, m in enumerate(listener.refs):
        assert list(m.name) == ["x", "y"] and list(m.effort) == []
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
    listener = Listener(graph)
    graph.start("interpolator", *PARAMS, "-p", "autostart:=false")
    assert graph.spin_until(lambda: len(listener.refs) >= LOOKAHEAD and listener.infos, TIMEOUT_S)
    assert not listener.infos[-1]["started"] and listener.infos[-1]["motion_start_tick"] is None
    for m in listener.refs:
        assert list(m.velocity) == [0.0, 0.0]
        assert list(m.position) == [0.0, -0.035]  # the bottom of Section 5's circle (35 mm radius)

    # A malformed program: success false, the GCodeError names line and column; the node keeps running.
    bad = tmp_path / "bad.ngc"
    bad.write_text("G21 G90\nG1 X10 Y0 F600\nG1 X10 Y@5\n")
    assert _set_string(graph, "path", str(bad))
    r = graph.call(Trigger, "/interpolator/load", Trigger.Request())
    assert not r.success
    assert f"{bad}:3:" in r.message, r.message
    # The machine's keys are fixed for the node's lifetime; path and autostart may change.
    assert not _set_string(graph, "cutting.material", "steel")

    good = tmp_path / "square.ngc"
    good.write_text("G21 G90 G17\nG1 X-35 Y-35 F6000\nG1 X35\nG1 Y35\nG1 X-35\nG1 Y-35\n")
    assert _set_string(graph, "path", str(good))
    r = graph.call(Trigger, "/interpolator/load", Trigger.Request())
    assert r.success, r.message
    assert graph.spin_until(lambda: listener.infos[-1]["path"] == str(good), TIMEOUT_S)

    # Advance the clock a little, then start: the program starts at the first unpublished tick. Resting
    # ticks go out hold_lookahead_ticks (capped at the lookahead: 10) ahead, so clock 2 sent ticks 0-12.
    assert graph.spin_until(listener.matched, TIMEOUT_S)
    for k in range(3):
        listener.publish_clock(k)
    s = 2 + LOOKAHEAD + 1
    assert graph.spin_until(lambda: len(listener.refs) >= s, TIMEOUT_S)
    r = graph.call(Trigger, "/interpolator/start", Trigger.Request())
    assert r.success, r.message
    assert r.message == f"program {str(good)!r} starts at tick {s}"
    assert graph.spin_until(lambda: listener.infos[-1]["started"], TIMEOUT_S)
    info = listener.infos[-1]
    assert info["start_tick"] == s
    assert info["motion_start_tick"] == s + 5  # 0.005 s of rest at Ts = 1 ms
    assert graph.call(Trigger, "/interpolator/start", Trigger.Request()).success is False
    r = graph.call(Trigger, "/interpolator/load", Trigger.Request())
    assert not r.success and "running" in r.message

    interp = build_interpolator(str(good), CONFIG)
    for k in range(3, s + 40):
        listener.publish_clock(k)
    assert graph.spin_until(lambda: len(listener.refs) >= s + 40 + LOOKAHEAD, TIMEOUT_S)
    assert listener.ticks()[: s + 40 + LOOKAHEAD] == list(range(s + 40 + LOOKAHEAD))
    pos_m = (interp.position_mm * 1e-3).tolist()
    for k in range(s, s + 40 + LOOKAHEAD):
        assert list(listener.refs[k].position) == pos_m[k - s]


@pytest.mark.slow
@pytest.mark.parametrize("graph", [63], indirect=True)
def test_resting_ticks_go_out_only_hold_lookahead_ahead(graph):
    hold, lookahead = 20, 5000
    interp = build_interpolator("circle", CONFIG)
    n = interp.num_samples
    assert hold < n < lookahead
    listener = Listener(graph, depth=5000)
    own = ["-p", f"lookahead_ticks:={lookahead}", "-p", f"hold_lookahead_ticks:={hold}"]
    node = graph.start("interpolator", *PARAMS, *own)
    # The whole program before any clock, and not one resting tick past its end (clock -1 + 20 < n - 1).
    assert graph.spin_until(lambda: len(listener.refs) >= n and listener.infos, TIMEOUT_S)
    assert graph.spin_until(lambda: _waiting_reports(node), TIMEOUT_S)
    assert _waiting_reports(node)[0] == str(n - 1)
    assert listener.infos[-1]["hold_lookahead_ticks"] == hold
    assert graph.spin_until(listener.matched, TIMEOUT_S)
    # Clocks up to n - 21 allow nothing new: max(k + 20, n - 1) = n - 1. From clock n - 20 on, the end
    # point at rest, 20 ticks ahead of the clock: clock n + 5 sends up to n + 25.
    for k in (0, n // 2, n - 21, n - 20, n + 5):
        listener.publish_clock(k)
    assert graph.spin_until(lambda: len(listener.refs) >= n + 26, TIMEOUT_S)
    assert _sent_so_far(graph) == n + 26
    assert listener.ticks() == list(range(n + 26))
    end = (interp.position_mm[-1] * 1e-3).tolist()
    for m in listener.refs[n:]:
        assert list(m.position) == end and list(m.velocity) == [0.0, 0.0]


@pytest.mark.slow
@pytest.mark.parametrize("graph", [62], indirect=True)
def test_amplifiers_off_abort_the_program_and_hold_its_reference(graph):
    """The plant's /interpolator/amplifiers (std_srvs/SetBool), called right after its /clock of tick
    300 went out (as the lockstep plant calls it, before the next clock): the node takes that clock
    first, so the ticks it allows (up to 310, the lookahead of 10) go out as the program has them, and
    every later one holds the reference of tick 300 at rest, also after the amplifiers come on again; a
    new program may then be loaded."""
    interp = build_interpolator("circle", CONFIG)
    abort_at = 300
    assert interp.motion_start_tick < abort_at < interp.num_samples - LOOKAHEAD
    listener = Listener(graph)
    graph.start("interpolator", *PARAMS)
    assert graph.spin_until(lambda: len(listener.refs) >= LOOKAHEAD, TIMEOUT_S)
    assert graph.spin_until(listener.matched, TIMEOUT_S)
    for k in range(0, abort_at, 25):
        listener.publish_clock(k)
    listener.publish_clock(abort_at)
    off = graph.call(SetBool, "/interpolator/amplifiers", SetBool.Request(data=False))
    first_held = abort_at + LOOKAHEAD + 1
    assert off.success and off.message.startswith(
        f"program 'circle' aborted at tick {abort_at} (amplifiers off): the reference of that tick held "
        f"from tick {first_held} on (ticks up to {first_held - 1} were out already)"
    ), off.message
    on = graph.call(SetBool, "/interpolator/amplifiers", SetBool.Request(data=True))
    assert on.success and on.message == "amplifiers on: the aborted program stays held"
    for k in range(abort_at + 1, abort_at + 101):
        listener.publish_clock(k)
    total = abort_at + 100 + LOOKAHEAD + 1
    assert graph.spin_until(lambda: len(listener.refs) >= total, TIMEOUT_S)
    assert _sent_so_far(graph) == total  # ~/load is no longer refused: the program is over
    assert listener.ticks() == list(range(total))
    pos_m = (interp.position_mm * 1e-3).tolist()
    vel_m = (interp.velocity_mm_s * 1e-3).tolist()
    assert any(v != 0.0 for v in vel_m[abort_at])  # aborted in motion
    for k, m in enumerate(listener.refs):
        if k < first_held:
            assert (list(m.position), list(m.velocity)) == (pos_m[k], vel_m[k]), k
        else:
            assert (list(m.position), list(m.velocity)) == (pos_m[abort_at], [0.0, 0.0]), k
