"""windows.py: the metric windows as tick ranges, and the statistics over them, against closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest

from contour_monitor.windows import REST_WINDOW_TICKS, MetricWindows, WindowedMetrics

START, END, DELAY, TICKS = 100, 339, 2, 400


def test_windows_are_the_documented_tick_ranges():
    w = MetricWindows(START, END, DELAY, TICKS, record_before_ticks=30, rest_window_ticks=50)
    assert w.contour == (100, 341)  # the motion, shifted by the delay
    assert w.tracking == (102, 341)  # r(k - d) - y(k) over the motion answered
    assert w.table2_first == 70  # 30 ticks of rest before the motion, to the last tick
    assert w.rest == {"before": range(50, 100), "after": range(350, 400)}
    # Table 2's window never starts before the delay (no aligned reference yet); no window without B.
    assert MetricWindows(20, 60, 3, 100, record_before_ticks=30).table2_first == 3
    assert MetricWindows(START, END, DELAY, TICKS).table2_first is None
    # Rest windows clipped at tick 0; none after the motion while the run's length is unknown.
    assert MetricWindows(20, 60, 0, None, rest_window_ticks=50).rest == {"before": range(0, 20)}
    assert REST_WINDOW_TICKS == 50  # README: the mean of the last 50 ms at Ts = 1 ms


@pytest.mark.parametrize(
    "kwargs",
    [{"delay_steps": -1}, {"rest_window_ticks": 0}, {"motion_start_tick": 10, "motion_end_tick": 9}],
)
def test_impossible_windows_are_refused(kwargs):
    args = {"motion_start_tick": 0, "motion_end_tick": 10, "delay_steps": 0, **kwargs}
    with pytest.raises(ValueError):
        MetricWindows(**args)


def _feed(metrics: WindowedMetrics, contour, tracking, reference, feedback, true) -> None:
    for k in range(len(contour)):
        metrics.update(k, contour[k], contour[k] / 2, tracking[k], reference[k], feedback[k], true[k])


def test_each_statistic_takes_exactly_its_ticks():
    # The error of tick k is k µm (in mm): a window [a, b] then has max b, count b - a + 1 and
    # RMS sqrt(mean of k²) over it, in closed form.
    k = np.arange(TICKS)
    e = k * 1e-3
    tracking = [None] * DELAY + [(v, -v) for v in e[DELAY:]]
    zero = [(0.0, 0.0)] * TICKS
    m = WindowedMetrics(("x", "y"), MetricWindows(START, END, DELAY, TICKS, record_before_ticks=30))
    _feed(m, list(e), tracking, zero, zero, zero)

    def rms_um(a: int, b: int) -> float:
        return math.sqrt(sum(j * j for j in range(a, b + 1)) / (b - a + 1))

    assert (m.contour.count, m.contour.max_abs * 1e3) == (END + DELAY - START + 1, pytest.approx(341.0))
    assert m.contour_true.max_abs * 1e3 == pytest.approx(341.0 / 2)
    assert (m.tracking["y"].count, m.tracking["y"].min * 1e3) == (END - START + 1, pytest.approx(-341.0))
    assert (m.table2_contour.count, m.table2_tracking["x"].count) == (TICKS - 70, TICKS - 70)
    report = m.report()
    assert report["contour_error_um"]["rms"] == pytest.approx(rms_um(100, 341), rel=1e-12)
    assert report["tracking_error_um"]["x"]["rms"] == pytest.approx(rms_um(102, 341), rel=1e-12)
    assert report["table2_error_um"]["contour_error_um"]["rms"] == pytest.approx(rms_um(70, 399), rel=1e-12)
    assert report["table2_error_um"]["contour_error_um"]["max"] == pytest.approx(399.0)


def test_rest_errors_are_means_over_complete_windows_only():
    # r - y = 0.001 k mm per axis x, and 2 µm on y: the mean over [a, b) is (a + b - 1) / 2 µm on x.
    ref = [(0.0, 0.0)] * TICKS
    fb = [(-k * 1e-3, -2e-3) for k in range(TICKS)]
    true = [(-k * 2e-3, 0.0) for k in range(TICKS)]
    m = WindowedMetrics(("x", "y"), MetricWindows(START, END, DELAY, TICKS, rest_window_ticks=50))
    for k in range(START):  # up to the last tick before the motion: the "before" window completes
        m.update(k, 0.0, 0.0, None, ref[k], fb[k], true[k])
        if k < START - 1:
            assert m.rest_um["rest_error_um"] == {}
    assert m.rest_um["rest_error_um"] == {"before": {"x": pytest.approx(74.5), "y": pytest.approx(2.0)}}
    assert m.rest_um["rest_error_true_um"]["before"] == {"x": pytest.approx(149.0), "y": 0.0}
    for k in range(START, TICKS):
        m.update(k, 0.0, 0.0, (0.0, 0.0), ref[k], fb[k], true[k])
    assert m.rest_um["rest_error_um"]["after"] == {"x": pytest.approx(374.5), "y": pytest.approx(2.0)}
    assert m.report()["rest_error_true_um"]["after"]["x"] == pytest.approx(749.0)


def test_an_empty_rest_window_reports_nan_and_no_table2_without_its_window():
    m = WindowedMetrics(("x",), MetricWindows(0, 5, 0, 10, rest_window_ticks=3))
    for k in range(10):
        m.update(k, 0.0, 0.0, (0.0,), (1.0,), (0.5,), (0.5,))
    report = m.report()
    assert math.isnan(report["rest_error_um"]["before"]["x"])  # the motion starts at tick 0
    assert report["rest_error_um"]["after"] == {"x": pytest.approx(500.0)}
    assert "table2_error_um" not in report


def test_without_windows_every_tick_counts_and_there_is_no_rest_or_table2():
    m = WindowedMetrics(("x", "y"))
    for k in range(7):
        m.update(k, 1e-3 * k, 0.0, None if k < 2 else (1e-3, 1e-3), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0))
    assert (m.contour.count, m.tracking["x"].count, m.table2_contour.count) == (7, 5, 0)
    assert m.rest_um == {"rest_error_um": {}, "rest_error_true_um": {}}
    assert set(m.report()) == {"contour_error_um", "tracking_error_um", "contour_error_true_um"}
