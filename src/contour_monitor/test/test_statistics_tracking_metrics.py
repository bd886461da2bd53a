"""Running statistics, delay-aligned tracking error and the report dict."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cnc_interpolator.toolpath import paper_circle
from contour_monitor.contour import ContourErrorEstimator
from contour_monitor.metrics import error_report, max_rms_um
from contour_monitor.statistics import RunningStatistics
from contour_monitor.tracking import TrackingErrorEstimator, contour_error_of_run, tracking_error_of_run


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_running_statistics_against_numpy(seed):
    rng = np.random.default_rng(seed)
    x = rng.normal(0.3, 2.0, size=5000)
    s = RunningStatistics()
    for v in x:
        s.update(v)
    assert s.count == len(x)
    assert s.max_abs == np.max(np.abs(x))
    assert s.max == np.max(x)
    assert s.min == np.min(x)
    assert s.mean == pytest.approx(np.mean(x), rel=1e-12)
    assert s.rms == pytest.approx(np.sqrt(np.mean(x**2)), rel=1e-12)
    assert s.std == pytest.approx(np.std(x), rel=1e-12)


def test_running_statistics_stable_for_large_offset():
    x = 1e6 + np.random.default_rng(3).normal(0.0, 1e-3, 10000)
    s = RunningStatistics()
    s.extend(x)
    assert s.std == pytest.approx(np.std(x), rel=1e-6)
    assert s.rms == pytest.approx(np.sqrt(np.mean(x**2)), rel=1e-12)


def test_running_statistics_edge_cases():
    s = RunningStatistics()
    assert s.count == 0 and math.isnan(s.rms) and math.isnan(s.max_abs) and math.isnan(s.mean)
    s.update(-2.5)
    assert (s.max_abs, s.max, s.min, s.mean, s.rms) == (2.5, -2.5, -2.5, -2.5, 2.5)
    for _ in range(9):
        s.update(-2.5)
    assert s.rms == 2.5 and s.std == 0.0
    with pytest.raises(ValueError):
        s.update(float("nan"))
    s.reset()
    assert s.count == 0


@pytest.mark.parametrize("delay", [0, 1, 4])
def test_tracking_delay_alignment(delay):
    n = 300
    k = np.arange(n)
    ref = np.column_stack((np.sin(0.05 * k), 2.0 * np.cos(0.03 * k)))
    offset = np.array([0.004, -0.002])
    # The actual position at tick k follows the reference of tick k - d, short by a known offset.
    act = np.full_like(ref, np.nan)
    act[delay:] = ref[: n - delay] - offset
    act[:delay] = 0.0
    est = TrackingErrorEstimator(("x", "y"), delay_steps=delay)
    out = [est.update(ref[i], act[i]) for i in range(n)]
    assert all(o is None for o in out[:delay])
    np.testing.assert_allclose(np.array(out[delay:]), np.tile(offset, (n - delay, 1)), atol=1e-15)
    batch = tracking_error_of_run(ref, act, delay)
    assert np.all(np.isnan(batch[:delay]))
    np.testing.assert_allclose(batch[delay:], np.array(out[delay:]), atol=0.0)


def test_tracking_rejects_bad_arguments():
    with pytest.raises(ValueError):
        TrackingErrorEstimator(delay_steps=-1)
    with pytest.raises(ValueError):
        TrackingErrorEstimator(("x", "y")).update((1.0,), (1.0, 2.0))


def test_report_shape_in_micrometres():
    tp = paper_circle()
    estimator = ContourErrorEstimator(tp)
    tracking_estimator = TrackingErrorEstimator(("x", "y"), delay_steps=0)
    contour = RunningStatistics()
    tracking = {"x": RunningStatistics(), "y": RunningStatistics()}
    for a in np.linspace(0.0, 2.0 * math.pi, 100):
        p = (35.03 * math.cos(a), 35.03 * math.sin(a))
        contour.update(estimator.update(p))
        for stats, e in zip(
            tracking.values(), tracking_estimator.update((p[0] + 0.005, p[1] - 0.001), p), strict=True
        ):
            stats.update(e)
    rep = error_report(contour, tracking)
    assert set(rep) == {"contour_error_um", "tracking_error_um"}
    assert rep["contour_error_um"]["max"] == pytest.approx(30.0, abs=1e-6)
    assert rep["contour_error_um"]["rms"] == pytest.approx(30.0, abs=1e-6)
    assert list(rep["tracking_error_um"]) == ["x", "y"]
    assert rep["tracking_error_um"]["x"] == pytest.approx({"max": 5.0, "rms": 5.0}, abs=1e-9)
    assert rep["tracking_error_um"]["y"] == pytest.approx({"max": 1.0, "rms": 1.0}, abs=1e-9)
    assert error_report(contour) == {"contour_error_um": rep["contour_error_um"]}
    empty = max_rms_um(RunningStatistics())
    assert math.isnan(empty["max"]) and math.isnan(empty["rms"])


def test_contour_error_of_run_reexport_and_shape_check():
    tp = paper_circle()
    pts = np.array([[0.0, -35.1], [35.1, 0.0]])
    np.testing.assert_allclose(contour_error_of_run(tp, pts), [0.1, 0.1], atol=1e-12)
    with pytest.raises(ValueError):
        contour_error_of_run(tp, np.zeros(3))
