"""Toolpath geometry: straight lines and circular arcs in the XY plane, and in (x, y, z) on a machine with z.

The paper's machine moves X and Y: its paths are :class:`Line` and :class:`Arc` segments of 2-D points.
A machine with axis z follows a path of :class:`Line3` and :class:`Helix` segments of (x, y, z) points
(``Toolpath.dimension`` is 3), so that ``Z`` plunges, helical ``G2``/``G3`` and arcs in ``G18``/``G19``
are ordinary segments; one path never mixes the two kinds.

Positions are in millimetres, as in the paper and in G-code. A :class:`Toolpath` is an ordered list of
segments, each starting where the previous one ends. The two experiment paths of Section 5 of
Erkorkmaz & Altintas (2001) are built in: :func:`paper_circle` and :func:`paper_diamond`, both starting
at the bottom of the path and running counter-clockwise.

The geometry here is shared by the interpolator (arc length, points and tangents along the path) and by
the contour-error monitor (distance from a point to each segment), so that both judge the same path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

#: Relative tolerance on segment continuity, in mm.
CONTINUITY_TOLERANCE_MM = 1e-9


@dataclass(frozen=True)
class Line:
    """A straight segment from ``start`` to ``end`` (mm)."""

    start: tuple[float, float]
    end: tuple[float, float]

    @property
    def length(self) -> float:
        """Length in mm."""
        return math.hypot(self.end[0] - self.start[0], self.end[1] - self.start[1])

    def point_at(self, s: float) -> np.ndarray:
        """Point at arc length ``s`` (mm) from the start, clipped to the segment."""
        L = self.length
        t = 0.0 if L == 0.0 else min(max(s / L, 0.0), 1.0)
        return np.array(
            [
                self.start[0] + t * (self.end[0] - self.start[0]),
                self.start[1] + t * (self.end[1] - self.start[1]),
            ]
        )

    def tangent_at(self, s: float) -> np.ndarray:
        """Unit tangent (direction of travel); constant along a line."""
        L = self.length
        if L == 0.0:
            return np.array([1.0, 0.0])
        return np.array([(self.end[0] - self.start[0]) / L, (self.end[1] - self.start[1]) / L])


@dataclass(frozen=True)
class Arc:
    """A circular arc from ``start`` to ``end`` about ``center`` (mm).

    ``ccw`` is True for a counter-clockwise arc (G3) and False for clockwise (G2). An arc whose end
    equals its start is a full circle.
    """

    start: tuple[float, float]
    end: tuple[float, float]
    center: tuple[float, float]
    ccw: bool

    @property
    def radius(self) -> float:
        """Radius in mm, measured at the start point."""
        return math.hypot(self.start[0] - self.center[0], self.start[1] - self.center[1])

    @property
    def start_angle(self) -> float:
        """Polar angle of the start point about the centre (rad)."""
        return math.atan2(self.start[1] - self.center[1], self.start[0] - self.center[0])

    @property
    def sweep(self) -> float:
        """Signed swept angle (rad): positive counter-clockwise, magnitude in (0, 2π]."""
        a0 = self.start_angle
        a1 = math.atan2(self.end[1] - self.center[1], self.end[0] - self.center[0])
        if self.ccw:
            d = (a1 - a0) % (2.0 * math.pi)
            return d if d > 1e-12 else 2.0 * math.pi
        d = (a0 - a1) % (2.0 * math.pi)
        return -(d if d > 1e-12 else 2.0 * math.pi)

    @property
    def length(self) -> float:
        """Arc length in mm."""
        return self.radius * abs(self.sweep)

    def _angle_at(self, s: float) -> float:
        L = self.length
        t = 0.0 if L == 0.0 else min(max(s / L, 0.0), 1.0)
        return self.start_angle + t * self.sweep

    def point_at(self, s: float) -> np.ndarray:
        """Point at arc length ``s`` (mm) from the start, clipped to the segment."""
        a = self._angle_at(s)
        r = self.radius
        return np.array([self.center[0] + r * math.cos(a), self.center[1] + r * math.sin(a)])

    def tangent_at(self, s: float) -> np.ndarray:
        """Unit tangent in the direction of travel."""
        a = self._angle_at(s)
        sign = 1.0 if self.ccw else -1.0
        return np.array([-sign * math.sin(a), sign * math.cos(a)])


@dataclass(frozen=True)
class Line3:
    """A straight segment from ``start`` to ``end`` in (x, y, z) (mm): a move of a machine with axis z."""

    start: tuple[float, float, float]
    end: tuple[float, float, float]

    @property
    def length(self) -> float:
        """Length in mm."""
        return math.dist(self.start, self.end)

    def points_and_tangents(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Points and unit tangents at fractions ``u`` in [0, 1] of the segment, shape ``(len(u), 3)``."""
        a, b = np.array(self.start), np.array(self.end)
        L = self.length
        t = (b - a) / L if L > 0.0 else np.array([1.0, 0.0, 0.0])
        return a + u[:, None] * (b - a), np.broadcast_to(t, (len(u), 3))

    def point_at(self, s: float) -> np.ndarray:
        """Point at arc length ``s`` (mm) from the start, clipped to the segment."""
        L = self.length
        return self.points_and_tangents(np.array([0.0 if L == 0.0 else min(max(s / L, 0.0), 1.0)]))[0][0]

    def tangent_at(self, s: float) -> np.ndarray:
        """Unit tangent (direction of travel); constant along a line."""
        return self.points_and_tangents(np.zeros(1))[1][0].copy()


@dataclass(frozen=True)
class Helix:
    """A circular arc in a coordinate plane of (x, y, z), the normal axis moving in proportion to the angle.

    ``G2``/``G3`` on a machine with axis z: in ``G17`` with a ``Z`` word it is a helix, in ``G18``/``G19``
    an arc (or helix) in the ZX / YZ plane. ``plane`` holds the axis indices ``(a, b, n)``: the arc turns
    from ``a`` towards ``b`` when ``ccw`` (as :class:`Arc` in XY), ``n`` is the normal axis. ``center``
    is the centre in the plane (its ``n`` coordinate is not used). An arc whose end equals its start in
    the plane is a full turn.
    """

    start: tuple[float, float, float]
    end: tuple[float, float, float]
    center: tuple[float, float, float]
    ccw: bool
    plane: tuple[int, int, int] = (0, 1, 2)

    def plane_arc(self) -> Arc:
        """The segment seen along its normal axis: the arc in its plane's (a, b) coordinates."""
        a, b, _ = self.plane
        s, e, c = self.start, self.end, self.center
        return Arc((s[a], s[b]), (e[a], e[b]), (c[a], c[b]), self.ccw)

    @property
    def rise_mm(self) -> float:
        """Travel of the normal axis over the segment (mm); the pitch per turn is ``2π rise / |sweep|``."""
        n = self.plane[2]
        return self.end[n] - self.start[n]

    @property
    def length(self) -> float:
        """Length in mm: ``sqrt((R·|sweep|)^2 + rise^2)``."""
        return math.hypot(self.plane_arc().length, self.rise_mm)

    def points_and_tangents(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Points and unit tangents at fractions ``u`` in [0, 1] of the segment, shape ``(len(u), 3)``."""
        arc = self.plane_arc()
        a, b, n = self.plane
        r, sweep, rise, L = arc.radius, arc.sweep, self.rise_mm, self.length
        ang = arc.start_angle + u * sweep
        c, sn = np.cos(ang), np.sin(ang)
        points = np.empty((len(u), 3))
        tangents = np.empty((len(u), 3))
        points[:, a] = arc.center[0] + r * c
        points[:, b] = arc.center[1] + r * sn
        points[:, n] = self.start[n] + u * rise
        # d/ds of the point: the angle advances by sweep / L per mm of path, the normal axis by rise / L.
        tangents[:, a] = -r * sweep * sn / L
        tangents[:, b] = r * sweep * c / L
        tangents[:, n] = rise / L
        return points, tangents

    def point_at(self, s: float) -> np.ndarray:
        """Point at arc length ``s`` (mm) from the start, clipped to the segment."""
        L = self.length
        return self.points_and_tangents(np.array([0.0 if L == 0.0 else min(max(s / L, 0.0), 1.0)]))[0][0]

    def tangent_at(self, s: float) -> np.ndarray:
        """Unit tangent in the direction of travel."""
        L = self.length
        return self.points_and_tangents(np.array([0.0 if L == 0.0 else min(max(s / L, 0.0), 1.0)]))[1][0]


Segment = Line | Arc | Line3 | Helix


@dataclass(frozen=True)
class Toolpath:
    """An ordered, continuous sequence of segments (mm).

    Parameters
    ----------
    segments
        Lines and arcs; each must start where the previous one ends.
    name
        A label for reports (``"circle"``, ``"diamond"`` or a file name).
    """

    segments: tuple[Segment, ...]
    name: str = "path"
    cumulative_length: tuple[float, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not self.segments:
            raise ValueError("a toolpath needs at least one segment")
        for i in range(1, len(self.segments)):
            a, b = self.segments[i - 1].end, self.segments[i].start
            if math.dist(a, b) > CONTINUITY_TOLERANCE_MM * max(1.0, sum(abs(v) for v in a)):
                raise ValueError(f"segment {i} starts at {b}, not where segment {i - 1} ends ({a})")
        total = 0.0
        cum = []
        for seg in self.segments:
            cum.append(total)
            total += seg.length
        cum.append(total)
        object.__setattr__(self, "cumulative_length", tuple(cum))

    @property
    def dimension(self) -> int:
        """2 for a path in XY (the paper's machine), 3 for one in (x, y, z)."""
        return len(self.segments[0].start)

    @property
    def length(self) -> float:
        """Total path length in mm."""
        return self.cumulative_length[-1]

    @property
    def start(self) -> tuple[float, float]:
        return self.segments[0].start

    @property
    def end(self) -> tuple[float, float]:
        return self.segments[-1].end

    @property
    def is_closed(self) -> bool:
        """True when the path ends where it starts."""
        return math.dist(self.end, self.start) < 1e-6

    def locate(self, s: float) -> tuple[int, float]:
        """Segment index and arc length within it for path arc length ``s`` (mm), clipped to the path."""
        s = min(max(s, 0.0), self.length)
        idx = int(np.searchsorted(self.cumulative_length, s, side="right")) - 1
        idx = min(max(idx, 0), len(self.segments) - 1)
        return idx, s - self.cumulative_length[idx]

    def point_at(self, s: float) -> np.ndarray:
        """Point (mm) at path arc length ``s`` (mm)."""
        i, local = self.locate(s)
        return self.segments[i].point_at(local)

    def tangent_at(self, s: float) -> np.ndarray:
        """Unit tangent at path arc length ``s`` (mm)."""
        i, local = self.locate(s)
        return self.segments[i].tangent_at(local)

    def points_and_tangents_at(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Vectorised :meth:`point_at` and :meth:`tangent_at`.

        Parameters
        ----------
        s
            Path arc lengths (mm), any shape; clipped to ``[0, length]``.

        Returns
        -------
        points, tangents
            Arrays of shape ``s.shape + (dimension,)``: points (mm) and unit tangents (direction of travel).
        """
        s_arr = np.clip(np.asarray(s, dtype=float), 0.0, self.length)
        flat = s_arr.ravel()
        cum = np.asarray(self.cumulative_length)
        idx = np.clip(np.searchsorted(cum, flat, side="right") - 1, 0, len(self.segments) - 1)
        dim = self.dimension
        points = np.empty((flat.size, dim))
        tangents = np.empty((flat.size, dim))
        for i, mask in indices_by_group(idx, len(self.segments)):
            seg = self.segments[i]
            L = seg.length
            u = np.zeros(len(mask)) if L == 0.0 else np.clip((flat[mask] - cum[i]) / L, 0.0, 1.0)
            if dim == 3:
                points[mask], tangents[mask] = seg.points_and_tangents(u)
            elif isinstance(seg, Line):
                d = np.array(seg.end) - np.array(seg.start)
                points[mask] = np.array(seg.start) + u[:, None] * d
                tangents[mask] = seg.tangent_at(0.0)
            else:
                ang = seg.start_angle + u * seg.sweep
                r = seg.radius
                c, sn = np.cos(ang), np.sin(ang)
                points[mask, 0] = seg.center[0] + r * c
                points[mask, 1] = seg.center[1] + r * sn
                sign = 1.0 if seg.ccw else -1.0
                tangents[mask, 0] = -sign * sn
                tangents[mask, 1] = sign * c
        shape = s_arr.shape + (dim,)
        return points.reshape(shape), tangents.reshape(shape)


def indices_by_group(group: np.ndarray, groups: int) -> list[tuple[int, np.ndarray]]:
    """``(g, the indices i with group[i] == g, in increasing order)`` for every non-empty g of
    ``range(groups)``: the elements a mask ``group == g`` selects, from one stable sort. A mask per
    group cost groups × elements comparisons (12 s of a 10-minute pocket's 18 in the toolpath's
    sampling, 1 800 segments × 730 000 ticks)."""
    order = np.argsort(group, kind="stable")
    bounds = np.searchsorted(group[order], np.arange(groups + 1))
    return [(g, order[bounds[g] : bounds[g + 1]]) for g in range(groups) if bounds[g] < bounds[g + 1]]


def turn_angle_deg(t0: np.ndarray, t1: np.ndarray) -> float:
    """Angle (degrees, in [0, 180]) between two unit tangents of 2 or 3 components: how far a join turns."""
    if len(t0) == 2:
        cross = t0[0] * t1[1] - t0[1] * t1[0]
        dot = t0[0] * t1[0] + t0[1] * t1[1]
    else:
        cross = math.hypot(
            t0[1] * t1[2] - t0[2] * t1[1], t0[2] * t1[0] - t0[0] * t1[2], t0[0] * t1[1] - t0[1] * t1[0]
        )
        dot = t0[0] * t1[0] + t0[1] * t1[1] + t0[2] * t1[2]
    return math.degrees(math.atan2(abs(cross), dot))


#: Section 5: circle radius (mm).
PAPER_CIRCLE_RADIUS_MM = 35.0
#: Section 5: diamond side length (mm); 49.497 mm = 35·√2 mm, so the diamond's vertices lie on that circle.
PAPER_DIAMOND_SIDE_MM = 49.497


def paper_circle(
    radius_mm: float = PAPER_CIRCLE_RADIUS_MM, center: tuple[float, float] = (0.0, 0.0)
) -> Toolpath:
    """The circle of Section 5: starts at the bottom, one full turn counter-clockwise."""
    bottom = (center[0], center[1] - radius_mm)
    return Toolpath((Arc(bottom, bottom, center, ccw=True),), name="circle")


def paper_diamond(
    side_mm: float = PAPER_DIAMOND_SIDE_MM, center: tuple[float, float] = (0.0, 0.0)
) -> Toolpath:
    """The diamond of Section 5: a square turned 45°, starting at the bottom vertex, counter-clockwise."""
    h = side_mm / math.sqrt(2.0)
    cx, cy = center
    bottom, right, top, left = (cx, cy - h), (cx + h, cy), (cx, cy + h), (cx - h, cy)
    return Toolpath(
        (Line(bottom, right), Line(right, top), Line(top, left), Line(left, bottom)),
        name="diamond",
    )


#: The paths of Section 5 by the names the command line, the parameters and the reports use.
PAPER_PATHS = {"circle": paper_circle, "diamond": paper_diamond}
