"""Topic-level test of the monitor node (a subprocess) fed with synthetic feedback."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Vector3Stamped
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from cnc_interpolator.toolpath import paper_circle
from cnc_ros.contract import reader_qos
from contour_monitor.analysis import metrics_from_arrays

from node_harness import contract_publishers, monitor_input_publishers, node_graph


@pytest.fixture
def graph(request, tmp_path):
    with node_graph(request.param, tmp_path) as g:
        yield g


def _stamp(msg, k: int) -> None:
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * 1_000_000, 1_000_000_000)


def _tick(msg) -> int:
    return (msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec) // 1_000_000


@pytest.mark.slow
@pytest.mark.parametrize("graph", [65], indirect=True)
def test_radial_offset_gives_contour_error(graph):
    n, start, end, d = 400, 60, 340, 2
    offset_mm = 0.030
    g = graph
    info_pub, ref_pub, fb_pub, true_pub = monitor_input_publishers(g)
    contour: list[Vector3Stamped] = []
    tracking: list[JointState] = []
    stats: list[DiagnosticArray] = []
    outputs = [
        g.node.create_subscription(msg_type, name, received.append, reader_qos(name))
        for msg_type, name, received in (
            (Vector3Stamped, "/monitor/contour_error", contour),
            (JointState, "/monitor/tracking_error", tracking),
            (DiagnosticArray, "/monitor/statistics", stats),
        )
    ]
    info = {
        "path": "circle",
        "sample_period_s": 0.001,
        "started": True,
        "start_tick": 0,
        "num_samples": n,
        "motion_start_tick": start,
        "motion_end_tick": end,
    }
    info_pub.publish(String(data=json.dumps(info)))
    g.start(
        "monitor",
        "-p",
        "path:=circle",
        "-p",
        f"delay_steps:={d}",
        "-p",
        "statistics_period_ticks:=100",
        "-p",
        "simulation.record_before_s:=0.02",
        "-p",
        "rest_window_ticks:=10",
    )
    pubs = (ref_pub, fb_pub, true_pub)
    assert g.spin_until(lambda: all(p.get_subscription_count() >= 1 for p in pubs), 60.0)
    # The monitor's publishers must match our readers too, or its first messages go nowhere.
    assert g.spin_until(lambda: all(s.get_publisher_count() >= 1 for s in outputs), 60.0)
    # Matched at our end is not yet matched at the monitor's: its writers drop what they send to a reader
    # they have not discovered (volatile). Let discovery settle both ways, as the plant does before tick 0.
    g.spin_until(lambda: False, 0.5)

    R = 35.0
    ref_mm = np.empty((n, 2))
    fb_mm = np.empty((n, 2))
    for k in range(n):
        phase = 2 * math.pi * min(max(k - start, 0), end - start) / (end - start)
        angle = -math.pi / 2 + phase  # from the bottom, counter-clockwise
        ref_mm[k] = (R * math.cos(angle), R * math.sin(angle))
        lag = angle - 0.002  # the table lags along the path and sits 30 µm outside
        fb_mm[k] = ((R + offset_mm) * math.cos(lag), (R + offset_mm) * math.sin(lag))
    ref_m = (ref_mm * 1e-3).tolist()
    fb_m = (fb_mm * 1e-3).tolist()
    for k in range(n):
        m = JointState(name=["x", "y"], position=ref_m[k], velocity=[0.0, 0.0])
        _stamp(m, k)
        ref_pub.publish(m)
        f = JointState(name=["x", "y"], position=fb_m[k], velocity=[0.0, 0.0])
        _stamp(f, k)
        fb_pub.publish(f)
        t = JointState(name=["x", "y"], position=fb_m[k], velocity=[0.0, 0.0], effort=[0.0, 0.0])
        _stamp(t, k)
        true_pub.publish(t)
        if k % 50 == 0:
            g.executor.spin_once(timeout_sec=0.0)
    assert g.spin_until(
        lambda: (
            len(contour) >= n
            and len(tracking) >= n - d
            and any(s.status[0].message == "final" for s in stats)
        ),
        60.0,
    ), (len(contour), len(tracking), len(stats))

    assert [_tick(m) for m in contour] == list(range(n))
    for m in contour:
        assert m.vector.x == pytest.approx(30e-6, abs=1e-12)
        assert m.vector.y == pytest.approx(30e-6, abs=1e-12)
        assert m.vector.z == 0.0
    assert [_tick(m) for m in tracking] == list(range(d, n))
    for m in tracking:
        k = _tick(m)
        expected = [(ref_mm[k - d, i] - fb_mm[k, i]) * 1e-3 for i in range(2)]
        assert list(m.position) == pytest.approx(expected, abs=1e-15)
        assert list(m.name) == ["x", "y"]

    final = next(s for s in stats if s.status[0].message == "final")
    assert _tick(final) == n - 1
    by_name = {s.name: {kv.key: kv.value for kv in s.values} for s in final.status}
    assert float(by_name["contour_error"]["max_um"]) == pytest.approx(30.0, abs=1e-6)
    assert float(by_name["contour_error"]["rms_um"]) == pytest.approx(30.0, abs=1e-6)
    assert int(by_name["contour_error"]["count"]) == end + d - start + 1
    assert int(by_name["tracking_error_x"]["count"]) == end - start + 1
    # Table 2's window: from 20 ticks (record_before_s 0.02 s at 1 ms) before the motion to the last tick.
    assert int(by_name["table2_contour_error"]["count"]) == n - (start - 20)
    assert int(by_name["table2_tracking_error_y"]["count"]) == n - (start - 20)
    assert by_name["monitor"]["contour_window"] == f"{start}..{end + d}"
    assert by_name["monitor"]["tracking_window"] == f"{start + d}..{end + d}"
    # At rest (before the motion and after it, a whole turn later) the reference is the bottom of the
    # circle and the table sits 0.002 rad behind it on the radius R + 30 µm: r - y in closed form (µm).
    bottom, behind = -math.pi / 2, -math.pi / 2 - 0.002
    rest_um = {
        "x": (R * math.cos(bottom) - (R + offset_mm) * math.cos(behind)) * 1e3,
        "y": (R * math.sin(bottom) - (R + offset_mm) * math.sin(behind)) * 1e3,
    }
    for a in ("x", "y"):
        for key in (f"rest_before_{a}_um", f"rest_after_{a}_um", f"rest_true_before_{a}_um"):
            assert float(by_name["monitor"][key]) == pytest.approx(rest_um[a], rel=1e-9, abs=1e-9)
    # The final numbers are exactly the engine's (the shared window computation of analysis.py).
    expected = metrics_from_arrays(
        paper_circle(), ref_mm * 1e-3 * 1e3, fb_mm * 1e-3 * 1e3, fb_mm * 1e-3 * 1e3, d, start, end, 20, 10
    )
    assert float(by_name["contour_error"]["max_um"]) == expected["contour_error_um"]["max"]
    assert float(by_name["contour_error"]["rms_um"]) == expected["contour_error_um"]["rms"]
    for a in ("x", "y"):
        assert float(by_name[f"tracking_error_{a}"]["max_um"]) == expected["tracking_error_um"][a]["max"]
        assert float(by_name[f"tracking_error_{a}"]["rms_um"]) == expected["tracking_error_um"][a]["rms"]
        assert (
            float(by_name[f"table2_tracking_error_{a}"]["rms_um"])
            == expected["table2_error_um"]["tracking_error_um"][a]["rms"]
        )
        for when in ("before", "after"):
            assert float(by_name["monitor"][f"rest_{when}_{a}_um"]) == expected["rest_error_um"][when][a]
    assert (
        float(by_name["table2_contour_error"]["rms_um"])
        == expected["table2_error_um"]["contour_error_um"]["rms"]
    )
    periodic = [s for s in stats if s.status[0].message == "running"]
    assert [_tick(s) for s in periodic] == [99, 199, 299]


@pytest.mark.slow
@pytest.mark.parametrize("graph", [66], indirect=True)
def test_monitor_without_peers_says_what_it_waits_for(graph):
    monitor = graph.start("monitor")
    waiting = (
        "waiting for a publisher of /cnc/program_info, /cnc/reference, /drive/feedback, /drive/true_state\n"
    )
    # Said again every few seconds, not once.
    assert graph.spin_until(lambda: monitor.output().count(waiting) >= 2, 60.0), monitor.tail()
    # Once the interpolator's topics have a publisher, only the plant's are missing.
    contract_publishers(graph, (String, "/cnc/program_info"), (JointState, "/cnc/reference"))
    rest = "waiting for a publisher of /drive/feedback, /drive/true_state\n"
    assert graph.spin_until(lambda: rest in monitor.output(), 60.0), monitor.tail()
