"""The virtual ballbar on synthetic recordings of known defects, each built here from its closed form.

Every recording is a circle of the paper's radius and feed travelled 1.25 times at constant angular rate
(a ballbar test's overrun: the data arc is the middle turn), with the actual position built from the
defect's closed form: a radius error, a scale error per axis, first-order lags of unequal time constants
(unequal bandwidths), a squareness error, reversal spikes of known heights. Each is read through an
encoder of the configuration's resolution (floor quantisation, as the plant's encoder counts), and the
ballbar must recover it within 5 % or one encoder count, whichever is larger (issue #10); without the
encoder, to within 0.5 %, which shows the estimators are exact for their model.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from cnc_core.config import load_config
from cnc_interpolator.gcode import parse_gcode
from cnc_interpolator.toolpath import paper_circle, paper_diamond
from contour_monitor.ballbar import (
    BallbarCircle,
    BallbarTrace,
    analyse_trace,
    ballbar_report,
    ballbar_trace,
    bidirectional_report,
    circle_of_toolpath,
    least_squares_circle,
)

R_MM = 35.0  # Section 5's circle
FEED_MM_S = 170.0  # Section 5's feed
OMEGA = FEED_MM_S / R_MM  # rad/s
TS = 1e-3
CENTER = (0.0, 0.0)

_axis = load_config().axis("x")
#: One encoder count (mm): the screw pitch over the counts per revolution of the configuration.
COUNT_MM = _axis["screw_pitch_mm"] / _axis["encoder_counts_per_rev"]
COUNT_UM = COUNT_MM * 1e3


def _reference(ccw: bool) -> tuple[np.ndarray, np.ndarray]:
    """Commanded angle (rad) and position (mm), from the bottom of the circle, 1.25 turns."""
    t = np.arange(0.0, 1.25 * 2.0 * math.pi / OMEGA, TS)
    angle = -math.pi / 2.0 + (1.0 if ccw else -1.0) * OMEGA * t
    return angle, np.column_stack([R_MM * np.cos(angle), R_MM * np.sin(angle)])


def _encoder(actual_mm: np.ndarray) -> np.ndarray:
    return np.floor(actual_mm / COUNT_MM) * COUNT_MM


def _measure(reference, actual, ccw: bool, encoder: bool):
    circle = BallbarCircle(CENTER, R_MM, ccw)
    trace = ballbar_trace(reference, _encoder(actual) if encoder else actual, circle, TS)
    return trace, analyse_trace(trace)


def _tolerance_um(expected_um: float, encoder: bool) -> float:
    """Issue #10's tolerance with the encoder; 0.5 % of the value (or 1 nm) without it."""
    if encoder:
        return max(0.05 * abs(expected_um), COUNT_UM)
    return max(0.005 * abs(expected_um), 1e-3)


BOTH = pytest.mark.parametrize("encoder", [True, False], ids=["encoder", "exact"])
DIRECTIONS = pytest.mark.parametrize("ccw", [True, False], ids=["ccw", "cw"])


@BOTH
@DIRECTIONS
def test_a_circle_of_known_radius_error(encoder, ccw):
    error_mm = 0.020
    angle, ref = _reference(ccw)
    actual = (R_MM + error_mm) * np.column_stack([np.cos(angle), np.sin(angle)])
    _trace, res = _measure(ref, actual, ccw, encoder)
    tol = _tolerance_um(20.0, encoder)
    assert res.lsc_radius_error_um == pytest.approx(20.0, abs=tol)
    # A perfect circle, only larger: F is the radius error everywhere and G is nil. F and G are extremes
    # over every sample, so an encoder's count on each axis, up to q·√2 radially, shows in them whole.
    f_tol = COUNT_UM * math.sqrt(2.0) if encoder else tol
    assert res.radial_deviation_max_um == pytest.approx(20.0, abs=f_tol)
    assert res.radial_deviation_min_um == pytest.approx(20.0, abs=f_tol)
    assert res.circular_deviation_um <= (COUNT_UM * math.sqrt(2.0) if encoder else 1e-6)
    assert res.direction == ("ccw" if ccw else "cw")
    assert res.arc_deg == pytest.approx(360.0, abs=0.5)
    assert res.feed_mm_s == pytest.approx(FEED_MM_S, rel=1e-9)


@BOTH
@DIRECTIONS
def test_a_scale_error(encoder, ccw):
    # The x axis travels 400 ppm farther than commanded, y 150 ppm less (a ball screw's pitch error).
    s_x, s_y = 400e-6, -150e-6
    angle, ref = _reference(ccw)
    actual = np.column_stack([(1 + s_x) * R_MM * np.cos(angle), (1 + s_y) * R_MM * np.sin(angle)])
    _trace, res = _measure(ref, actual, ccw, encoder)
    # r = R (1 + s_x cos²θ + s_y sin²θ): mean R (s_x + s_y) / 2, and (s_x - s_y) R / 2 along cos 2θ.
    mismatch_um = (s_x - s_y) * R_MM * 1e3  # the difference of the two axes' travel over the radius
    assert res.scale_mismatch_ppm * 1e-6 * R_MM * 1e3 == pytest.approx(
        mismatch_um, abs=_tolerance_um(mismatch_um, encoder)
    )
    radius_um = 0.5 * (s_x + s_y) * R_MM * 1e3
    assert res.lsc_radius_error_um == pytest.approx(radius_um, abs=_tolerance_um(radius_um, encoder))
    assert abs(res.servo_mismatch_ms) < 0.01  # a scale error is no lag
    # The ellipse's axes lie along x and y: out-of-roundness is the mismatch, its major axis at 0°.
    assert res.out_of_roundness_um == pytest.approx(mismatch_um, abs=_tolerance_um(mismatch_um, encoder))
    assert min(res.out_of_roundness_angle_deg, 180.0 - res.out_of_roundness_angle_deg) < 1.0


def _lagged(ccw: bool, time_constants_s: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    """Each axis through a first-order lag 1/(T s + 1): in steady state on the circle its gain is
    1/sqrt(1 + (ωT)²) and its phase lag atan(ωT)."""
    angle, ref = _reference(ccw)
    sign = 1.0 if ccw else -1.0
    (tx, ty) = time_constants_s
    gx, gy = 1 / math.hypot(1, OMEGA * tx), 1 / math.hypot(1, OMEGA * ty)
    px, py = math.atan(OMEGA * tx), math.atan(OMEGA * ty)
    # The command at time t was sent at angle(t); the axis shows it sign·p later in angle.
    actual = np.column_stack([gx * R_MM * np.cos(angle - sign * px), gy * R_MM * np.sin(angle - sign * py)])
    return ref, actual


#: x at 20 Hz and y at 30 Hz of bandwidth: T = 1 / (2π f).
LAGS_S = (1 / (2 * math.pi * 20.0), 1 / (2 * math.pi * 30.0))
#: The lag of each axis in time is its phase lag over ω: the mismatch is their difference.
MISMATCH_MS = (math.atan(OMEGA * LAGS_S[0]) - math.atan(OMEGA * LAGS_S[1])) / OMEGA * 1e3
#: One count of the sin 2θ amplitude (R/2)·ω·Δτ, expressed as a time: issue #10's "one encoder count".
COUNT_MS = 2 * COUNT_MM / (R_MM * OMEGA) * 1e3


@BOTH
@DIRECTIONS
def test_servo_mismatch_from_unequal_first_order_lags(encoder, ccw):
    ref, actual = _lagged(ccw, LAGS_S)
    _trace, res = _measure(ref, actual, ccw, encoder)
    tol = max(0.05 * MISMATCH_MS, COUNT_MS) if encoder else 0.005 * MISMATCH_MS
    assert res.servo_mismatch_ms == pytest.approx(MISMATCH_MS, abs=tol)
    # The tilted ellipse's major axis lies at 45° (x lags: it overshoots where x and y grow together)
    # counter-clockwise and at 135° clockwise.
    assert res.out_of_roundness_angle_deg == pytest.approx(45.0 if ccw else 135.0, abs=2.0)


def _ellipse_radius(ccw: bool, time_constants_s, angle_rad: np.ndarray) -> np.ndarray:
    """Radius of the lagged path at each angle, from its matrix form: (x, y) = M (cos φ, sin φ) is an
    ellipse, whose radius along the unit vector e is 1 / |M⁻¹ e|."""
    sign = 1.0 if ccw else -1.0
    tx, ty = time_constants_s
    gx, gy = 1 / math.hypot(1, OMEGA * tx), 1 / math.hypot(1, OMEGA * ty)
    px, py = sign * math.atan(OMEGA * tx), sign * math.atan(OMEGA * ty)
    m = R_MM * np.array([[gx * math.cos(px), gx * math.sin(px)], [-gy * math.sin(py), gy * math.cos(py)]])
    e = np.vstack([np.cos(angle_rad), np.sin(angle_rad)])
    return 1.0 / np.linalg.norm(np.linalg.solve(m, e), axis=0)


@BOTH
def test_both_directions_separate_servo_mismatch_from_squareness_and_give_the_hysteresis(encoder):
    traces = {}
    for ccw in (True, False):
        ref, actual = _lagged(ccw, LAGS_S)
        traces[ccw], _res = _measure(ref, actual, ccw, encoder)
    bi = bidirectional_report(traces[True], traces[False])
    tol_ms = max(0.05 * MISMATCH_MS, COUNT_MS) if encoder else 0.005 * MISMATCH_MS
    assert bi["servo_mismatch_ms"] == pytest.approx(MISMATCH_MS, abs=tol_ms)
    assert abs(bi["squareness_urad"]) < (COUNT_MM / R_MM * 1e6 if encoder else 0.1)
    grid = np.radians(np.arange(0.0, 360.0, 0.01))
    hysteresis_um = 1e3 * np.max(
        np.abs(_ellipse_radius(True, LAGS_S, grid) - _ellipse_radius(False, LAGS_S, grid))
    )
    assert bi["circular_hysteresis_um"] == pytest.approx(
        hysteresis_um, abs=_tolerance_um(hysteresis_um, encoder)
    )
    # G(b) of two ellipses about their common centre: the largest radius of either less the smallest.
    radii = np.concatenate([_ellipse_radius(c, LAGS_S, grid) for c in (True, False)])
    g_um = 1e3 * (radii.max() - radii.min())
    assert bi["circular_deviation_um"] == pytest.approx(g_um, abs=_tolerance_um(g_um, encoder))


@BOTH
def test_squareness_shows_in_both_directions_alike(encoder):
    alpha = 80e-6  # rad: the y axis leans towards +x, x' = x + α y
    traces = {}
    for ccw in (True, False):
        angle, ref = _reference(ccw)
        actual = np.column_stack([R_MM * (np.cos(angle) + alpha * np.sin(angle)), R_MM * np.sin(angle)])
        traces[ccw], _res = _measure(ref, actual, ccw, encoder)
    bi = bidirectional_report(traces[True], traces[False])
    # r = R (1 + α sin θ cos θ) = R + (α R / 2) sin 2θ; one count of that amplitude is 2 q / R in α.
    tol = max(0.05 * alpha, 2 * COUNT_MM / R_MM) if encoder else 0.005 * alpha
    assert bi["squareness_urad"] * 1e-6 == pytest.approx(alpha, abs=tol)
    assert abs(bi["servo_mismatch_ms"]) < (COUNT_MS if encoder else 1e-4)


def _spike_shape(past_rad: np.ndarray, width_rad: float) -> np.ndarray:
    """A reversal spike of height 1 at ``width_rad`` past the reversal: u e^(1 - u), u = past / width,
    nil before the reversal (the axis sticks when it reverses, then catches up)."""
    u = np.clip(past_rad / width_rad, 0.0, None)
    return u * np.exp(1.0 - u)


#: Spike heights (µm) at the reversal of x at 0°, y at 90°, x at 180°, y at 270°.
SPIKES_UM = {"x_0deg": 6.0, "y_90deg": 12.0, "x_180deg": 9.0, "y_270deg": 4.0}


@BOTH
@DIRECTIONS
def test_reversal_spikes_of_known_height(encoder, ccw):
    sign = 1.0 if ccw else -1.0
    angle, ref = _reference(ccw)
    radius = np.full(len(angle), R_MM + 0.015)  # spikes on a larger circle with a scale mismatch
    for height_um, reversal_deg in zip(SPIKES_UM.values(), (0.0, 90.0, 180.0, 270.0), strict=True):
        past = np.mod(sign * (angle - math.radians(reversal_deg)) + math.pi, 2 * math.pi) - math.pi
        radius += height_um * 1e-3 * _spike_shape(past, math.radians(2.0))
    actual = radius[:, None] * np.column_stack([(1 + 100e-6) * np.cos(angle), np.sin(angle)])
    _trace, res = _measure(ref, actual, ccw, encoder)
    for key, height_um in SPIKES_UM.items():
        got = res.reversal_spikes_um[key]
        assert got == pytest.approx(height_um, abs=_tolerance_um(height_um, encoder)), key
    assert res.scale_mismatch_ppm == pytest.approx(100.0, abs=(COUNT_MM / R_MM * 1e6 if encoder else 1.0))


def test_no_spike_where_the_data_arc_misses_the_reversal():
    # The reference starts at the bottom and stops there after one turn: its acceleration and
    # deceleration are left out of the data arc, so the reversal of y at 270° is not measured.
    t = np.arange(0.0, 2.0 * math.pi / OMEGA, TS)
    ramp = np.clip(t / 0.1, 0.0, 1.0) * np.clip((t[-1] - t) / 0.1, 0.0, 1.0)  # speed 0 -> feed -> 0
    angle = -math.pi / 2 + np.cumsum(ramp) * OMEGA * TS
    ref = R_MM * np.column_stack([np.cos(angle), np.sin(angle)])
    res = analyse_trace(ballbar_trace(ref, ref, BallbarCircle(CENTER, R_MM, True), TS))
    assert res.reversal_spikes_um["y_270deg"] is None
    assert all(
        res.reversal_spikes_um[k] == pytest.approx(0.0, abs=1e-6) for k in ("x_0deg", "y_90deg", "x_180deg")
    )
    assert res.arc_deg < 360.0 - 10.0


def test_least_squares_circle_of_noisy_points():
    rng = np.random.default_rng(3)
    angle = rng.uniform(0.0, 2 * math.pi, 500)
    center, radius = np.array([12.0, -7.0]), 35.0
    points = center + radius * np.column_stack([np.cos(angle), np.sin(angle)])
    fit_center, fit_radius = least_squares_circle(points)
    assert np.allclose(fit_center, center, atol=1e-9) and fit_radius == pytest.approx(radius, abs=1e-9)
    # Radial noise of 1 µm: the fit's centre and radius move by about 1 µm / sqrt(n) each.
    noisy = center + (radius + rng.normal(0.0, 1e-3, 500))[:, None] * np.column_stack(
        [np.cos(angle), np.sin(angle)]
    )
    fit_center, fit_radius = least_squares_circle(noisy)
    assert np.all(np.abs(fit_center - center) < 2e-4) and abs(fit_radius - radius) < 2e-4


def test_least_squares_circle_equals_scipys_geometric_fit_far_from_the_origin():
    """A short noisy arc of a small circle far from the origin (Kåsa's basis is then ill-conditioned
    unless the points are centred first), against scipy's own solver of the geometric problem."""
    from scipy.optimize import least_squares

    rng = np.random.default_rng(11)
    angle = rng.uniform(0.2, 1.4, 400)
    center, radius = np.array([850.0, -420.0]), 4.0
    points = center + (radius + rng.normal(0.0, 2e-3, 400))[:, None] * np.column_stack(
        [np.cos(angle), np.sin(angle)]
    )
    fit_center, fit_radius = least_squares_circle(points)
    # First-order optimality, which no solver's tolerance blurs: the gradient of the sum of squares.
    d = points - fit_center
    dist = np.hypot(d[:, 0], d[:, 1])
    jacobian = np.column_stack([-d[:, 0] / dist, -d[:, 1] / dist, -np.ones_like(dist)])
    assert np.max(np.abs(jacobian.T @ (dist - fit_radius))) < 1e-10
    reference = least_squares(
        lambda q: np.hypot(points[:, 0] - q[0], points[:, 1] - q[1]) - q[2],
        [*points.mean(axis=0), 1.0],
        xtol=1e-15,
        ftol=1e-15,
        gtol=1e-15,
    ).x
    # scipy stops with a gradient of about 1e-9 on this problem: agreement to its convergence.
    assert np.max(np.abs(fit_center - reference[:2])) < 1e-7 and abs(fit_radius - reference[2]) < 1e-7


def test_which_toolpaths_are_circles():
    assert circle_of_toolpath(paper_circle()) == BallbarCircle((0.0, 0.0), 35.0, True)
    assert circle_of_toolpath(paper_diamond()) is None
    half = parse_gcode("G21 G90 F600\nG2 X0 Y20 I0 J10\n")  # half a circle clockwise
    assert circle_of_toolpath(half.toolpath) is None
    # A lead-in quarter, the circle, a lead-out quarter: one circle, clockwise.
    program = parse_gcode("G21 G90 F600\nG2 X-10 Y10 I0 J10\nG2 X-10 Y10 I10 J0\nG2 X0 Y20 I10 J0\n").toolpath
    circle = circle_of_toolpath(program)
    assert circle.radius_mm == pytest.approx(10.0) and not circle.ccw
    assert circle.center_mm == pytest.approx((0.0, 10.0), abs=1e-12)


def test_ballbar_report_is_none_for_a_polyline_and_names_what_it_measured():
    angle, ref = _reference(True)
    assert ballbar_report(ref, ref, paper_diamond(), TS) is None
    report = ballbar_report(ref, ref, paper_circle(), TS, measured="encoder")
    assert report["measured"] == "encoder" and report["radius_mm"] == 35.0
    assert report["circular_deviation_um"] == pytest.approx(0.0, abs=1e-6)
    # Missing ticks of a recording (NaN) are left out, not propagated.
    holes = ref.copy()
    holes[500:550] = np.nan
    assert ballbar_report(ref, holes, paper_circle(), TS)["samples"] == report["samples"] - 50


def test_a_reference_that_never_moves_is_refused():
    still = np.zeros((100, 2))
    with pytest.raises(ValueError, match="never moves"):
        ballbar_trace(still, still, BallbarCircle(CENTER, R_MM, True), TS)
    # In a run's report: the reason, not a traceback.
    report = ballbar_report(still, still, paper_circle(), TS)
    assert "never moves" in report["unavailable"] and "circular_deviation_um" not in report
    # A recording that lost the reference of every tick but a few.
    angle, ref = _reference(True)
    sparse = np.full_like(ref, np.nan)
    sparse[::400] = ref[::400]
    assert "no two consecutive ticks" in ballbar_report(sparse, ref, paper_circle(), TS)["unavailable"]
    sparse[1::400] = ref[1::400]
    assert "ticks of the data arc hold" in ballbar_report(sparse, ref, paper_circle(), TS)["unavailable"]


def test_hysteresis_is_none_when_the_two_arcs_share_no_angle():
    angle, ref = _reference(True)
    trace = ballbar_trace(ref, ref, BallbarCircle(CENTER, R_MM, True), TS)
    half = np.cos(trace.angle_rad) > 0.0
    right = BallbarTrace(
        trace.circle,
        trace.points_mm[half],
        trace.angle_rad[half],
        trace.deviation_mm[half],
        trace.angular_velocity_rad_s,
    )
    left = BallbarTrace(
        trace.circle,
        trace.points_mm[~half],
        trace.angle_rad[~half],
        trace.deviation_mm[~half],
        -trace.angular_velocity_rad_s,
    )
    assert bidirectional_report(right, left)["circular_hysteresis_um"] is None


def test_the_least_squares_solver_is_lstsqs_on_well_and_ill_conditioned_systems():
    """The normal equations where they are well conditioned; a rank-deficient system (a trace of an axis
    that did not move) solved as np.linalg.lstsq does, not refused."""
    from contour_monitor.ballbar import _least_squares

    rng = np.random.default_rng(5)
    angle = rng.uniform(0.0, 2 * math.pi, 300)
    harmonics = np.column_stack([np.ones_like(angle), np.cos(angle), np.sin(angle), np.cos(2 * angle)])
    b = rng.normal(size=300)
    reference = np.linalg.lstsq(harmonics, b, rcond=None)[0]
    np.testing.assert_allclose(_least_squares(harmonics, b), reference, rtol=0, atol=1e-13)
    degenerate = np.column_stack([np.ones(300), np.ones(300), rng.normal(size=300)])  # rank 2
    np.testing.assert_allclose(
        _least_squares(degenerate, b), np.linalg.lstsq(degenerate, b, rcond=None)[0], rtol=0, atol=1e-13
    )
