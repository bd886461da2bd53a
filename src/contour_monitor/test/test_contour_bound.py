"""The contour error never exceeds the tracking error: ``|contour(k)| <= |r(k - d) - y(k)|``.

The reference ``r(k - d)`` lies on the commanded path, so the distance from the actual position ``y(k)``
to the path can be at most the distance to that point (issue #12: an engraving program reported a
contour error of 10 mm beside a tracking error of 8 µm). The property is checked on every tick of
generated programs of the kind CAM writes: polylines and arcs with ``G0`` rapids between the cuts,
segments that double back on themselves, cuts that cross, touch, retrace or run close beside earlier
ones, tiny segments, full circles, tangent and near-tangent joins. Besides the bound, every returned
error is checked against the distance to the nearest segment computed here by brute force (numpy, from
the segment geometry alone), and its sign against the side of travel where that nearest point is unique.

:func:`random_program` is also used by ``tests/test_contour_bound_engine.py`` (the in-process engine, the
monitor node and the analysis of a recording), which loads this file by path.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
import pytest
import scipy.signal

from cnc_interpolator.toolpath import Arc, Line, Toolpath
from contour_monitor.contour import ContourErrorEstimator, contour_error_of_run

#: Rounding allowance on the bound and on the brute-force distance (mm); coordinates are below 100 mm.
ROUNDING_MM = 1e-9
#: The work area the programs stay in (mm), as an engraving of a line or two of text would.
AREA_MM = (40.0, 25.0)
#: Every feature the generator can put in a program, each asserted to occur.
FEATURES = (
    "rapid",
    "polyline",
    "arc",
    "full_circle",
    "double_back",
    "retrace",
    "close_beside",
    "crossing",
    "touch",
    "tiny",
    "tangent",
    "near_tangent",
)

N_PROGRAMS = 2000
CHUNKS = 8


@dataclass
class Program:
    """A generated XY program: moves from ``start`` and the features it was built with.

    Each move is ``(code, end, centre)``: ``code`` is ``"G0"``, ``"G1"``, ``"G2"`` or ``"G3"``; ``end``
    the end point (mm); ``centre`` the arc centre (mm), None for a line.
    """

    start: tuple[float, float] = (0.0, 0.0)
    moves: list[tuple[str, tuple[float, float], tuple[float, float] | None]] = field(default_factory=list)
    features: set[str] = field(default_factory=set)

    def toolpath(self) -> Toolpath:
        """The moves as segments, each starting exactly where the previous one ends."""
        segs = []
        p = self.start
        for code, end, centre in self.moves:
            segs.append(Line(p, end) if centre is None else Arc(p, end, centre, ccw=code == "G3"))
            p = end
        return Toolpath(tuple(segs), name="generated")

    def gcode(self, feed_mm_min: float = 6000.0) -> str:
        """The program as G-code (absolute mm, I/J arcs), starting with a rapid to its start."""
        lines = ["G21 G90 G17 G94", f"F{feed_mm_min:g}", f"G0 X{self.start[0]:.9f} Y{self.start[1]:.9f}"]
        p = self.start
        for code, end, centre in self.moves:
            words = f"{code} X{end[0]:.9f} Y{end[1]:.9f}"
            if centre is not None:
                words += f" I{centre[0] - p[0]:.9f} J{centre[1] - p[1]:.9f}"
            lines.append(words)
            p = end
        lines.append("M30")
        return "\n".join(lines) + "\n"


class _Builder:
    """Appends cuts to a program; keeps the current point and the lines cut so far."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self.program = Program(start=self._somewhere())
        self.p = self.program.start
        self.heading = 0.0  # direction of travel at the current point (rad)
        self.cut_lines: list[tuple[tuple[float, float], tuple[float, float]]] = []

    def _somewhere(self) -> tuple[float, float]:
        return (float(self.rng.uniform(0.0, AREA_MM[0])), float(self.rng.uniform(0.0, AREA_MM[1])))

    def _add(self, code, end, centre=None) -> None:
        self.program.moves.append((code, end, centre))
        self.p = end

    def rapid(self, q: tuple[float, float]) -> None:
        if math.dist(self.p, q) > 1e-6:
            self.heading = math.atan2(q[1] - self.p[1], q[0] - self.p[0])
            self._add("G0", q)
            self.program.features.add("rapid")

    def line(self, heading: float, length: float) -> None:
        q = (self.p[0] + length * math.cos(heading), self.p[1] + length * math.sin(heading))
        self.line_to(q)

    def line_to(self, q: tuple[float, float]) -> None:
        if math.dist(self.p, q) <= 1e-8:
            return
        self.heading = math.atan2(q[1] - self.p[1], q[0] - self.p[0])
        self.cut_lines.append((self.p, q))
        self._add("G1", q)

    def arc(self, centre: tuple[float, float], sweep: float) -> None:
        """Arc about ``centre`` through ``sweep`` rad (positive counter-clockwise); ±2π is a full circle."""
        r = math.dist(self.p, centre)
        a0 = math.atan2(self.p[1] - centre[1], self.p[0] - centre[0])
        if abs(abs(sweep) - 2.0 * math.pi) < 1e-12:
            end = self.p
            self.program.features.add("full_circle")
        else:
            end = (centre[0] + r * math.cos(a0 + sweep), centre[1] + r * math.sin(a0 + sweep))
        self.heading = a0 + sweep + math.copysign(0.5 * math.pi, sweep)
        self._add("G3" if sweep > 0 else "G2", end, centre)
        self.program.features.add("arc")

    def tangent_arc(self, radius: float, sweep: float) -> None:
        """Arc leaving the current point along the current heading (left turn for a positive sweep)."""
        side = 1.0 if sweep > 0 else -1.0
        normal = self.heading + side * 0.5 * math.pi
        centre = (self.p[0] + radius * math.cos(normal), self.p[1] + radius * math.sin(normal))
        self.arc(centre, sweep)

    # -- cuts ----------------------------------------------------------------------------------------
    def polyline(self) -> None:
        for _ in range(int(self.rng.integers(2, 7))):
            self.line(float(self.rng.uniform(-math.pi, math.pi)), float(self.rng.uniform(0.5, 12.0)))
        self.program.features.add("polyline")

    def arcs(self) -> None:
        for _ in range(int(self.rng.integers(1, 4))):
            r = float(self.rng.uniform(0.3, 8.0))
            a = float(self.rng.uniform(-math.pi, math.pi))
            centre = (self.p[0] + r * math.cos(a), self.p[1] + r * math.sin(a))
            if self.rng.random() < 0.3:
                sweep = 2.0 * math.pi
            else:
                sweep = math.radians(float(self.rng.uniform(15.0, 340.0)))
            self.arc(centre, sweep if self.rng.random() < 0.5 else -sweep)

    def double_back(self) -> None:
        """A segment, then back along it: the whole way, part of it, or a little beyond its start."""
        a = self.p
        if self.rng.random() < 0.6:
            self.line(float(self.rng.uniform(-math.pi, math.pi)), float(self.rng.uniform(0.2, 15.0)))
            back = float(self.rng.choice([1.0, 0.5, 1.2]))
            b = self.p
            self.line_to((b[0] + back * (a[0] - b[0]), b[1] + back * (a[1] - b[1])))
        else:
            r = float(self.rng.uniform(0.3, 8.0))
            ang = float(self.rng.uniform(-math.pi, math.pi))
            centre = (self.p[0] + r * math.cos(ang), self.p[1] + r * math.sin(ang))
            sweep = math.radians(float(self.rng.uniform(20.0, 300.0))) * float(self.rng.choice([-1.0, 1.0]))
            self.arc(centre, sweep)
            self.arc(centre, -sweep * float(self.rng.choice([1.0, 0.6])))
        self.program.features.add("double_back")

    def beside(self) -> None:
        """Retrace an earlier line, or cut parallel to it at a small offset, in either direction."""
        if not self.cut_lines:
            self.polyline()
            return
        a, b = self.cut_lines[int(self.rng.integers(len(self.cut_lines)))]
        length = math.dist(a, b)
        nx, ny = (a[1] - b[1]) / length, (b[0] - a[0]) / length
        offset = float(self.rng.choice([0.0, 1e-4, 1e-3, 0.02, 0.2])) * float(self.rng.choice([-1.0, 1.0]))
        if self.rng.random() < 0.5:
            a, b = b, a
        self.rapid((a[0] + offset * nx, a[1] + offset * ny))
        self.line_to((b[0] + offset * nx, b[1] + offset * ny))
        self.program.features.add("retrace" if offset == 0.0 else "close_beside")

    def crossing(self) -> None:
        """A line across an earlier one, or one that ends on it (a letter's crossbar on its leg)."""
        if not self.cut_lines:
            self.polyline()
            return
        a, b = self.cut_lines[int(self.rng.integers(len(self.cut_lines)))]
        t = float(self.rng.uniform(0.1, 0.9))
        m = (a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]))
        ang = math.atan2(b[1] - a[1], b[0] - a[0]) + float(self.rng.uniform(0.3, math.pi - 0.3))
        reach = float(self.rng.uniform(1.0, 6.0))
        self.rapid((m[0] - reach * math.cos(ang), m[1] - reach * math.sin(ang)))
        if self.rng.random() < 0.5:
            self.line_to(m)
            self.program.features.add("touch")
        else:
            self.line_to((m[0] + reach * math.cos(ang), m[1] + reach * math.sin(ang)))
            self.program.features.add("crossing")

    def tiny(self) -> None:
        """Segments of 0.1 to 10 µm, lines in random directions (so some double back) and tiny arcs."""
        for _ in range(int(self.rng.integers(5, 30))):
            if self.rng.random() < 0.2:
                self.tangent_arc(float(self.rng.uniform(1e-3, 5e-2)), float(self.rng.uniform(-3.0, 3.0)))
            else:
                self.line(float(self.rng.uniform(-math.pi, math.pi)), float(10.0 ** self.rng.uniform(-4, -2)))
        self.program.features.add("tiny")

    def tangent_chain(self) -> None:
        """Line, tangent arcs and lines; some joins turned by a hair (near-tangent)."""
        self.line(float(self.rng.uniform(-math.pi, math.pi)), float(self.rng.uniform(0.5, 8.0)))
        for _ in range(int(self.rng.integers(2, 6))):
            kink = 0.0
            if self.rng.random() < 0.4:
                kink = float(self.rng.choice([1e-7, 1e-4, 1e-2])) * float(self.rng.choice([-1.0, 1.0]))
                self.program.features.add("near_tangent")
            self.heading += kink
            if self.rng.random() < 0.5:
                r = float(self.rng.uniform(0.2, 6.0))
                self.tangent_arc(
                    r,
                    math.radians(float(self.rng.uniform(10.0, 270.0))) * float(self.rng.choice([-1.0, 1.0])),
                )
            else:
                self.line(self.heading, float(self.rng.uniform(0.3, 8.0)))
        self.program.features.add("tangent")


@functools.cache
def random_program(seed: int) -> Program:
    """A program of three to seven cuts with rapids between them, from ``seed`` alone."""
    rng = np.random.default_rng(seed)
    b = _Builder(rng)
    cuts = (b.polyline, b.arcs, b.double_back, b.beside, b.crossing, b.tiny, b.tangent_chain)
    for i in range(int(rng.integers(3, 8))):
        if i > 0 and rng.random() < 0.8:
            b.rapid(b._somewhere())
        cuts[int(rng.integers(len(cuts)))]()
    if not b.program.moves:
        b.polyline()
    return b.program


# -- brute force ----------------------------------------------------------------------------------
def nearest_segment_distances(toolpath: Toolpath, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance from each point to each segment, and its left-signed value where it is interior.

    Returns
    -------
    dist, left
        Shape ``(points, segments)`` (mm). ``left`` is the signed distance, positive on the left of
        travel, where the closest point of that segment is interior to it, and NaN where it is an
        endpoint (there the side is the joint's to decide).
    """
    p = np.asarray(points, dtype=float)[:, None, :]  # points × 1 × 2
    segs = toolpath.segments
    dist = np.empty((p.shape[0], len(segs)))
    left = np.full(dist.shape, np.nan)
    lines = [j for j, g in enumerate(segs) if isinstance(g, Line)]
    arcs = [j for j, g in enumerate(segs) if isinstance(g, Arc)]
    if lines:
        a = np.array([segs[j].start for j in lines])
        v = np.array([segs[j].end for j in lines]) - a
        L2 = np.einsum("ij,ij->i", v, v)
        w = p - a  # points × lines × 2
        safe = np.where(L2 > 0.0, L2, 1.0)
        t = np.where(L2 > 0.0, np.clip(np.einsum("pij,ij->pi", w, v) / safe, 0.0, 1.0), 0.0)
        dist[:, lines] = np.hypot(*np.moveaxis(w - t[..., None] * v, -1, 0))
        cross = (v[:, 0] * w[..., 1] - v[:, 1] * w[..., 0]) / np.sqrt(safe)
        left[:, lines] = np.where((t > 0.0) & (t < 1.0), cross, np.nan)
    if arcs:
        c = np.array([segs[j].center for j in arcs])
        R = np.array([segs[j].radius for j in arcs])
        a0 = np.array([segs[j].start_angle for j in arcs])
        sweep = np.array([segs[j].sweep for j in arcs])
        sgn = np.sign(sweep)
        w = p - c
        r = np.hypot(w[..., 0], w[..., 1])
        delta = np.mod((np.arctan2(w[..., 1], w[..., 0]) - a0) * sgn, 2.0 * math.pi)
        on_arc = delta <= np.abs(sweep)
        s_pt = c + R[:, None] * np.column_stack([np.cos(a0), np.sin(a0)])
        e_pt = c + R[:, None] * np.column_stack([np.cos(a0 + sweep), np.sin(a0 + sweep)])
        ends = np.minimum(np.hypot(*np.moveaxis(p - s_pt, -1, 0)), np.hypot(*np.moveaxis(p - e_pt, -1, 0)))
        dist[:, arcs] = np.where(on_arc, np.abs(r - R), ends)
        left[:, arcs] = np.where(on_arc, (R - r) * sgn, np.nan)
    return dist, left


# -- synthetic runs -------------------------------------------------------------------------------
def points_and_tangents(toolpath: Toolpath, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Points and unit tangents (mm) at path lengths ``s`` (mm), from the segment geometry."""
    segs = toolpath.segments
    cum = np.asarray(toolpath.cumulative_length)
    idx = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(segs) - 1)
    local = s - cum[idx]
    is_arc = np.array([isinstance(g, Arc) for g in segs])
    start = np.array([g.start for g in segs])
    end = np.array([g.end for g in segs])
    length = np.array([g.length for g in segs])
    centre = np.array([g.center if isinstance(g, Arc) else (0.0, 0.0) for g in segs])
    radius = np.array([g.radius if isinstance(g, Arc) else 1.0 for g in segs])
    a0 = np.array([g.start_angle if isinstance(g, Arc) else 0.0 for g in segs])
    sweep = np.array([g.sweep if isinstance(g, Arc) else 0.0 for g in segs])
    u = np.where(length[idx] > 0.0, np.clip(local / np.where(length > 0.0, length, 1.0)[idx], 0.0, 1.0), 0.0)
    chord = end - start
    chord_len = np.hypot(*chord.T)
    line_t = chord / np.where(chord_len > 0.0, chord_len, 1.0)[:, None]
    line_t[chord_len == 0.0] = (1.0, 0.0)
    ang = a0[idx] + u * sweep[idx]
    sg = np.sign(sweep[idx])
    arc_p = centre[idx] + radius[idx, None] * np.column_stack([np.cos(ang), np.sin(ang)])
    arc_t = np.column_stack([-sg * np.sin(ang), sg * np.cos(ang)])
    line_p = start[idx] + u[:, None] * chord[idx]
    arc = is_arc[idx, None]
    return np.where(arc, arc_p, line_p), np.where(arc, arc_t, line_t[idx])


def synthetic_run(toolpath: Toolpath, rng: np.random.Generator, delay_steps: int, ticks: int = 50):
    """Delay-aligned reference and actual positions of a run along ``toolpath``.

    Returns
    -------
    aligned, actual, s_aligned
        ``r(k - d)`` and ``y(k)`` (ticks × 2, mm; ``r(0)`` for the first ``d`` ticks) and the path length
        of ``r(k - d)`` (mm). The reference moves forward along the path, with stops and with a tick on
        every joint; the actual position is ``r(k - d)`` plus an offset of at most ``rho`` (a random
        vector, a lag along the tangent, or a step along the normal), jittering or smooth.
    """
    L = toolpath.length
    joints = np.asarray(toolpath.cumulative_length)
    steps = rng.exponential(1.0, ticks) * rng.choice([0.0, 1.0], ticks, p=[0.1, 0.9])
    s = np.concatenate([np.cumsum(steps) / max(steps.sum(), 1e-12) * L, joints])
    s = np.sort(np.clip(s, 0.0, L))
    ref, tangent = points_and_tangents(toolpath, s)
    n = len(s)
    rho = 10.0 ** rng.uniform(-6.0, 0.3)
    kind = rng.integers(0, 4, n)
    u = rng.normal(size=(n, 2))
    u /= np.maximum(np.hypot(*u.T), 1e-300)[:, None]
    normal = np.column_stack([-tangent[:, 1], tangent[:, 0]])
    size = rho * rng.uniform(-1.0, 1.0, n)
    offset = np.where(
        (kind == 0)[:, None],
        u * np.abs(size)[:, None],
        np.where((kind == 1)[:, None], tangent * size[:, None], normal * size[:, None]),
    )
    offset[kind == 3] = 0.0
    if rng.random() < 0.5:  # a smooth tracking error rather than one that jumps from tick to tick
        offset = scipy.signal.lfilter([0.1], [1.0, -0.9], offset, axis=0)
    d = delay_steps
    aligned = np.concatenate([np.repeat(ref[:1], d, axis=0), ref[: n - d]]) if d else ref
    s_aligned = np.concatenate([np.repeat(s[:1], d), s[: n - d]]) if d else s
    return aligned, aligned + offset, s_aligned


SEARCH_SETTINGS = [  # (search_window_mm, max_window_segments): the default, and windows that miss a lot
    (10.0, 32),
    (10.0, 32),
    (0.05, 1),
    (1.0, 4),
    (3.0, 2),
]


def check_program(seed: int) -> None:
    """Run one generated program through the estimator and check every tick."""
    program = random_program(seed)
    tp = program.toolpath()
    rng = np.random.default_rng(10_000_000 + seed)
    d = int(rng.choice([0, 2]))
    aligned, actual, s_aligned = synthetic_run(tp, rng, d)
    window, cap = SEARCH_SETTINGS[seed % len(SEARCH_SETTINGS)]
    est = ContourErrorEstimator(tp, search_window_mm=window, max_window_segments=cap)
    guided = seed % 3 == 0  # some runs centre the window on the reference's path length
    rows = actual.tolist()
    hints = s_aligned.tolist()
    e = np.array([est.update(rows[k], hints[k] if guided else None) for k in range(len(rows))])
    where = f"seed {seed}, window {window} mm / {cap} segments, guided {guided}, d = {d}"

    tracking = np.hypot(*(aligned - actual).T)
    excess = np.abs(e[d:]) - tracking[d:]
    k = int(excess.argmax())
    assert excess[k] <= ROUNDING_MM, (
        f"{where}: |contour| exceeds |tracking| by {excess[k]:.3g} mm at tick {k + d}"
    )

    dist, left = nearest_segment_distances(tp, actual)
    miss = np.abs(np.abs(e) - dist.min(axis=1))
    k = int(miss.argmax())
    assert miss[k] <= ROUNDING_MM, (
        f"{where}: tick {k}: |contour| {abs(e[k]):.9g}, nearest {dist[k].min():.9g} mm"
    )
    # The sign where one segment is nearest by a clear margin, at an interior point, on an open path:
    # positive on the right of travel.
    if not tp.is_closed and dist.shape[1] > 1:
        two = np.partition(dist, 1, axis=1)[:, :2]
        best = dist.argmin(axis=1)
        side = left[np.arange(len(best)), best]
        clear = (two[:, 1] - two[:, 0] > 1e-6) & (np.abs(side) > 1e-7)  # NaN (at an endpoint) is not
        wrong = np.flatnonzero(clear & (np.sign(e) != -np.sign(side)))
        assert wrong.size == 0, f"{where}: wrong sign at ticks {wrong[:5]}"


@pytest.mark.parametrize("chunk", range(CHUNKS))
def test_contour_error_is_bounded_by_tracking_error_on_generated_programs(chunk):
    for seed in range(chunk, N_PROGRAMS, CHUNKS):
        check_program(seed)


def geometric_features(tp: Toolpath) -> set[str]:
    """The cases a path holds, seen on its segments rather than on the generator's word."""
    segs = tp.segments
    found = set()
    if min(g.length for g in segs) < 1e-2:
        found.add("tiny")
    if any(isinstance(g, Arc) and abs(abs(g.sweep) - 2.0 * math.pi) < 1e-9 for g in segs):
        found.add("full_circle")
    for a, b in zip(segs, segs[1:], strict=False):
        cos = float(a.tangent_at(a.length) @ b.tangent_at(0.0))
        if cos < -1.0 + 1e-9:
            found.add("reversal")
        elif isinstance(a, Arc) != isinstance(b, Arc) and cos > 1.0 - 1e-12:
            found.add("tangent")
        elif 1.0 - 1e-3 < cos < 1.0 - 1e-15:
            found.add("near_tangent")
    # A segment passing within 0.2 mm of one two or more before it (crossing, touching, beside).
    cum = np.asarray(tp.cumulative_length)
    f = np.linspace(0.0, 1.0, 9)
    s = (cum[:-1, None] + f * np.diff(cum)[:, None]).ravel()
    owner = np.repeat(np.arange(len(segs)), len(f))
    dist = nearest_segment_distances(tp, points_and_tangents(tp, s)[0])[0]
    earlier = np.arange(len(segs))[None, :] < owner[:, None] - 1
    if np.any(earlier & (dist < 0.2)):
        found.add("revisit")
    return found


def test_generated_programs_cover_every_case():
    counts = dict.fromkeys(FEATURES, 0)
    for seed in range(N_PROGRAMS):
        for f in random_program(seed).features:
            counts[f] += 1
    assert min(counts.values()) >= N_PROGRAMS // 20, counts
    seen = dict.fromkeys(("tiny", "full_circle", "reversal", "tangent", "near_tangent", "revisit"), 0)
    for seed in range(400):
        for f in geometric_features(random_program(seed).toolpath()):
            seen[f] += 1
    assert min(seen.values()) >= 20, seen


# -- the failures of issue #12, in closed form ----------------------------------------------------
def test_leaving_a_full_circle_at_its_start():
    # The letter O: a full circle of radius R about the origin from (R, 0), counter-clockwise, then a
    # rapid straight up from that point. The table runs δ inside, on the left of travel (negative on an
    # open path). Going up at x = R − δ it crosses the circle at y = √(2Rδ − δ²) and the rapid is the
    # nearest from y = 2√(Rδ) on, where √((R − δ)² + y²) − R = δ; below that the circle is, at
    # |√((R − δ)² + y²) − R|. For the first points up the rapid the circle's nearest point is just past
    # the circle's start (path length ≈ y), 2πR behind the tool's place on the path: a window about it
    # need not reach the rapid.
    R, delta, up = 3.0, 0.001, 20.0
    tp = Toolpath((Arc((R, 0.0), (R, 0.0), (0.0, 0.0), ccw=True), Line((R, 0.0), (R, up))))
    est = ContourErrorEstimator(tp)
    for a in np.linspace(0.0, 2.0 * math.pi, 400):
        p = ((R - delta) * math.cos(a), (R - delta) * math.sin(a))
        assert est.update(p) == pytest.approx(-delta, abs=1e-12)
    for y in np.arange(0.0, up - 0.5, 0.01):
        e = est.update((R - delta, y))
        assert abs(e) == pytest.approx(min(delta, abs(math.hypot(R - delta, y) - R)), abs=1e-12), y
        if y > 2.0 * math.sqrt(R * delta):
            assert e == pytest.approx(-delta, abs=1e-12), y


def test_a_stroke_ending_on_an_earlier_stroke_then_a_rapid_away():
    # The letter A's crossbar: a leg up x = 0, a rapid back to (-10, 10), the crossbar along y = 10 that
    # ends on the leg at (0, 10), then a rapid to (15, 0). The tool runs δ below the crossbar (right of
    # travel: +δ), passes over the leg (distance 0: the nearest point is the leg's, 10 mm of path after
    # its start and 34 mm before the rapid's), then runs δ to the right of the rapid. From 1 mm along the
    # rapid the leg is 0.83·t away and the crossbar's end √(t² + δ²): the rapid is the nearest, at δ.
    delta = 0.002
    tp = Toolpath(
        (
            Line((0.0, 0.0), (0.0, 20.0)),
            Line((0.0, 20.0), (-10.0, 10.0)),
            Line((-10.0, 10.0), (0.0, 10.0)),
            Line((0.0, 10.0), (15.0, 0.0)),
        )
    )
    est = ContourErrorEstimator(tp)
    for x in np.linspace(-9.5, -0.01, 200):  # the leg (|x| away) and the rapid back are farther than δ
        assert est.update((x, 10.0 - delta)) == pytest.approx(delta, abs=1e-12)
    assert est.update((0.0, 10.0 - delta)) == pytest.approx(0.0, abs=1e-12)  # on the leg
    u = np.array([15.0, -10.0]) / math.hypot(15.0, 10.0)
    right = np.array([u[1], -u[0]])
    for t in np.arange(1.0, math.hypot(15.0, 10.0) - 0.5, 0.05):
        p = np.array([0.0, 10.0]) + t * u + delta * right
        assert est.update(p) == pytest.approx(delta, abs=1e-12), t


def test_bounded_work_on_a_long_engraving():
    # 60 letters of 20 strokes each, side by side on a line, with rapids between: a point beside the
    # stroke being cut needs only the few segments near it, however long the program.
    rng = np.random.default_rng(7)
    segs = []
    p = (0.0, 0.0)
    for letter in range(60):
        base = 9.0 * letter
        for _ in range(20):
            q = (base + float(rng.uniform(0.0, 6.0)), float(rng.uniform(0.0, 10.0)))
            segs.append(Line(p, q))
            p = q
    tp = Toolpath(tuple(segs))
    est = ContourErrorEstimator(tp)
    s = np.arange(0.0, tp.length, 0.5)
    pts, tangents = tp.points_and_tangents_at(s)
    pts = pts + 0.003 * np.column_stack([tangents[:, 1], -tangents[:, 0]])  # 3 µm to the right
    e = contour_error_of_run(tp, pts)
    assert np.abs(e).max() <= 0.003 + ROUNDING_MM
    est.update(pts[0])
    assert est.evaluations_last_update == len(segs)  # the first update searches the whole path
    for q in pts[1:].tolist():
        est.update(q)
        assert est.evaluations_last_update <= 80, est.evaluations_last_update  # of 1200 segments
    assert est.full_searches == 1
