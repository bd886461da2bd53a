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


def _frozen_graph_run(path: str, frozen_from: int, record, domain: int, compose: bool = False) -> dict:
    """`cnc run`'s summary of ``path`` with every sensor frozen from tick ``frozen_from``, recorded;
    no process of it left."""
    runner = GraphRunner(
        load_config(),
        path,
        STRATEGY,
        record=record,
        progress=False,
        domain_id=domain,
        feedback_frozen_from_tick=frozen_from,
        compose=compose,
    )
    try:
        summary = runner.run().summary
    finally:
        runner.stop_all()
    assert wait_gone(domain) == []
    return summary


@pytest.mark.parametrize("compose", [False, True], ids=["process-per-node", "composed"])
def test_frozen_feedback_trips_the_graph_as_the_engine(tmp_path, compose):
    config = load_config()
    summary = _frozen_graph_run(
        "circle", FROZEN_FROM, tmp_path / "trip.mcap", 109 if compose else 107, compose
    )
    assert summary["composed"] is compose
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


#: 12 s of motion at 10 mm/s, longer than the interpolator's 10 s lookahead: a trip early in it leaves
#: ticks of the program that the interpolator has not sent when the plant tells it of the trip.
LONG_PROGRAM = "G21 G90\nG1 X50 Y0 F600\nG1 X50 Y10\nG1 X0 Y10\nG1 X0 Y0\n"
LONG_FROZEN_FROM = 1000


def test_a_trip_aborts_the_interpolators_program_in_the_graph_as_in_the_engine(tmp_path):
    """The plant tells the interpolator of the trip's amplifier-off as it tells the servos: the ticks
    it had not yet sent hold the reference of the trip's tick at rest, from the one after the lookahead
    of that tick's clock; the recorded reference, every metric and the trip equal the engine's, which
    holds its reference the same way (cnc_bringup.engine.reference_after_abort)."""
    program = tmp_path / "long.ngc"
    program.write_text(LONG_PROGRAM)
    config = load_config()
    summary = _frozen_graph_run(str(program), LONG_FROZEN_FROM, tmp_path / "abort.mcap", 110)
    engine = Engine(config, str(program), STRATEGY)
    engine.plant.feedback_frozen_from_tick = LONG_FROZEN_FROM
    expected = engine.run()
    fault = summary["fault"]
    assert fault == expected.fault and fault["tick"] > LONG_FROZEN_FROM
    rec = read_recording(tmp_path / "abort.mcap", config.sample_period_s)
    differ = np.flatnonzero((rec.reference_mm != expected.record.reference_mm).any(axis=1))
    assert differ.size == 0, (differ[:5], differ.size, len(rec.reference_mm))
    for key, value in expected.summary().items():
        assert summary[key] == value, key
    program_mm = (np.asarray(engine.interpolator.position_mm) * 1e-3) * 1e3
    k = fault["tick"]
    first_held = k + 10_000 + 1  # the interpolator's default lookahead ahead of the trip's clock
    assert first_held < len(program_mm) - 500, "the program must outlast the lookahead after the trip"
    np.testing.assert_array_equal(rec.reference_mm[:first_held], program_mm[:first_held])
    assert np.all(rec.reference_mm[first_held:] == program_mm[k])
    assert not np.all(program_mm[first_held:] == program_mm[k])  # the program itself moves on
    np.testing.assert_array_equal(rec.reference_mm, expected.record.reference_mm)
    np.testing.assert_array_equal(rec.true_position_mm, expected.record.true_position_mm)
