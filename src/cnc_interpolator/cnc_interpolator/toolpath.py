"""Toolpath geometry: straight lines and circular arcs in the XY plane.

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


Segment = Line | Arc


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
            if math.hypot(a[0] - b[0], a[1] - b[1]) > CONTINUITY_TOLERANCE_MM * max(
                1.0, abs(a[0]) + abs(a[1])
            ):
                raise ValueError(f"segment {i} starts at {b}, not where segment {i - 1} ends ({a})")
        total = 0.0
        cum = []
        for seg in self.segments:
            cum.append(total)
            total += seg.length
        cum.append(total)
        object.__setattr__(self, "cumulative_length", tuple(cum))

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
        return math.hypot(self.end[0] - self.start[0], self.end[1] - self.start[1]) < 1e-6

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
            Arrays of shape ``s.shape + (2,)``: points (mm) and unit tangents (direction of travel).
        """
        s_arr = np.clip(np.asarray(s, dtype=float), 0.0, self.length)
        flat = s_arr.ravel()
        cum = np.asarray(self.cumulative_length)
        idx = np.clip(np.searchsorted(cum, flat, side="right") - 1, 0, len(self.segments) - 1)
        points = np.empty((flat.size, 2))
        tangents = np.empty((flat.size, 2))
        for i, seg in enumerate(self.segments):
            mask = idx == i
            if not np.any(mask):
                continue
            L = seg.length
            u = np.zeros(int(mask.sum())) if L == 0.0 else np.clip((flat[mask] - cum[i]) / L, 0.0, 1.0)
            if isinstance(seg, Line):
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
        shape = s_arr.shape + (2,)
        return points.reshape(shape), tangents.reshape(shape)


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
