"""The virtual ballbar: ISO 230-4's circular-test figures and the ballbar diagnostics of a circular run.

A telescoping ballbar between a pivot at the programmed centre and the tool measures one number per
sample, the distance from the centre; everything here follows from that distance and the angle at which
it was taken, as ballbar software works. The run's arrays (reference and actual XY positions in mm, one
row per tick) come from the in-process engine or a recording; the reference only selects the data arc
(the part of the circle travelled at the programmed feed) and gives the direction and the angular rate.

ISO 230-4 (circular tests for numerically controlled machine tools):

* **radial deviation F** (max, min): the actual path's distance from the commanded centre minus the
  commanded radius, positive outside; the nominal circle's centre is the ballbar's pivot.
* **circular deviation G**: the radial width of the thinnest ring, centred on the least-squares circle
  (LSC) of the actual path, that holds the whole path (largest minus smallest distance from the LSC
  centre). Bidirectional, **G(b)**: the same for the clockwise and counter-clockwise paths together,
  about the LSC of both.
* **circular hysteresis H**: the largest radial difference, at one angle, between the clockwise and the
  counter-clockwise paths (both about the LSC centre of the two together).

Ballbar diagnostics (as ballbar software reports them; their model, one harmonic series, is ours): the
radial deviation about the commanded centre, outside the reversal windows, is fitted as
``c0 + a1 cos θ + b1 sin θ + a2 cos 2θ + b2 sin 2θ``.

* **scale mismatch** (ppm): an axis that travels ``(1 + s_x)`` times the command makes
  ``a2 = R (s_x - s_y) / 2``; reported as ``s_x - s_y`` (positive: x travels farther than y).
* **servo mismatch** (ms): axes that lag the command by ``τ_x`` and ``τ_y`` make
  ``b2 = (R / 2) sin(ω (τ_x - τ_y))`` with ω the signed angular rate (positive counter-clockwise), so
  the tilted ellipse turns over with the direction; reported as ``τ_x - τ_y`` (positive: x lags y). A
  squareness error ``α`` (rad) makes ``b2 = α R / 2`` in both directions: one direction cannot tell the
  two apart (the per-direction figure assumes no squareness), both directions separate them.
* **out-of-roundness** (µm): the ellipse of the second harmonic, major minus minor semi-axis
  ``2 sqrt(a2² + b2²)``, and the angle of its major axis.
* **reversal spikes** (µm): where an axis reverses (x at 0° and 180°, y at 90° and 270°) friction holds
  it for a moment and the path bulges; the spike is the signed extremum of the radial deviation minus the
  fitted series within ``spike_window_deg`` after the reversal, in the direction of travel.

Nothing here imports rclpy or matplotlib.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from cnc_interpolator.toolpath import Arc, Toolpath

__all__ = [
    "REVERSALS",
    "BallbarCircle",
    "BallbarResult",
    "BallbarTrace",
    "analyse_trace",
    "ballbar_report",
    "ballbar_trace",
    "bidirectional_report",
    "circle_of_toolpath",
    "least_squares_circle",
]

#: The axis reversal points of a circle about its centre: (angle in degrees, the axis that reverses).
REVERSALS = ((0.0, "x"), (90.0, "y"), (180.0, "x"), (270.0, "y"))

#: The reference counts as at the programmed feed above this fraction of its highest speed: the data arc
#: leaves out the acceleration from rest and the deceleration to rest, as a ballbar test's overrun does.
FEED_FRACTION = 0.95
#: Width of a reversal spike's window after the reversal, in the direction of travel (degrees).
SPIKE_WINDOW_DEG = 15.0
#: The fitted series also leaves out this much before each reversal (degrees): a servo that lags starts
#: its reversal a little before the commanded point.
SPIKE_LEAD_DEG = 3.0
#: Harmonics of the series fitted under the spikes. The diagnostics read the first two; the third and
#: fourth take up what an ellipse's radius holds beyond its second harmonic (``sqrt`` of one), so that a
#: strong servo mismatch does not show as spikes.
HARMONICS = 4
#: A spike window needs this many samples to be measured (a partial arc may not reach a reversal).
MIN_SPIKE_SAMPLES = 5


@dataclass(frozen=True)
class BallbarCircle:
    """The commanded circle: centre (mm), radius (mm) and direction (True: counter-clockwise, G3)."""

    center_mm: tuple[float, float]
    radius_mm: float
    ccw: bool


def circle_of_toolpath(toolpath: Toolpath) -> BallbarCircle | None:
    """The circle a toolpath runs around, or None unless it is arcs of one circle, in one direction,
    sweeping at least one full turn (the paper's circle, or a ballbar program with overrun arcs)."""
    arcs = toolpath.segments
    if not all(isinstance(s, Arc) for s in arcs):
        return None
    first = arcs[0]
    tol = 1e-6 * max(1.0, first.radius)
    for a in arcs:
        if a.ccw != first.ccw or abs(a.radius - first.radius) > tol:
            return None
        if math.hypot(a.center[0] - first.center[0], a.center[1] - first.center[1]) > tol:
            return None
    if abs(sum(a.sweep for a in arcs)) < 2.0 * math.pi - 1e-9:
        return None
    return BallbarCircle((float(first.center[0]), float(first.center[1])), float(first.radius), first.ccw)


#: The largest condition number of the normal equations :func:`_least_squares` solves as they are
#: (a relative error of at most about 1e-10 in the solution); beyond it, LAPACK's SVD solver.
_NORMAL_EQUATIONS_MAX_CONDITION = 1e6


def _least_squares(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """x minimising |a x - b|: through the normal equations when they are well conditioned, else as
    ``np.linalg.lstsq`` (the minimum-norm solution of a rank-deficient system).

    The systems solved here have a few columns (harmonics over a whole turn, the circle's Jacobian,
    Kåsa's basis about the points' mean), well conditioned on any real trace: there the normal
    equations are as accurate as LAPACK's SVD solver at a tenth of its cost (``np.linalg.lstsq`` took
    0.3 ms a call, a twentieth of a compiled circle run each). A degenerate trace (an axis that did not
    move: a tripped run, a 1 mA amplifier) makes them singular, and goes to lstsq as before.
    """
    normal = a.T @ a
    with np.errstate(divide="ignore", invalid="ignore"):
        condition = np.linalg.cond(normal)
    if condition < _NORMAL_EQUATIONS_MAX_CONDITION:
        return np.linalg.solve(normal, a.T @ b)
    return np.linalg.lstsq(a, b, rcond=None)[0]


def least_squares_circle(points_mm: np.ndarray, iterations: int = 20) -> tuple[np.ndarray, float]:
    """The least-squares circle of points (n × 2, mm): the centre and radius minimising the sum of the
    squared radial deviations. Kåsa's algebraic fit starts Gauss-Newton on the geometric distances."""
    p = np.asarray(points_mm, dtype=float)
    # Kåsa about the mean (so that its columns stay well conditioned far from the origin):
    # u² + v² = 2 cu u + 2 cv v + k is linear in (cu, cv, k).
    mean = p.mean(axis=0)
    u, v = p[:, 0] - mean[0], p[:, 1] - mean[1]
    basis = np.column_stack([2.0 * u, 2.0 * v, np.ones_like(u)])
    cu, cv, k = _least_squares(basis, u * u + v * v)
    center = mean + np.array([cu, cv])
    radius = math.sqrt(k + cu * cu + cv * cv)
    for _ in range(iterations):
        d = p - center
        dist = np.hypot(d[:, 0], d[:, 1])
        residual = dist - radius
        # d residual / d (cx, cy, R) = (-dx/dist, -dy/dist, -1)
        jac = np.column_stack([-d[:, 0] / dist, -d[:, 1] / dist, -np.ones_like(dist)])
        step = _least_squares(jac, -residual)
        center = center + step[:2]
        radius += step[2]
        if np.max(np.abs(step)) < 1e-13 * max(1.0, radius):
            break
    return center, float(radius)


@dataclass(frozen=True)
class BallbarTrace:
    """What the ballbar saw on the data arc of one run, in the order of travel.

    ``angle_rad`` is the angle of each actual point about the commanded centre, in [0, 2π);
    ``deviation_mm`` its distance from the centre minus the commanded radius (positive outside);
    ``angular_velocity_rad_s`` the reference's mean angular rate over the arc, signed (positive
    counter-clockwise).
    """

    circle: BallbarCircle
    points_mm: np.ndarray
    angle_rad: np.ndarray
    deviation_mm: np.ndarray
    angular_velocity_rad_s: float

    # The fit and the spikes both need these; computed once (a sample's basis row is the same whether
    # the whole trace's cosines are taken or a subset's).
    @cached_property
    def harmonic_basis(self) -> np.ndarray:
        """:func:`_harmonic_basis` of :attr:`angle_rad`."""
        return _harmonic_basis(self.angle_rad)

    @cached_property
    def past_reversals_rad(self) -> tuple[np.ndarray, ...]:
        """:func:`_past_reversal_rad` of each of :data:`REVERSALS`, in their order."""
        return tuple(_past_reversal_rad(self, reversal_deg) for reversal_deg, _axis in REVERSALS)


def _data_ticks(reference_xy: np.ndarray, circle: BallbarCircle, sample_period_s: float) -> np.ndarray:
    """Ticks of the data arc: the reference at the programmed feed, at most one turn (the middle one)."""
    ref = np.asarray(reference_xy, dtype=float)
    speed = np.full(len(ref), np.nan)
    speed[1:] = np.hypot(*np.diff(ref, axis=0).T) / sample_period_s
    if not np.any(np.isfinite(speed)):
        raise ValueError("the reference has no two consecutive ticks: its speed is unknown")
    top = np.nanmax(speed)
    if not top > 0.0:
        raise ValueError("the reference never moves: no circle to measure")
    at_feed = np.flatnonzero(np.nan_to_num(speed) >= FEED_FRACTION * top)
    ticks = np.arange(at_feed[0], at_feed[-1] + 1)
    phi = np.unwrap(np.arctan2(ref[ticks, 1] - circle.center_mm[1], ref[ticks, 0] - circle.center_mm[0]))
    travelled = np.abs(phi - phi[0])
    surplus = travelled[-1] - 2.0 * math.pi
    if surplus > 0.0:
        keep = (travelled >= surplus / 2.0) & (travelled < surplus / 2.0 + 2.0 * math.pi)
        ticks = ticks[keep]
    return ticks


def ballbar_trace(
    reference_xy: np.ndarray, actual_xy: np.ndarray, circle: BallbarCircle, sample_period_s: float
) -> BallbarTrace:
    """The ballbar's view of a run: ``reference_xy`` and ``actual_xy`` are ticks × 2 arrays (mm), NaN
    where a tick has no sample; raises ``ValueError`` when the data arc has no usable sample."""
    ref = np.asarray(reference_xy, dtype=float)
    act = np.asarray(actual_xy, dtype=float)
    if ref.shape != act.shape or ref.ndim != 2 or ref.shape[1] != 2:
        raise ValueError(f"reference {ref.shape} and actual {act.shape} must both be ticks × 2")
    ticks = _data_ticks(ref, circle, sample_period_s)
    ticks = ticks[np.all(np.isfinite(act[ticks]), axis=1) & np.all(np.isfinite(ref[ticks]), axis=1)]
    if len(ticks) < 10:
        raise ValueError(f"only {len(ticks)} ticks of the data arc hold both positions")
    c = np.asarray(circle.center_mm)
    d = act[ticks] - c
    phi = np.unwrap(np.arctan2(ref[ticks, 1] - c[1], ref[ticks, 0] - c[0]))
    omega = (phi[-1] - phi[0]) / ((ticks[-1] - ticks[0]) * sample_period_s)
    return BallbarTrace(
        circle=circle,
        points_mm=act[ticks],
        angle_rad=np.mod(np.arctan2(d[:, 1], d[:, 0]), 2.0 * math.pi),
        deviation_mm=np.hypot(d[:, 0], d[:, 1]) - circle.radius_mm,
        angular_velocity_rad_s=float(omega),
    )


def _past_reversal_rad(trace: BallbarTrace, reversal_deg: float) -> np.ndarray:
    """Angle travelled past a reversal point (rad, in [-π, π)), positive after it as the path travels."""
    sign = 1.0 if trace.angular_velocity_rad_s >= 0.0 else -1.0
    past = sign * (trace.angle_rad - math.radians(reversal_deg))
    return np.mod(past + math.pi, 2.0 * math.pi) - math.pi


def _harmonic_basis(angle_rad: np.ndarray) -> np.ndarray:
    """Columns 1, cos θ, sin θ, cos 2θ, sin 2θ, ... up to :data:`HARMONICS`."""
    columns = [np.ones_like(angle_rad)]
    for n in range(1, HARMONICS + 1):
        columns += [np.cos(n * angle_rad), np.sin(n * angle_rad)]
    return np.column_stack(columns)


def _fit_harmonics(trace: BallbarTrace, spike_window_deg: float) -> np.ndarray:
    """(c0, a1, b1, a2, b2) of the radial deviation (mm), fitted outside every reversal window."""
    outside = np.ones(len(trace.angle_rad), dtype=bool)
    for past in trace.past_reversals_rad:
        outside &= ~((past > -math.radians(SPIKE_LEAD_DEG)) & (past < math.radians(spike_window_deg)))
    if outside.sum() < 10:
        outside[:] = True
    return _least_squares(trace.harmonic_basis[outside], trace.deviation_mm[outside])


def _servo_mismatch_ms(b2_mm: float, radius_mm: float, omega_rad_s: float) -> float:
    """τ_x - τ_y (ms) from ``b2 = (R / 2) sin(ω (τ_x - τ_y))``."""
    return 1e3 * math.asin(max(-1.0, min(1.0, 2.0 * b2_mm / radius_mm))) / omega_rad_s


@dataclass(frozen=True)
class BallbarResult:
    """The figures of one direction of a circular test (lengths in µm unless the name says otherwise)."""

    direction: str  #: "ccw" (G3) or "cw" (G2)
    samples: int
    arc_deg: float  #: the data arc's coverage of the circle
    feed_mm_s: float  #: the reference's mean speed on the data arc
    radial_deviation_max_um: float  #: ISO 230-4 F max (about the commanded centre, + outside)
    radial_deviation_min_um: float  #: F min
    circular_deviation_um: float  #: ISO 230-4 G (about the LSC centre)
    lsc_radius_error_um: float  #: LSC radius minus the commanded radius
    lsc_center_offset_um: tuple[float, float]  #: LSC centre minus the commanded centre
    reversal_spikes_um: dict[str, float | None]  #: by "<axis>_<angle>deg"
    scale_mismatch_ppm: float  #: s_x - s_y
    servo_mismatch_ms: float  #: τ_x - τ_y, assuming no squareness
    out_of_roundness_um: float
    out_of_roundness_angle_deg: float  #: major axis of the ellipse, [0, 180)

    def to_json(self) -> dict:
        """The figures as the ``ballbar`` object of ``--json`` holds them."""
        return {
            "direction": self.direction,
            "samples": self.samples,
            "arc_deg": self.arc_deg,
            "feed_mm_s": self.feed_mm_s,
            "radial_deviation_um": {"max": self.radial_deviation_max_um, "min": self.radial_deviation_min_um},
            "circular_deviation_um": self.circular_deviation_um,
            "radius_error_um": self.lsc_radius_error_um,
            "center_offset_um": {"x": self.lsc_center_offset_um[0], "y": self.lsc_center_offset_um[1]},
            "reversal_spikes_um": dict(self.reversal_spikes_um),
            "scale_mismatch_ppm": self.scale_mismatch_ppm,
            "servo_mismatch_ms": self.servo_mismatch_ms,
            "out_of_roundness_um": self.out_of_roundness_um,
            "out_of_roundness_angle_deg": self.out_of_roundness_angle_deg,
        }


def _reversal_spikes(trace: BallbarTrace, coefficients: np.ndarray, window_deg: float) -> dict:
    """The signed extremum (µm) of the deviation above the fitted series after each reversal."""
    residual = trace.deviation_mm - trace.harmonic_basis @ coefficients
    spikes: dict[str, float | None] = {}
    for (reversal_deg, axis), past in zip(REVERSALS, trace.past_reversals_rad, strict=True):
        window = (past >= 0.0) & (past <= math.radians(window_deg))
        key = f"{axis}_{reversal_deg:.0f}deg"
        if not _covers(past[window], window_deg):
            spikes[key] = None
            continue
        r = residual[window]
        spikes[key] = float(r[np.argmax(np.abs(r))]) * 1e3
    return spikes


def _covers(past_rad: np.ndarray, window_deg: float) -> bool:
    """Whether samples reach both ends of a spike window, within one degree (a run that starts or ends
    inside the window, as the paper's circle does at its start point, does not measure that spike)."""
    if len(past_rad) < MIN_SPIKE_SAMPLES:
        return False
    return math.degrees(past_rad.min()) <= 1.0 and math.degrees(past_rad.max()) >= window_deg - 1.0


def _arc_coverage_deg(angle_rad: np.ndarray) -> float:
    """How much of the circle the samples cover: 360° less the largest gap between neighbours."""
    a = np.sort(angle_rad)
    gaps = np.diff(np.concatenate([a, [a[0] + 2.0 * math.pi]]))
    return math.degrees(2.0 * math.pi - float(gaps.max()))


def analyse_trace(trace: BallbarTrace, spike_window_deg: float = SPIKE_WINDOW_DEG) -> BallbarResult:
    """ISO 230-4's F and G and the ballbar diagnostics of one direction (see the module docstring)."""
    circle = trace.circle
    R = circle.radius_mm
    center, radius = least_squares_circle(trace.points_mm)
    about_lsc = np.hypot(*(trace.points_mm - center).T)
    coefficients = _fit_harmonics(trace, spike_window_deg)
    a2, b2 = (float(v) for v in coefficients[3:5])
    omega = trace.angular_velocity_rad_s
    return BallbarResult(
        direction="ccw" if omega >= 0.0 else "cw",
        samples=len(trace.deviation_mm),
        arc_deg=_arc_coverage_deg(trace.angle_rad),
        feed_mm_s=abs(omega) * R,
        radial_deviation_max_um=float(trace.deviation_mm.max()) * 1e3,
        radial_deviation_min_um=float(trace.deviation_mm.min()) * 1e3,
        circular_deviation_um=float(about_lsc.max() - about_lsc.min()) * 1e3,
        lsc_radius_error_um=(radius - R) * 1e3,
        lsc_center_offset_um=(
            float(center[0] - circle.center_mm[0]) * 1e3,
            float(center[1] - circle.center_mm[1]) * 1e3,
        ),
        reversal_spikes_um=_reversal_spikes(trace, coefficients, spike_window_deg),
        scale_mismatch_ppm=2.0 * a2 / R * 1e6,
        servo_mismatch_ms=_servo_mismatch_ms(b2, R, omega),
        out_of_roundness_um=2.0 * math.hypot(a2, b2) * 1e3,
        out_of_roundness_angle_deg=math.degrees(0.5 * math.atan2(b2, a2)) % 180.0,
    )


def _radius_on_grid(points_mm: np.ndarray, center: np.ndarray, grid_rad: np.ndarray) -> np.ndarray:
    """The distance of a path from ``center`` at each grid angle, interpolated between samples (NaN in
    a gap wider than 2°, where the path has no sample)."""
    d = points_mm - center
    angle = np.mod(np.arctan2(d[:, 1], d[:, 0]), 2.0 * math.pi)
    order = np.argsort(angle)
    a, r = angle[order], np.hypot(d[order, 0], d[order, 1])
    a_ext = np.concatenate([a[-1:] - 2.0 * math.pi, a, a[:1] + 2.0 * math.pi])
    r_ext = np.concatenate([r[-1:], r, r[:1]])
    out = np.interp(grid_rad, a_ext, r_ext)
    idx = np.clip(np.searchsorted(a_ext, grid_rad), 1, len(a_ext) - 1)
    out[(a_ext[idx] - a_ext[idx - 1]) > math.radians(2.0)] = np.nan
    return out


def bidirectional_report(ccw: BallbarTrace, cw: BallbarTrace) -> dict:
    """ISO 230-4's bidirectional figures, G(b), F(b) and H, and the servo mismatch and squareness
    separated by the two directions (see the module docstring); lengths in µm."""
    R = ccw.circle.radius_mm
    both = np.concatenate([ccw.points_mm, cw.points_mm])
    center, _radius = least_squares_circle(both)
    about_lsc = np.hypot(*(both - center).T)
    grid = np.radians(np.arange(0.0, 360.0, 0.1))
    difference = _radius_on_grid(ccw.points_mm, center, grid) - _radius_on_grid(cw.points_mm, center, grid)
    covered = np.isfinite(difference)
    b2_ccw = float(_fit_harmonics(ccw, SPIKE_WINDOW_DEG)[4])
    b2_cw = float(_fit_harmonics(cw, SPIKE_WINDOW_DEG)[4])
    omega = 0.5 * (abs(ccw.angular_velocity_rad_s) + abs(cw.angular_velocity_rad_s))
    deviation = np.concatenate([ccw.deviation_mm, cw.deviation_mm])
    return {
        "circular_deviation_um": float(about_lsc.max() - about_lsc.min()) * 1e3,
        "radial_deviation_um": {"max": float(deviation.max()) * 1e3, "min": float(deviation.min()) * 1e3},
        # Where neither direction's arc has a gap; None if they share no angle.
        "circular_hysteresis_um": float(np.max(np.abs(difference[covered]))) * 1e3 if covered.any() else None,
        "servo_mismatch_ms": _servo_mismatch_ms(0.5 * (b2_ccw - b2_cw), R, omega),
        "squareness_urad": (b2_ccw + b2_cw) / R * 1e6,
    }


def ballbar_report(
    reference_xy: np.ndarray,
    actual_xy: np.ndarray,
    toolpath: Toolpath,
    sample_period_s: float,
    measured: str = "true_position",
) -> dict | None:
    """The ``ballbar`` object of a run's report, or None when its toolpath is not a circle. When the run
    holds no measurable data arc the object says why under ``unavailable`` instead of the figures.

    Parameters
    ----------
    reference_xy, actual_xy
        Ticks × 2 arrays of the reference and the measured XY position (mm), NaN where a tick has none.
    toolpath
        The program's toolpath (:func:`circle_of_toolpath` decides whether it is a circle).
    sample_period_s
        Ts (s).
    measured
        What ``actual_xy`` is (``"true_position"`` or ``"encoder"``), written into the report.
    """
    circle = circle_of_toolpath(toolpath)
    if circle is None:
        return None
    report = {
        "measured": measured,
        "center_mm": {"x": circle.center_mm[0], "y": circle.center_mm[1]},
        "radius_mm": circle.radius_mm,
    }
    try:
        trace = ballbar_trace(reference_xy, actual_xy, circle, sample_period_s)
    except ValueError as exc:  # a circle too small or too short to measure, or a recording without it
        return {**report, "unavailable": str(exc)}
    return {**report, **analyse_trace(trace).to_json()}
