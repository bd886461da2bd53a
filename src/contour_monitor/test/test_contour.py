"""Closed-form tests of the contour-error geometry and of the incremental estimator."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cnc_interpolator.toolpath import Arc, Line, Toolpath, paper_circle, paper_diamond
from contour_monitor.contour import (
    ContourErrorEstimator,
    contour_error_of_run,
    path_orientation,
    segment_distance,
    signed_area,
    signed_contour_error,
)

H = 49.497 / math.sqrt(2.0)  # half-diagonal of the paper diamond
SQ2 = math.sqrt(2.0)


def reversed_path(tp: Toolpath) -> Toolpath:
    """The same geometry run the other way."""
    segs = []
    for s in reversed(tp.segments):
        if isinstance(s, Arc):
            segs.append(Arc(s.end, s.start, s.center, ccw=not s.ccw))
        else:
            segs.append(Line(s.end, s.start))
    return Toolpath(tuple(segs), name=tp.name + "-reversed")


# --------------------------------------------------------------------------------------------- segments


@pytest.mark.parametrize(
    ("point", "dist", "closest", "s"),
    [
        ((5.0, 3.0), 3.0, (5.0, 0.0), 5.0),  # left of travel, over the interior
        ((5.0, -2.0), 2.0, (5.0, 0.0), 5.0),  # right of travel
        ((-3.0, 4.0), 5.0, (0.0, 0.0), 0.0),  # before the start
        ((13.0, -4.0), 5.0, (10.0, 0.0), 10.0),  # after the end
        ((0.0, 0.0), 0.0, (0.0, 0.0), 0.0),
        ((10.0, 0.0), 0.0, (10.0, 0.0), 10.0),
    ],
)
def test_line_distance(point, dist, closest, s):
    d, cp, ps = segment_distance(Line((0.0, 0.0), (10.0, 0.0)), point)
    assert d == pytest.approx(dist, abs=1e-12)
    np.testing.assert_allclose(cp, closest, atol=1e-12)
    assert ps == pytest.approx(s, abs=1e-12)


def test_oblique_line_distance():
    line = Line((1.0, 1.0), (4.0, 5.0))  # length 5, direction (0.6, 0.8), left normal (-0.8, 0.6)
    p = (1.0 + 0.6 * 2.0 - 0.8 * 1.5, 1.0 + 0.8 * 2.0 + 0.6 * 1.5)
    d, cp, s = segment_distance(line, p)
    assert d == pytest.approx(1.5, abs=1e-12)
    assert s == pytest.approx(2.0, abs=1e-12)
    np.testing.assert_allclose(cp, (2.2, 2.6), atol=1e-12)


def test_zero_length_line():
    d, cp, s = segment_distance(Line((1.0, 1.0), (1.0, 1.0)), (4.0, 5.0))
    assert d == pytest.approx(5.0)
    np.testing.assert_allclose(cp, (1.0, 1.0))
    assert s == 0.0


QUARTER_CCW = Arc((10.0, 0.0), (0.0, 10.0), (0.0, 0.0), ccw=True)
QUARTER_CW = Arc((0.0, 10.0), (10.0, 0.0), (0.0, 0.0), ccw=False)


@pytest.mark.parametrize(("radius", "dist"), [(12.0, 2.0), (7.0, 3.0), (10.0, 0.0)])
def test_arc_swept_part(radius, dist):
    a = math.radians(30.0)
    p = (radius * math.cos(a), radius * math.sin(a))
    d, cp, s = segment_distance(QUARTER_CCW, p)
    assert d == pytest.approx(dist, abs=1e-12)
    np.testing.assert_allclose(cp, (10.0 * math.cos(a), 10.0 * math.sin(a)), atol=1e-12)
    assert s == pytest.approx(10.0 * a, abs=1e-12)
    # The clockwise arc runs from 90° down to 0°: 30° is 60° along it.
    d, cp, s = segment_distance(QUARTER_CW, p)
    assert d == pytest.approx(dist, abs=1e-12)
    assert s == pytest.approx(10.0 * math.radians(60.0), abs=1e-12)


def test_arc_unswept_side_goes_to_nearer_endpoint():
    L = 10.0 * math.pi / 2.0
    d, cp, s = segment_distance(QUARTER_CCW, (0.0, -5.0))  # below the start
    assert d == pytest.approx(math.hypot(10.0, 5.0))
    np.testing.assert_allclose(cp, (10.0, 0.0), atol=1e-12)
    assert s == 0.0
    d, cp, s = segment_distance(QUARTER_CCW, (-5.0, 0.0))  # left of the end
    assert d == pytest.approx(math.hypot(5.0, 10.0))
    np.testing.assert_allclose(cp, (0.0, 10.0), atol=1e-12)
    assert s == pytest.approx(L)
    # Far side of the centre, on the bisector of the unswept part: both endpoints equally far.
    d, _, _ = segment_distance(QUARTER_CCW, (-3.0, -3.0))
    assert d == pytest.approx(math.hypot(13.0, 3.0))
    # On the clockwise arc the start is (0, 10): the same points swap endpoints.
    d, cp, s = segment_distance(QUARTER_CW, (0.0, -5.0))
    np.testing.assert_allclose(cp, (10.0, 0.0), atol=1e-12)
    assert s == pytest.approx(L)


def test_full_circle():
    circle = paper_circle().segments[0]
    d, cp, s = segment_distance(circle, (0.1, 0.0))  # near the centre, on the +x side
    assert d == pytest.approx(34.9, abs=1e-12)
    np.testing.assert_allclose(cp, (35.0, 0.0), atol=1e-12)
    assert s == pytest.approx(35.0 * math.pi / 2.0, abs=1e-12)  # a quarter turn CCW from the bottom
    d, cp, s = segment_distance(circle, (0.0, 0.0))  # the centre: every point at R, the start is chosen
    assert d == pytest.approx(35.0)
    np.testing.assert_allclose(cp, (0.0, -35.0), atol=1e-12)
    assert s == 0.0
    d, cp, s = segment_distance(circle, (-1e-3, -50.0))  # just before the start: the end of the turn
    assert s == pytest.approx(circle.length, abs=1e-3)
    assert d == pytest.approx(math.hypot(1e-3, 50.0) - 35.0, abs=1e-12)


# ------------------------------------------------------------------------------------------------ signs


def test_orientation_and_area():
    assert signed_area(paper_circle()) == pytest.approx(math.pi * 35.0**2)
    assert signed_area(paper_diamond()) == pytest.approx(49.497**2)
    assert signed_area(reversed_path(paper_circle())) == pytest.approx(-math.pi * 35.0**2)
    assert path_orientation(paper_circle()) == 1
    assert path_orientation(reversed_path(paper_diamond())) == -1
    assert path_orientation(Toolpath((Line((0.0, 0.0), (1.0, 0.0)), Line((1.0, 0.0), (1.0, -1.0))))) == 1


@pytest.mark.parametrize("reverse", [False, True])
@pytest.mark.parametrize("angle_deg", [-90.0, 0.0, 37.0, 90.0, 180.0, 269.9])
def test_paper_circle_sign(angle_deg, reverse):
    tp = reversed_path(paper_circle()) if reverse else paper_circle()
    a = math.radians(angle_deg)
    out = (35.03 * math.cos(a), 35.03 * math.sin(a))
    inn = (34.99 * math.cos(a), 34.99 * math.sin(a))
    assert signed_contour_error(tp, out) * 1e3 == pytest.approx(30.0, abs=1e-9)
    assert signed_contour_error(tp, inn) * 1e3 == pytest.approx(-10.0, abs=1e-9)
    assert signed_contour_error(tp, (0.0, 0.0)) == pytest.approx(-35.0)


VERTICES = [(0.0, -H), (H, 0.0), (0.0, H), (-H, 0.0)]  # bottom, right, top, left (CCW order)


@pytest.mark.parametrize("reverse", [False, True])
@pytest.mark.parametrize("side", range(4))
def test_paper_diamond_sign_near_sides(side, reverse):
    tp = reversed_path(paper_diamond()) if reverse else paper_diamond()
    a, b = VERTICES[side], VERTICES[(side + 1) % 4]
    mid = np.array([(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0])
    outward = mid / np.linalg.norm(mid)
    for frac in (0.1, 0.5, 0.9):
        q = np.array(a) + frac * (np.array(b) - np.array(a))
        assert signed_contour_error(tp, q + 0.02 * outward) == pytest.approx(0.02, abs=1e-12)
        assert signed_contour_error(tp, q - 0.015 * outward) == pytest.approx(-0.015, abs=1e-12)
        assert signed_contour_error(tp, q) == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("reverse", [False, True])
@pytest.mark.parametrize("vertex", range(4))
def test_paper_diamond_sign_near_vertices(vertex, reverse):
    tp = reversed_path(paper_diamond()) if reverse else paper_diamond()
    v = np.array(VERTICES[vertex])
    radial = v / np.linalg.norm(v)
    tangential = np.array([-radial[1], radial[0]])
    # Outside along the diagonal: the vertex is the closest point.
    assert signed_contour_error(tp, v + 0.02 * radial) == pytest.approx(0.02, abs=1e-12)
    # Outside, off the diagonal but inside the vertex's normal cone (within ±45° of the radial).
    w = 0.03 * radial + 0.01 * tangential
    assert signed_contour_error(tp, v + w) == pytest.approx(math.hypot(0.03, 0.01), abs=1e-12)
    # Outside, beyond the cone: the closest point is on a side; distance along that side's normal.
    w = 0.01 * radial + 0.03 * tangential
    side_normal = (radial + tangential) / SQ2
    assert signed_contour_error(tp, v + w) == pytest.approx(float(w @ side_normal), abs=1e-12)
    # Inside along the diagonal: both sides at 0.02·sin 45°.
    assert signed_contour_error(tp, v - 0.02 * radial) == pytest.approx(-0.02 / SQ2, abs=1e-12)
    assert signed_contour_error(tp, v) == pytest.approx(0.0, abs=1e-12)


def test_open_path_right_of_travel_is_positive():
    tp = Toolpath((Line((0.0, 0.0), (10.0, 0.0)), Line((10.0, 0.0), (10.0, 10.0))))
    assert signed_contour_error(tp, (5.0, -1.0)) == pytest.approx(1.0)  # right of +x travel
    assert signed_contour_error(tp, (5.0, 1.0)) == pytest.approx(-1.0)
    assert signed_contour_error(tp, (11.0, 5.0)) == pytest.approx(1.0)  # right of +y travel
    assert signed_contour_error(tp, (10.5, -0.5)) == pytest.approx(math.hypot(0.5, 0.5))  # convex corner
    assert signed_contour_error(tp, (-3.0, -4.0)) == pytest.approx(5.0)  # before the start, right side
    assert signed_contour_error(tp, (9.0, 13.0)) == pytest.approx(-math.hypot(1.0, 3.0))  # past the end, left


def test_sharp_corner_uses_joint_pseudo_normal():
    """A 174° turn: a naive test against one segment's normal would call this outside point inside."""
    A, B, C = (0.0, 0.0), (10.0, 0.0), (0.0, 1.0)
    tp = Toolpath((Line(A, B), Line(B, C), Line(C, A)))
    t2 = np.array([-10.0, 1.0]) / math.sqrt(101.0)
    right2 = np.array([t2[1], -t2[0]])  # outward normal of BC
    right1 = np.array([0.0, -1.0])  # outward normal of AB
    for w in (0.1 * right2, 0.1 * right1, 0.05 * (right1 + right2)):
        p = np.array(B) + w
        assert signed_contour_error(tp, p) == pytest.approx(float(np.linalg.norm(w)), abs=1e-12)
        assert signed_contour_error(reversed_path(tp), p) == pytest.approx(
            float(np.linalg.norm(w)), abs=1e-12
        )


def stadium(r: float, half: float, ccw: bool = True) -> Toolpath:
    """Points at distance ``r`` from the segment (-half, 0)–(half, 0): two lines and two half circles."""
    p0, p1, p2, p3 = (-half, -r), (half, -r), (half, r), (-half, r)
    tp = Toolpath(
        (Line(p0, p1), Arc(p1, p2, (half, 0.0), ccw=True), Line(p2, p3), Arc(p3, p0, (-half, 0.0), ccw=True)),
        name="stadium",
    )
    return tp if ccw else reversed_path(tp)


@pytest.mark.parametrize("ccw", [True, False])
def test_stadium_random_points_closed_form(ccw):
    r, half = 5.0, 8.0
    tp = stadium(r, half, ccw)
    rng = np.random.default_rng(1)
    pts = rng.uniform([-20.0, -12.0], [20.0, 12.0], size=(400, 2))
    expected = np.hypot(pts[:, 0] - np.clip(pts[:, 0], -half, half), pts[:, 1]) - r
    got = np.array([signed_contour_error(tp, p) for p in pts])
    np.testing.assert_allclose(got, expected, atol=1e-12)


# ------------------------------------------------------------------------------------------- estimator


@pytest.mark.parametrize("offset", [0.03, -0.01, 2.0, -5.0])
@pytest.mark.parametrize("reverse", [False, True])
def test_estimator_circle_offset(offset, reverse):
    tp = reversed_path(paper_circle()) if reverse else paper_circle()
    n = 2000
    sgn = -1.0 if reverse else 1.0
    th = -math.pi / 2.0 + sgn * np.linspace(0.0, 2.0 * math.pi, n)
    pts = np.column_stack(((35.0 + offset) * np.cos(th), (35.0 + offset) * np.sin(th)))
    err = contour_error_of_run(tp, pts)
    np.testing.assert_allclose(err, offset, atol=1e-9)
    # The same with the reference path length guiding the search (leading by a few samples).
    s_ref = np.linspace(0.0, tp.length, n) + 5.0 * tp.length / n
    np.testing.assert_allclose(contour_error_of_run(tp, pts, s_ref), offset, atol=1e-9)


def diamond_offset_points(d: float, per_side: int = 500, per_corner: int = 50) -> np.ndarray:
    """Points in travel order on the curve at signed offset ``d`` from the paper diamond (outside > 0).

    Outside: the sides shifted outward plus arcs of radius ``d`` round each vertex. Inside: the sides
    shifted inward, meeting at the inner diamond's vertices.
    """
    pts = []
    for i in range(4):
        a, b = np.array(VERTICES[i]), np.array(VERTICES[(i + 1) % 4])
        t = (b - a) / np.linalg.norm(b - a)
        n_out = np.array([t[1], -t[0]])  # right of CCW travel = outside
        if d >= 0.0:
            for f in np.linspace(0.0, 1.0, per_side, endpoint=False):
                pts.append(a + f * (b - a) + d * n_out)
            # Round the corner at b: from this side's normal to the next side's normal.
            c = np.array(VERTICES[(i + 2) % 4])
            t2 = (c - b) / np.linalg.norm(c - b)
            n2 = np.array([t2[1], -t2[0]])
            a0, a1 = math.atan2(n_out[1], n_out[0]), math.atan2(n2[1], n2[0])
            sweep = (a1 - a0) % (2.0 * math.pi)
            for f in np.linspace(0.0, 1.0, per_corner, endpoint=False):
                ang = a0 + f * sweep
                pts.append(b + d * np.array([math.cos(ang), math.sin(ang)]))
        else:
            # Inner diamond vertices are shifted by |d|·√2 toward the centre along the diagonal.
            ia = a - abs(d) * SQ2 * a / np.linalg.norm(a)
            ib = b - abs(d) * SQ2 * b / np.linalg.norm(b)
            for f in np.linspace(0.0, 1.0, per_side, endpoint=False):
                pts.append(ia + f * (ib - ia))
    return np.array(pts)


@pytest.mark.parametrize("offset", [0.02, 0.5, -0.01, -1.0])
@pytest.mark.parametrize("reverse", [False, True])
def test_estimator_diamond_offset(offset, reverse):
    tp = paper_diamond()
    pts = diamond_offset_points(offset)
    if reverse:
        tp = reversed_path(tp)
        pts = pts[::-1]
    est = ContourErrorEstimator(tp)
    err = np.array([est.update(p) for p in pts])
    np.testing.assert_allclose(err, offset, atol=1e-9)
    assert est.full_searches == 1  # only the first update


def wavy_polyline(n_segments: int = 1000, step: float = 0.5, amp: float = 2.0) -> Toolpath:
    x = step * np.arange(n_segments + 1)
    y = amp * np.sin(x / 3.0)
    pts = list(zip(x.tolist(), y.tolist(), strict=True))
    return Toolpath(tuple(Line(pts[i], pts[i + 1]) for i in range(n_segments)), name="wavy")


def test_bounded_work_on_long_polyline():
    tp = wavy_polyline()
    window = 2.0
    est = ContourErrorEstimator(tp, search_window_mm=window)
    # A trajectory at ~0.17 mm per sample, 0.05 mm to the left of the path (the normal of the local segment).
    s_samples = np.arange(0.0, tp.length, 0.17)
    evals = []
    errs = []
    for k, s in enumerate(s_samples):
        p = tp.point_at(s)
        t = tp.tangent_at(s)
        q = p + 0.05 * np.array([-t[1], t[0]])
        errs.append(est.update(q))
        if k > 0:
            evals.append(est.evaluations_last_update)
        if k % 50 == 0:
            assert errs[-1] == pytest.approx(signed_contour_error(tp, q), abs=1e-12)
    # Segments are at least 0.5 mm long: the window reaches at most ceil(2/0.5) + 1 segments per side.
    bound = 1 + 2 * (math.ceil(window / 0.5) + 1)
    assert max(evals) <= bound
    assert est.full_searches == 1
    assert len(tp.segments) == 1000 and est.total_evaluations < 1000 + bound * len(s_samples)
    # The cap bounds the work however short the segments are.
    capped = ContourErrorEstimator(tp, search_window_mm=1000.0, max_window_segments=4)
    capped.update(tp.point_at(100.0))
    for s in np.arange(100.0, 120.0, 0.17):
        capped.update(tp.point_at(s))
        assert capped.evaluations_last_update <= 9


def test_reference_guided_search_and_fallback():
    tp = paper_diamond()
    est = ContourErrorEstimator(tp, search_window_mm=5.0)
    # Guided by the reference: no full search at all.
    assert est.update((H + 0.01, 0.0), reference_s_mm=49.497) == pytest.approx(0.01, abs=1e-12)
    assert est.full_searches == 0
    # A jump to the opposite vertex, far outside the window: the fallback full search finds it.
    assert est.update((-H - 0.02, 0.0)) == pytest.approx(0.02, abs=1e-12)
    assert est.full_searches == 1
    assert est.last_segment_index in (2, 3)
    np.testing.assert_allclose(est.closest_point, (-H, 0.0), atol=1e-9)


def _passes(n: int) -> Toolpath:
    """A pocket cut ``n`` times over: rings of radius 2, 4 and 6 mm joined by radial steps."""
    segs = []
    for _ in range(n):
        for i, r in enumerate((2.0, 4.0, 6.0)):
            if i:
                segs.append(Line((r - 2.0, 0.0), (r, 0.0)))
            segs.append(Arc((r, 0.0), (r, 0.0), (0.0, 0.0), ccw=False))
        segs.append(Line((6.0, 0.0), (2.0, 0.0)))
    return Toolpath(tuple(segs), name=f"pocket x{n}")


def test_a_pass_cut_again_costs_a_lookup_nothing_more_and_changes_no_result():
    # Points along the second pass (of 3, or of 30), up to 40 um off the rings, with the reference
    # anywhere on that pass: the window (about the reference's path length) covers part of it, the grid
    # and the full search the rest, repeats included.
    rng = np.random.default_rng(7)
    angles = rng.uniform(0.0, 2.0 * np.pi, 400)
    radii = rng.choice([2.0, 4.0, 6.0], 400) + rng.uniform(-0.04, 0.04, 400)
    points = np.column_stack([radii * np.cos(angles), radii * np.sin(angles)])
    one_pass_mm = sum(2.0 * np.pi * r for r in (2.0, 4.0, 6.0)) + 8.0
    reference_s = one_pass_mm + rng.uniform(0.0, one_pass_mm, 400)
    results, evaluations = {}, {}
    for n in (3, 30):
        est = ContourErrorEstimator(_passes(n))
        results[n] = [est.update(p, s) for p, s in zip(points, reference_s, strict=True)]
        evaluations[n] = est.total_evaluations
    # The distance to the path, whatever the number of passes (the rings are the same set of points).
    expected = [
        abs(math.hypot(x, y) - min((2.0, 4.0, 6.0), key=lambda r: abs(math.hypot(x, y) - r)))
        for x, y in points
    ]
    np.testing.assert_allclose(np.abs(results[3]), expected, atol=1e-12)
    assert results[30] == results[3]
    # Ten times the passes, the same work per lookup: each repeat of a segment is listed once in the grid.
    assert evaluations[30] == evaluations[3]
