"""A following-error trip in the node graph (`cnc run`): the same trip as the engine's, recorded.

The plant's ``feedback_frozen_from_tick`` freezes its encoders and tachometers mid-circle. The servo
that trips reports it on /diagnostics and has the plant disable every amplifier before the command of
that tick is applied (``/plant/disable_amplifiers``), so that the graph's run equals the engine's bit for
bit, trip included; composed into one process (``compose``) as well, where that call goes to the plant's
service in the same thread directly (over DDS it would wait its whole 5 s timeout for the thread that is
to answer). Own ROS_DOMAIN_IDs (107-109), localhost discovery; no process may be left.
"""

import numpy as np
import pytest
from test_graph import cnc_run_to_the_end

from axis_servo.following_error import TRIP_STATUS_NAME
from cnc_bringup.engine import Engine
from cnc_bringup.graph import GraphRunner
from cnc_core.config import load_config
from contour_monitor.analysis import read_recording

from node_harness import wait_gone

pytestmark = pytest.mark.slow

STRATEGY = "zpetc+ppc+dc+ffric"
FROZEN_FROM = 1500  # mid-circle (the motion runs from tick 880 to 2299)
ERROR_LEVEL = 2  # diagnostic_msgs/DiagnosticStatus.ERROR


@pytest.mark.parametrize("compose", [False, True], ids=["process-per-node", "composed"])
def test_frozen_feedback_trips_the_graph_as_the_engine(tmp_path, compose):
    config = load_config()
    domain = 109 if compose else 107
    runner = GraphRunner(
        config,
        "circle",
        STRATEGY,
        record=tmp_path / "trip.mcap",
        progress=False,
        domain_id=domain,
        feedback_frozen_from_tick=FROZEN_FROM,
        compose=compose,
    )
    try:
        summary = runner.run().summary
    finally:
        runner.stop_all()
    assert summary["composed"] is compose
    assert wait_gone(domain) == []
    engine = Engine(config, "circle", STRATEGY)
    engine.plant.feedback_frozen_from_tick = FROZEN_FROM
    expected = engine.run()
    fault = summary["fault"]
    assert fault == expected.fault and fault["tick"] > FROZEN_FROM
    for key, value in expected.summary().items():
        assert summary[key] == value, key
    # The recording holds the trip, the amplifiers' disabling at the same tick, and the 0 V after it.
    rec = read_recording(tmp_path / "trip.mcap", config.sample_period_s)
    errors = [s for s in rec.diagnostics if s["level"] == ERROR_LEVEL]
    trips = [s for s in errors if s["name"] == TRIP_STATUS_NAME]
    # Both servos may trip at one tick; their statuses reach the recorder in either order.
    assert min(t["tick"] for t in trips) == fault["tick"]
    (trip,) = [t for t in trips if t["tick"] == fault["tick"] and t["values"]["axis"] == fault["axis"]]
    assert float(trip["values"]["error_mm"]) == fault["error_mm"]
    disabled = [s for s in errors if s["name"] == "plant/amplifiers"]
    assert [s["tick"] for s in disabled] == [fault["tick"]]
    axis = rec.axes.index(fault["axis"])
    assert np.all(rec.command_v[fault["tick"] :, axis] == 0.0)
    np.testing.assert_array_equal(rec.true_position_mm, expected.record.true_position_mm)
    np.testing.assert_array_equal(rec.command_v, expected.record.command_v)


def test_cnc_run_with_a_1_ma_amplifier_exits_1_naming_the_trip():
    domain = 108
    args = ("--path", "circle", "--set", "axes.x.current_limit_a=0.001", "--json")
    code, out, err = cnc_run_to_the_end(domain, *args)
    assert code == 1, err
    assert err.strip().splitlines()[-1].startswith("cnc run: following error on axis x at tick ")
    assert '"fault": {"axis": "x"' in out
    assert wait_gone(domain) == []
