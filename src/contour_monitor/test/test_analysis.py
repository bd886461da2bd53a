"""analysis.py: the metric windows against closed forms; a recording read back gives the engine's metrics."""

from __future__ import annotations

import json

import numpy as np
import pytest
import rclpy.serialization as rclpy_serialization
from sensor_msgs.msg import JointState
from std_msgs.msg import String

import cnc_bringup.engine as engine_mod
import cnc_core.config as config_mod
from cnc_interpolator.build import interpolator_settings
from cnc_interpolator.interpolator import Interpolator
from cnc_interpolator.toolpath import Line, Toolpath
from cnc_ros.canonical import CdrCanonicalizer, stamp_ns
from contour_monitor.analysis import metrics_from_arrays, read_recording, recording_metrics
from contour_monitor.mcap_writer import Ros2McapWriter
from contour_monitor.metrics import error_report
from contour_monitor.statistics import RunningStatistics


@pytest.fixture(scope="module")
def run():
    config = config_mod.load_config()
    result = engine_mod.Engine(config, "circle", "zpetc+ppc+dc+ffric").run()
    return config, result


def _record_before(config) -> int | None:
    before = config.simulation.get("record_before_s")
    return None if before is None else round(before / config.sample_period_s)


# --- The metric windows against closed forms, on synthetic input -------------------------------------
#
# The windows (README, "cnc sim"; errors_and_metrics' docstring), for motion ticks [start, end] and the
# ZPETC delay d:
#   contour_error_um    ticks [start, end + d]                    (contour error: position vs the path)
#   tracking_error_um   ticks [start + d, end + d]                (r(k - d) - y(k))
#   table2_error_um     ticks [max(start - record_before, d), last]   (Table 2's window)
#   rest_error_um       mean of r(k) - y(k) over the 50 ticks before start and over the last 50 ticks
#
# The synthetic run: a straight path along +x, so that the contour error of (x, y) with x inside the line
# is -y (positive on the right of travel), and the reference y is 0, so that the y tracking error equals
# the contour error. The feedback is built from the errors wanted: y_fb(k) = -c(k) and
# x_fb(k) = x_ref(k - d) - e_x(k). Each expected figure below is a closed form in the values put in.

N_TICKS, START, END, DELAY = 400, 100, 339, 2
LINE = Toolpath((Line((-10.0, 0.0), (110.0, 0.0)),), name="line")
#: README: the rest errors are the mean over the last 50 ms; Ts = 1 ms (the paper's servo period).
REST_TICKS = round(0.050 / 0.001)
MM = 1e-3  # one µm in mm: the inputs are mm, the reports µm


def _reference_x() -> np.ndarray:
    """At rest at 0 mm until START, 0.4 mm per tick to END, at rest after: inside the line throughout."""
    k = np.arange(N_TICKS)
    return 0.4 * np.clip(k - START, 0, END - START)


def _synthetic(contour_mm, tracking_x_mm, contour_true_mm=None):
    """Reference, feedback and true positions (ticks × 2, mm) with the given per-tick errors (mm)."""
    xr = _reference_x()
    ref = np.column_stack([xr, np.zeros(N_TICKS)])
    x_delayed = np.concatenate([np.full(DELAY, xr[0]), xr[:-DELAY]])
    fb = np.column_stack([x_delayed - tracking_x_mm, -np.asarray(contour_mm)])
    true_c = contour_mm if contour_true_mm is None else contour_true_mm
    true = np.column_stack([x_delayed - tracking_x_mm, -np.asarray(true_c)])
    return ref, fb, true


def _metrics(ref, fb, true, record_before_ticks=None):
    return metrics_from_arrays(LINE, ref, fb, true, DELAY, START, END, record_before_ticks)


def _window(lo, hi, inside, outside):
    """``inside`` on ticks [lo, hi], ``outside`` elsewhere."""
    k = np.arange(N_TICKS)
    return np.where((k >= lo) & (k <= hi), inside, outside)


def test_motion_windows_take_exactly_their_ticks():
    # A constant error inside each window and a five to ten times larger one on every other tick: the
    # window's max and RMS are the constant, and one tick too many on either side would show as the
    # outside value in the max.
    c_in, c_out = 4.0 * MM, 20.0 * MM
    e_in, e_out = 3.0 * MM, 30.0 * MM
    contour = _window(START, END + DELAY, c_in, c_out)
    tracking_x = _window(START + DELAY, END + DELAY, e_in, e_out)
    m = _metrics(*_synthetic(contour, tracking_x, contour_true_mm=contour / 2))
    assert m["contour_error_um"] == pytest.approx({"max": 4.0, "rms": 4.0}, rel=1e-9)
    assert m["contour_error_true_um"] == pytest.approx({"max": 2.0, "rms": 2.0}, rel=1e-9)
    # The tracking window starts d ticks after the contour window: the ticks [start, start + d) carry
    # e_out on x, and on y the contour value c_in, which equals the window's own value.
    assert m["tracking_error_um"]["x"] == pytest.approx({"max": 3.0, "rms": 3.0}, rel=1e-9)
    assert m["tracking_error_um"]["y"] == pytest.approx({"max": 4.0, "rms": 4.0}, rel=1e-9)


def test_motion_windows_ramp_and_sine_rms_in_closed_form():
    k = np.arange(N_TICKS)
    # Contour error: a ramp a·j over the window's N ticks (j = 0 .. N - 1), 1 mm outside.
    a = 0.1 * MM
    n_contour = END + DELAY - START + 1
    contour = _window(START, END + DELAY, a * (k - START), 1.0)
    # Tracking x: A sin(2π j / P) over the window (j = 0 .. 239), ten whole periods of P = 24 ticks, so
    # that mean(sin²) = 1/2 exactly and j = 6 hits the crest; 1 mm outside.
    amplitude, period = 7.0 * MM, 24
    n_tracking = END - START + 1
    assert n_tracking % period == 0 and period % 4 == 0
    sine = amplitude * np.sin(2 * np.pi * (k - START - DELAY) / period)
    tracking_x = _window(START + DELAY, END + DELAY, sine, 1.0)
    m = _metrics(*_synthetic(contour, tracking_x))

    def sum_of_squares(m_):  # 0² + 1² + ... + m²
        return m_ * (m_ + 1) * (2 * m_ + 1) / 6

    rms_ramp = a * np.sqrt(sum_of_squares(n_contour - 1) / n_contour)
    assert m["contour_error_um"]["max"] == pytest.approx(a * (n_contour - 1) / MM, rel=1e-12)
    assert m["contour_error_um"]["rms"] == pytest.approx(rms_ramp / MM, rel=1e-12)
    # The y tracking error is the same ramp, seen from tick start + d: j = d .. N - 1.
    rms_y = a * np.sqrt((sum_of_squares(n_contour - 1) - sum_of_squares(DELAY - 1)) / (n_contour - DELAY))
    assert m["tracking_error_um"]["y"]["max"] == pytest.approx(a * (n_contour - 1) / MM, rel=1e-12)
    assert m["tracking_error_um"]["y"]["rms"] == pytest.approx(rms_y / MM, rel=1e-12)
    assert m["tracking_error_um"]["x"]["max"] == pytest.approx(7.0, rel=1e-12)
    assert m["tracking_error_um"]["x"]["rms"] == pytest.approx(7.0 / np.sqrt(2), rel=1e-12)


@pytest.mark.parametrize("record_before", [30, START + 10])
def test_table2_window_is_the_motion_with_record_before_and_all_of_the_rest_after(record_before):
    # Three levels: p over [first, start), q over the motion [start, end + d], r over (end + d, last];
    # a large value before ``first``. RMS² is the tick-weighted mean of the squares. With record_before
    # beyond start - d the window starts at tick d, the first with a tracking error.
    first = max(START - record_before, DELAY)
    k = np.arange(N_TICKS)
    levels = {"contour": (1.0, 6.0, 2.0, 50.0), "x": (2.0, 5.0, 1.0, 40.0)}
    signals = {}
    for name, (p, q, r, outside) in levels.items():
        signals[name] = MM * np.select([k < first, k < START, k <= END + DELAY], [outside, p, q], default=r)
    n_p, n_q, n_r = START - first, END + DELAY - START + 1, N_TICKS - 1 - (END + DELAY)
    m = _metrics(*_synthetic(signals["contour"], signals["x"]), record_before_ticks=record_before)
    t2 = m["table2_error_um"]
    for name, (p, q, r, _) in levels.items():
        got = t2["contour_error_um"] if name == "contour" else t2["tracking_error_um"]["x"]
        rms = np.sqrt((n_p * p**2 + n_q * q**2 + n_r * r**2) / (n_p + n_q + n_r))
        assert got == pytest.approx({"max": max(p, q, r), "rms": rms}, rel=1e-12), name
    p, q, r, _ = levels["contour"]
    rms = np.sqrt((n_p * p**2 + n_q * q**2 + n_r * r**2) / (n_p + n_q + n_r))
    assert t2["tracking_error_um"]["y"] == pytest.approx({"max": q, "rms": rms}, rel=1e-12)
    # Without record_before there is no Table 2 window.
    assert "table2_error_um" not in _metrics(*_synthetic(signals["contour"], signals["x"]))


def test_rest_windows_are_the_mean_of_the_last_50_ms_before_and_after_the_motion():
    # r - y is a ramp u0 + u1·j (j = 0 .. 49) in each rest window, whose mean is u0 + u1·49/2, and 1 mm
    # (x) or -1 mm (y) on every other tick; the true position has its own values.
    k = np.arange(N_TICKS)
    before = (k >= START - REST_TICKS) & (k < START)
    after = k >= N_TICKS - REST_TICKS
    j_before = k - (START - REST_TICKS)
    j_after = k - (N_TICKS - REST_TICKS)

    def rest_signal(u0_before, u0_after, u1, outside):
        return MM * np.select(
            [before, after], [u0_before + u1 * j_before, u0_after + u1 * j_after], default=outside
        )

    ref = np.column_stack([_reference_x(), np.zeros(N_TICKS)])
    ex = rest_signal(1.0, -2.0, 0.02, 1000.0)  # µm → mm
    ey = rest_signal(-3.0, 0.5, -0.04, -1000.0)
    fb = ref - np.column_stack([ex, ey])
    true = ref - 0.5 * np.column_stack([ex, ey])
    m = metrics_from_arrays(LINE, ref, fb, true, DELAY, START, END)  # default rest window
    ramp_mean = (REST_TICKS - 1) / 2
    expected = {
        "before": {"x": 1.0 + 0.02 * ramp_mean, "y": -3.0 - 0.04 * ramp_mean},
        "after": {"x": -2.0 + 0.02 * ramp_mean, "y": 0.5 - 0.04 * ramp_mean},
    }
    for when in ("before", "after"):
        assert m["rest_error_um"][when] == pytest.approx(expected[when], rel=1e-9)
        half = {a: v / 2 for a, v in expected[when].items()}
        assert m["rest_error_true_um"][when] == pytest.approx(half, rel=1e-9)


def test_error_report_of_a_sine_in_micrometres():
    # metrics.error_report on statistics fed in mm: A sin over whole periods has max A, RMS A/√2 (µm).
    stats = RunningStatistics()
    stats.extend(0.005 * np.sin(2 * np.pi * np.arange(400) / 40))
    tracking = {"x": RunningStatistics(), "y": RunningStatistics()}
    tracking["x"].extend([0.001] * 10)
    tracking["y"].extend([-0.002, 0.002])
    report = error_report(stats, tracking)
    assert report["contour_error_um"] == pytest.approx({"max": 5.0, "rms": 5.0 / np.sqrt(2)}, rel=1e-12)
    assert report["tracking_error_um"]["x"] == pytest.approx({"max": 1.0, "rms": 1.0}, rel=1e-12)
    assert report["tracking_error_um"]["y"] == pytest.approx({"max": 2.0, "rms": 2.0}, rel=1e-12)


def _write(path, config, result) -> None:
    """The engine's run as the graph publishes it: metres = mm * 1e-3, stamps k · Ts."""
    rec = result.record
    canon = CdrCanonicalizer(JointState)
    serialize = rclpy_serialization.serialize_message
    interp = Interpolator(result.toolpath, None, interpolator_settings(config))
    ref_m = (interp.position_mm * 1e-3).tolist()
    with Ros2McapWriter(path, compression=None) as w:
        for topic in ("/cnc/reference", "/drive/feedback", "/drive/true_state", "/axis_x/command"):
            w.add_topic(topic, "sensor_msgs/msg/JointState")
        w.add_topic("/cnc/program_info", "std_msgs/msg/String")
        info = {
            "path": "circle",
            "sample_period_s": result.sample_period_s,
            "motion_start_tick": result.motion_start_tick,
            "motion_end_tick": result.motion_end_tick,
            "num_samples": result.ticks,
        }
        w.write("/cnc/program_info", serialize(String(data=json.dumps(info))), 0)
        fb_m = (rec.feedback_position_mm * 1e-3).tolist()
        true_m = (rec.true_position_mm * 1e-3).tolist()
        for k in range(result.ticks):
            t = k * 1_000_000
            msg = JointState(name=["x", "y"])
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t, 1_000_000_000)
            msg.position = ref_m[k]
            w.write("/cnc/reference", canon.canonical(serialize(msg)), t)
            msg.position = fb_m[k]
            msg.velocity = rec.feedback_velocity_rad_s[k].tolist()
            w.write("/drive/feedback", canon.canonical(serialize(msg)), t)
            msg.position = true_m[k]
            msg.effort = rec.disturbance_torque_nm[k].tolist()
            w.write("/drive/true_state", canon.canonical(serialize(msg)), t)
            cmd = JointState(name=["x"], effort=[float(rec.command_v[k, 0])])
            cmd.header = msg.header
            w.write("/axis_x/command", canon.canonical(serialize(cmd)), t)


@pytest.mark.slow
def test_recording_round_trip_gives_the_engine_metrics(run, tmp_path):
    config, result = run
    path = tmp_path / "engine.mcap"
    _write(path, config, result)
    rec = read_recording(path)
    assert rec.ticks == result.ticks
    assert rec.program_info["motion_start_tick"] == result.motion_start_tick
    np.testing.assert_array_equal(rec.reference_mm, result.record.reference_mm)
    # The record holds the encoder after the engine's mm -> m -> mm; a second round trip moves some values
    # by an ulp (the plant publishes the unconverted value, which the record does not keep).
    np.testing.assert_allclose(
        rec.feedback_position_mm, result.record.feedback_position_mm, rtol=0, atol=1e-13
    )
    np.testing.assert_allclose(rec.true_position_mm, result.record.true_position_mm, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(rec.command_v[:, 0], result.record.command_v[:, 0])
    assert np.isnan(rec.command_v[:, 1]).all()

    metrics = recording_metrics(
        path, result.toolpath, result.delay_steps, record_before_ticks=_record_before(config)
    )
    # The ballbar figures are what RunSetup.evaluate adds for a circular program (tests/test_ballbar.py),
    # not metrics of the windows that recording_metrics computes.
    expected = {key: value for key, value in result.metrics.items() if key != "ballbar"}
    assert metrics.keys() == expected.keys()
    _assert_close(metrics, expected)


def _assert_close(a, b, where=""):
    if isinstance(b, dict):
        assert a.keys() == b.keys(), where
        for key in b:
            _assert_close(a[key], b[key], f"{where}/{key}")
    else:
        assert a == pytest.approx(b, abs=1e-9), where  # µm


def test_recording_metrics_needs_motion_ticks(tmp_path):
    path = tmp_path / "empty.mcap"
    with Ros2McapWriter(path) as w:
        w.add_topic("/drive/feedback", "sensor_msgs/msg/JointState")
    with pytest.raises(ValueError, match="motion ticks unknown"):
        recording_metrics(path, None, 0)


def test_a_stray_message_on_a_per_tick_topic_does_not_stand_in_for_the_real_one(tmp_path):
    """The recorder's file order is by tick; its sequence, the order of arrival. Strays of another
    publisher on /drive/feedback (far future, past, NaN, wrong names) are left out as the nodes leave
    them out: the analysis reads the plant's value of every tick."""
    from contour_monitor.log_order import LogOrder

    canon = CdrCanonicalizer(JointState)
    serialize = rclpy_serialization.serialize_message

    def feedback(k, position_m, names=("x", "y")):
        msg = JointState(name=list(names), position=[position_m] * len(names), velocity=[0.0] * len(names))
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * 1_000_000, 1_000_000_000)
        return canon.canonical(serialize(msg))

    real = {k: feedback(k, k * 1e-6) for k in range(100)}  # k µm
    arrivals = [real[k] for k in range(40)]
    arrivals += [feedback(90, 0.5)]  # stamped 50 ticks ahead: before its real message
    arrivals += [real[k] for k in range(40, 61)]
    arrivals += [feedback(10, 0.5), feedback(60, float("nan")), feedback(61, 0.5, ("x", "q"))]
    arrivals += [real[k] for k in range(61, 100)]
    path = tmp_path / "strays.mcap"
    with Ros2McapWriter(path, compression=None) as w:
        w.add_topic("/drive/feedback", "sensor_msgs/msg/JointState")
        log = LogOrder(w.write, 5_000_000, 1_000_000)
        for sequence, data in enumerate(arrivals):
            log.stamped(stamp_ns(data), 0, "/drive/feedback", data, sequence)
        log.flush()
    rec = read_recording(path, 0.001)
    assert rec.ticks == 100 and rec.axes == ("x", "y")
    expected_mm = np.arange(100) * 1e-3
    np.testing.assert_allclose(rec.feedback_position_mm[:, 0], expected_mm, rtol=0, atol=1e-12)
    np.testing.assert_allclose(rec.feedback_position_mm[:, 1], expected_mm, rtol=0, atol=1e-12)
