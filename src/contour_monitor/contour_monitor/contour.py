"""Contour error: signed orthogonal distance from the actual position to the commanded toolpath.

The contour error of Erkorkmaz & Altintas (2001) is the distance from the actual table position to the
commanded *path geometry* (not to the current reference point, which would mix in the tracking lag along
the path). Units: positions in mm, errors in mm (reports convert to µm).

Sign convention
---------------
*Open paths*: positive on the **right** of the direction of travel, negative on the left.

*Closed paths* (end within 1e-6 mm of the start, :attr:`Toolpath.is_closed`): positive **outside**,
negative inside, whatever the direction of travel. The orientation of the path is the sign of its
enclosed area (shoelace formula with the exact area contribution of each arc); for a counter-clockwise
path "outside" is the right of travel, for a clockwise path it is the left. This is exact for simple
(non-self-intersecting) closed paths; for a self-intersecting one, "outside" is taken relative to the
net orientation.

The side of the path is decided at the closest point: on the interior of a line by the cross product with
its tangent, on the interior of an arc by comparing the radius with the arc's radius, and at a vertex (a
joint between segments, where the closest point of the neighbouring segments coincides) by the
*pseudo-normal* of the joint, the bisector of the two segments' normals there. The bisector test is
correct for every point whose closest path point is that vertex (its normal cone spans less than 180°),
so the error is continuous around convex corners (where it follows a circle about the vertex) and
concave ones. Beyond the ends of an open path, the side is that of the extended end tangent; a point
exactly straight ahead counts as on the right (positive).

Exact and bounded work
----------------------
The contour error is the distance to the *whole* path, including ``G0`` rapids (they are ordinary
segments of the toolpath). :class:`ContourErrorEstimator` returns exactly the distance that a search of
every segment would (so ``|contour(k)| <= |r(k - d) - y(k)|`` whenever the reference ``r(k - d)`` lies on
the path), with bounded work per sample:

1. a *local search* evaluates the segments whose path-length interval lies within ``search_window_mm`` of
   a hint (the path length of the previous closest point, or the reference path length when given), at
   most ``max_window_segments`` on each side of the hint segment. Its best distance ``b`` is an upper
   bound of the answer;
2. a *verification* looks up, in a uniform grid of cells built once from the path, every segment that
   passes through a cell meeting the square of half-side ``b`` about the point, and takes any that is
   strictly closer. When ``b`` is small against the cell size (the tracking error against the segment
   length, µm against mm) this is one to four cells; when the square would meet more cells than the path
   has segments, or more than a quarter of the grid, a search of every segment (O(N)) is cheaper and runs
   instead (counted in ``full_searches``).

The first update searches every segment (unless a reference path length is given).

The verification is what keeps the estimator on the path where the path comes back to a place it
passed before (a letter's stroke ending on an earlier stroke, a rapid crossing a cut, a full circle's
end at its start, a pass doubling back): there the previous closest point may lie on the earlier
visit, whose path length is far from the tool's, so the window about it need not contain the segment
the tool is on.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Iterable, Sequence

import numpy as np

from cnc_interpolator.toolpath import Arc, Line, Segment, Toolpath

__all__ = [
    "ContourErrorEstimator",
    "contour_error_of_run",
    "path_orientation",
    "segment_distance",
    "signed_area",
    "signed_contour_error",
]

_TWO_PI = 2.0 * math.pi

# Where the closest point of a segment lies: on its interior, or at one of its endpoints.
_AT_START = -1
_INTERIOR = 0
_AT_END = 1


class _SegmentGeometry:
    """Precomputed geometry of one segment for fast closest-point queries (plain floats, no numpy)."""

    __slots__ = (
        "is_arc",
        "length",
        "ax",
        "ay",
        "bx",
        "by",
        "tx",
        "ty",
        "inv_len",
        "cx",
        "cy",
        "radius",
        "a0",
        "sgn",
        "sweep_abs",
        "start_tangent",
        "end_tangent",
    )

    def __init__(self, segment: Segment) -> None:
        if isinstance(segment, Arc):
            self.is_arc = True
            self.cx, self.cy = float(segment.center[0]), float(segment.center[1])
            self.radius = segment.radius
            self.a0 = segment.start_angle
            sweep = segment.sweep
            self.sgn = 1.0 if sweep > 0.0 else -1.0
            self.sweep_abs = abs(sweep)
            self.length = self.radius * self.sweep_abs
            a1 = self.a0 + sweep
            # Endpoints on the arc itself (the radius is measured at the start, as in Toolpath.point_at).
            self.ax = self.cx + self.radius * math.cos(self.a0)
            self.ay = self.cy + self.radius * math.sin(self.a0)
            self.bx = self.cx + self.radius * math.cos(a1)
            self.by = self.cy + self.radius * math.sin(a1)
            self.start_tangent = (-self.sgn * math.sin(self.a0), self.sgn * math.cos(self.a0))
            self.end_tangent = (-self.sgn * math.sin(a1), self.sgn * math.cos(a1))
            self.tx = self.ty = self.inv_len = 0.0
        elif isinstance(segment, Line):
            self.is_arc = False
            self.ax, self.ay = float(segment.start[0]), float(segment.start[1])
            self.bx, self.by = float(segment.end[0]), float(segment.end[1])
            self.length = math.hypot(self.bx - self.ax, self.by - self.ay)
            if self.length > 0.0:
                self.inv_len = 1.0 / self.length
                self.tx = (self.bx - self.ax) * self.inv_len
                self.ty = (self.by - self.ay) * self.inv_len
            else:
                self.inv_len = 0.0
                self.tx, self.ty = 1.0, 0.0
            self.start_tangent = self.end_tangent = (self.tx, self.ty)
            self.cx = self.cy = self.radius = self.a0 = self.sgn = self.sweep_abs = 0.0
        else:
            raise TypeError(f"unsupported segment type {type(segment).__name__}")

    def closest(self, x: float, y: float) -> tuple[float, float, int, float]:
        """Closest point of the segment to ``(x, y)``.

        Returns
        -------
        distance, s, where, left
            Distance (mm); arc length of the closest point from the segment start (mm); where it lies
            (``_AT_START``, ``_INTERIOR`` or ``_AT_END``); and for an interior point the signed distance,
            positive on the left of travel (0.0 at an endpoint, where the joint decides the side).
        """
        # sqrt(dx² + dy²), not math.hypot: the compiled estimator (contour_monitor.kernels) must give
        # the same bits, and CPython's hypot is its own algorithm, not the C library's that numba calls
        # (they differ in the last bit of 1 value in 200); at mm scale neither over- nor underflows.
        if self.is_arc:
            dx = x - self.cx
            dy = y - self.cy
            r = math.sqrt(dx * dx + dy * dy)
            R = self.radius
            # At the centre every arc point is equally near: take the start angle.
            delta = ((math.atan2(dy, dx) - self.a0) * self.sgn) % _TWO_PI if r > 0.0 else 0.0
            if delta <= self.sweep_abs:
                return abs(r - R), R * delta, _INTERIOR, (R - r) * self.sgn
            # Unswept side: the nearer endpoint.
            ex = x - self.ax
            ey = y - self.ay
            ds = math.sqrt(ex * ex + ey * ey)
            ex = x - self.bx
            ey = y - self.by
            de = math.sqrt(ex * ex + ey * ey)
            if ds <= de:
                return ds, 0.0, _AT_START, 0.0
            return de, self.length, _AT_END, 0.0
        px = x - self.ax
        py = y - self.ay
        along = px * self.tx + py * self.ty
        if along <= 0.0 or self.length == 0.0:
            return math.sqrt(px * px + py * py), 0.0, _AT_START, 0.0
        if along >= self.length:
            ex = x - self.bx
            ey = y - self.by
            return math.sqrt(ex * ex + ey * ey), self.length, _AT_END, 0.0
        left = self.tx * py - self.ty * px
        return abs(left), along, _INTERIOR, left

    def point(self, s: float) -> tuple[float, float]:
        """Point at arc length ``s`` from the segment start (clipped)."""
        s = min(max(s, 0.0), self.length)
        if self.is_arc:
            a = self.a0 + self.sgn * (s / self.radius if self.radius > 0.0 else 0.0)
            return self.cx + self.radius * math.cos(a), self.cy + self.radius * math.sin(a)
        return self.ax + self.tx * s, self.ay + self.ty * s


def segment_distance(segment: Segment, point: Sequence[float]) -> tuple[float, np.ndarray, float]:
    """Distance from a point to a line or arc segment, with the closest point.

    Parameters
    ----------
    segment
        A :class:`~cnc_interpolator.toolpath.Line` or :class:`~cnc_interpolator.toolpath.Arc`.
    point
        ``(x, y)`` in mm.

    Returns
    -------
    distance_mm : float
        Euclidean distance from ``point`` to the closest point of the segment (mm).
    closest_point : numpy.ndarray
        That closest point, shape ``(2,)`` (mm).
    param_s : float
        Arc length of the closest point from the segment start, in ``[0, segment.length]`` (mm).

    Notes
    -----
    For a line the point is projected and clipped to the segment. For an arc the closest point is the
    radial projection when it falls on the swept part, otherwise the nearer endpoint; a full circle has
    no unswept part. For a point at the very centre of an arc every arc point is equally near and the
    start point is returned.
    """
    geom = _SegmentGeometry(segment)
    d, s, where, _ = geom.closest(float(point[0]), float(point[1]))
    if where == _AT_START:
        cp = (geom.ax, geom.ay)
    elif where == _AT_END:
        cp = (geom.bx, geom.by)
    else:
        cp = geom.point(s)
    return d, np.array(cp, dtype=float), s


def signed_area(toolpath: Toolpath) -> float:
    """Signed area enclosed by a path (mm²), positive when it runs counter-clockwise.

    Uses ``½∮(x dy − y dx)`` with the exact integral over each arc. For an open path the closing chord
    from the end back to the start is implied.
    """
    total = 0.0
    for seg in toolpath.segments:
        if isinstance(seg, Arc):
            cx, cy = seg.center
            R = seg.radius
            t0 = seg.start_angle
            t1 = t0 + seg.sweep
            total += R * cx * (math.sin(t1) - math.sin(t0)) - R * cy * (math.cos(t1) - math.cos(t0))
            total += R * R * (t1 - t0)
        else:
            (x0, y0), (x1, y1) = seg.start, seg.end
            total += x0 * y1 - x1 * y0
    (xe, ye), (xs, ys) = toolpath.end, toolpath.start
    total += xe * ys - xs * ye
    return 0.5 * total


def path_orientation(toolpath: Toolpath) -> int:
    """Sign factor that turns "right of travel" into the contour-error sign.

    Returns
    -------
    int
        ``+1`` for an open path or a counter-clockwise closed path, ``-1`` for a clockwise closed path.
        The contour error is ``+distance`` on the right of travel times this factor.
    """
    if toolpath.is_closed and signed_area(toolpath) < 0.0:
        return -1
    return 1


class _PathGeometry:
    """Precomputed segments, cumulative lengths and joint pseudo-normals of a toolpath."""

    def __init__(self, toolpath: Toolpath) -> None:
        self.toolpath = toolpath
        self.segments = [_SegmentGeometry(seg) for seg in toolpath.segments]
        # A segment that repeats an earlier one exactly (a pass run again: a spring pass, a pocket or an
        # engraving cut twice) is the same set of points, at the same distance from any point: searches
        # evaluate only the first of each shape, in order, so a tie still goes to the earliest segment.
        # A lookup then costs the same on the tenth pass as on the first; evaluating every repeat made a
        # program of P passes cost P times more per lookup (a 10-minute pocket took 73 times as long as
        # a 1-minute one).
        first_of_shape: dict[tuple, int] = {}
        self.distinct = tuple(
            j for j, g in enumerate(self.segments) if first_of_shape.setdefault(_shape(g), j) == j
        )
        n = len(self.segments)
        self.n = n
        cum = [0.0]
        for g in self.segments:
            cum.append(cum[-1] + g.length)
        self.cum = cum
        self.length = cum[-1]
        self.closed = toolpath.is_closed
        self.orientation = float(path_orientation(toolpath))
        # Joint j is the start of segment j (j = 0..n); its normal is the bisector of the left normals of
        # the nearest non-degenerate segments on either side (wrapping round on a closed path).
        nondeg = [i for i, g in enumerate(self.segments) if g.length > 0.0] or [0]
        # next_nd[j]: first non-degenerate segment with index >= j; prev_nd[j]: last one with index < j.
        next_nd: list[int | None] = [None] * (n + 1)
        prev_nd: list[int | None] = [None] * (n + 1)
        for j in range(n - 1, -1, -1):
            next_nd[j] = j if self.segments[j].length > 0.0 else next_nd[j + 1]
        for j in range(1, n + 1):
            prev_nd[j] = j - 1 if self.segments[j - 1].length > 0.0 else prev_nd[j - 1]
        normals = []
        for j in range(n + 1):
            out_i, in_i = next_nd[j], prev_nd[j]
            if self.closed:
                out_i = nondeg[0] if out_i is None else out_i
                in_i = nondeg[-1] if in_i is None else in_i
            t_in = self.segments[in_i].end_tangent if in_i is not None else None
            t_out = self.segments[out_i].start_tangent if out_i is not None else None
            if t_in is None:
                t_in = t_out if t_out is not None else self.segments[nondeg[0]].start_tangent
            if t_out is None:
                t_out = t_in
            nx = -(t_in[1] + t_out[1])
            ny = t_in[0] + t_out[0]
            if math.hypot(nx, ny) < 1e-12:  # a cusp (full reversal): fall back on the incoming normal
                nx, ny = -t_in[1], t_in[0]
            normals.append((nx, ny))
        self.joint_normals = normals

    def signed(self, index: int, x: float, y: float, d: float, where: int, left: float) -> float:
        """Signed contour error from a segment's closest-point result."""
        if where == _INTERIOR:
            return -left * self.orientation
        g = self.segments[index]
        if where == _AT_START:
            vx, vy = g.ax, g.ay
            nx, ny = self.joint_normals[index]
        else:
            vx, vy = g.bx, g.by
            nx, ny = self.joint_normals[index + 1]
        if (x - vx) * nx + (y - vy) * ny > 0.0:
            return -d * self.orientation
        return d * self.orientation

    def full_search(self, x: float, y: float) -> tuple[int, float, float, int, float]:
        """Closest segment over the whole path: ``(index, distance, s_local, where, left)``. Only the
        first of segments of one shape is evaluated (:attr:`distinct`): a repeat is at the same distance."""
        best = (0, math.inf, 0.0, _INTERIOR, 0.0)
        segments = self.segments
        for i in self.distinct:
            d, s, where, left = segments[i].closest(x, y)
            if d < best[1]:
                best = (i, d, s, where, left)
        return best


def _shape(g: _SegmentGeometry) -> tuple:
    """What fixes a segment's points and direction: two segments with equal shapes are the same curve."""
    return (g.is_arc, g.ax, g.ay, g.bx, g.by, g.cx, g.cy, g.radius, g.a0, g.sgn, g.sweep_abs)


class _SegmentGrid:
    """Uniform grid of square cells, each listing the segments that pass through it.

    Registration is conservative: a segment is listed in every cell that it meets (and possibly a few
    neighbours), so every segment within distance ``r`` of a point is listed in some cell that meets the
    square of half-side ``r`` about the point (or its first segment of the same shape is). Only occupied
    cells are stored.

    Parameters
    ----------
    segments
        The path's segment geometry.
    distinct
        The indices of the segments to list: the first of each shape (:attr:`_PathGeometry.distinct`).
    min_cells_per_side, max_cells_per_side
        Bounds on the path's extent over the cell size. The upper one bounds the cells a long segment is
        listed in; the lower one keeps a path of a few long segments (the diamond) from being one cell,
        which would make every lookup a search of the whole path.
    """

    def __init__(
        self,
        segments: Sequence[_SegmentGeometry],
        distinct: Sequence[int],
        min_cells_per_side: int = 8,
        max_cells_per_side: int = 1024,
    ) -> None:
        boxes = [_bounding_box(g) for g in segments]
        self.x0_mm = min(b[0] for b in boxes)
        self.y0_mm = min(b[1] for b in boxes)
        x1 = max(b[2] for b in boxes)
        y1 = max(b[3] for b in boxes)
        extent_mm = max(x1 - self.x0_mm, y1 - self.y0_mm)
        # A quarter of the mean segment length: a point near the path then meets the segment it is on
        # and, at a joint, its neighbours, which the window has already evaluated; a segment is listed
        # in about 4·L/mean + 2 cells, so the grid holds about six entries per segment whatever the mix
        # of lengths (a median would let many tiny segments make every long one span thousands of cells).
        # Measured on an engraving program: a quarter to an eighth is the flat optimum of the work.
        total_mm = sum(g.length for g in segments)
        cell_mm = 0.25 * total_mm / len(segments) if total_mm > 0.0 else 1.0
        if extent_mm > 0.0:
            cell_mm = min(max(cell_mm, extent_mm / max_cells_per_side), extent_mm / min_cells_per_side)
        else:
            cell_mm = max(cell_mm, 1.0)
        self.cell_mm = cell_mm
        self.inv_cell = 1.0 / cell_mm
        self.nx = int((x1 - self.x0_mm) * self.inv_cell) + 1
        self.ny = int((y1 - self.y0_mm) * self.inv_cell) + 1
        # Margin for the rounding of the cell arithmetic (mm).
        self._eps_mm = 1e-9 * (1.0 + extent_mm + abs(self.x0_mm) + abs(self.y0_mm))
        self.cells: dict[int, list[int]] = {}
        for j in distinct:  # a repeat of a segment's shape is not listed (_PathGeometry.distinct)
            self._register(j, segments[j])
        #: What a lookup needs, in one tuple (one attribute access on the per-sample path).
        self.lookup = (self.x0_mm, self.y0_mm, self.inv_cell, self.nx, self.ny, self._eps_mm, self.cells)

    def _register_chord(self, j: int, ax: float, ay: float, bx: float, by: float, margin_mm: float) -> None:
        """List segment ``j`` in every cell within Chebyshev distance ``margin_mm`` of the chord a-b."""
        m = margin_mm + self._eps_mm
        if bx < ax:
            ax, ay, bx, by = bx, by, ax, ay
        y_min, y_max = min(ay, by), max(ay, by)
        x0, y0, h, inv, ny, cells = self.x0_mm, self.y0_mm, self.cell_mm, self.inv_cell, self.ny, self.cells
        ix0 = max(math.floor((ax - m - x0) * inv), 0)
        ix1 = min(math.floor((bx + m - x0) * inv), self.nx - 1)
        dx = bx - ax
        slope = (by - ay) / dx if dx > 0.0 else 0.0
        nym = ny - 1
        for ix in range(ix0, ix1 + 1):
            # The y range of the part of the chord whose x lies within the cell's column widened by the
            # margin (conditional expressions, not min/max: this loop is most of the grid's build time).
            if dx > 0.0:
                col_lo = x0 + ix * h - m
                col_hi = col_lo + h + 2.0 * m
                ya = ay + ((ax if ax > col_lo else col_lo) - ax) * slope
                yb = ay + ((bx if bx < col_hi else col_hi) - ax) * slope
                if ya > yb:
                    ya, yb = yb, ya
                ya = y_min if ya < y_min else ya
                yb = y_max if yb > y_max else yb
            else:
                ya, yb = y_min, y_max
            iy0 = math.floor((ya - m - y0) * inv)
            iy1 = math.floor((yb + m - y0) * inv)
            base = ix * ny
            for key in range(base + (iy0 if iy0 > 0 else 0), base + (iy1 if iy1 < nym else nym) + 1):
                lst = cells.get(key)
                if lst is None:
                    cells[key] = [j]
                elif lst[-1] != j:
                    lst.append(j)

    def _register(self, j: int, g: _SegmentGeometry) -> None:
        if not g.is_arc:
            self._register_chord(j, g.ax, g.ay, g.bx, g.by, 0.0)
            return
        R = g.radius
        # Chords whose sagitta is at most a quarter cell: the arc lies within the sagitta of its chords.
        ratio = min(self.cell_mm / (4.0 * R), 1.0) if R > 0.0 else 1.0
        step = min(2.0 * math.acos(1.0 - ratio), 0.5 * math.pi)
        pieces = max(math.ceil(g.sweep_abs / step), 1)
        dphi = g.sweep_abs / pieces
        sagitta_mm = R * (1.0 - math.cos(0.5 * dphi))
        px, py = g.ax, g.ay
        for i in range(1, pieces + 1):
            a = g.a0 + g.sgn * dphi * i
            qx, qy = g.cx + R * math.cos(a), g.cy + R * math.sin(a)
            self._register_chord(j, px, py, qx, qy, sagitta_mm)
            px, py = qx, qy

    def segments_near(self, x: float, y: float, r: float, max_cells: int) -> Iterable[int] | None:
        """Segments listed in the cells that meet the square of half-side ``r`` (mm) about ``(x, y)``.

        Returns None when that square meets more than ``max_cells`` cells or more than a quarter of the
        grid (the caller then searches every segment, which is cheaper: most of them are candidates). A
        segment listed in several of the cells appears once.
        """
        r += self._eps_mm
        inv = self.inv_cell
        nx, ny = self.nx, self.ny
        # Inlined cell_range: this runs on every sample. int() floors the non-negative values.
        fx0 = (x - r - self.x0_mm) * inv
        fx1 = (x + r - self.x0_mm) * inv
        fy0 = (y - r - self.y0_mm) * inv
        fy1 = (y + r - self.y0_mm) * inv
        if fx1 < 0.0 or fy1 < 0.0:
            return []
        ix0 = int(fx0) if fx0 > 0.0 else 0
        iy0 = int(fy0) if fy0 > 0.0 else 0
        ix1 = min(int(fx1), nx - 1)
        iy1 = min(int(fy1), ny - 1)
        if ix0 > ix1 or iy0 > iy1:
            return []
        cells = self.cells
        if ix0 == ix1 and iy0 == iy1:
            return cells.get(ix0 * ny + iy0, ())
        cols = ix1 - ix0 + 1
        rows = iy1 - iy0 + 1
        if cols * rows > max_cells or 4 * cols * rows > nx * ny:
            return None
        found: dict[int, None] = {}
        for ix in range(ix0, ix1 + 1):
            base = ix * ny
            for iy in range(iy0, iy1 + 1):
                lst = cells.get(base + iy)
                if lst:
                    found.update(dict.fromkeys(lst))
        return found


def _bounding_box(g: _SegmentGeometry) -> tuple[float, float, float, float]:
    """``(x_min, y_min, x_max, y_max)`` of a segment (mm); an arc's is its circle's, a superset."""
    if g.is_arc:
        return g.cx - g.radius, g.cy - g.radius, g.cx + g.radius, g.cy + g.radius
    return min(g.ax, g.bx), min(g.ay, g.by), max(g.ax, g.bx), max(g.ay, g.by)


def signed_contour_error(toolpath: Toolpath, point: Sequence[float]) -> float:
    """Signed contour error of one point against a whole toolpath, by full search (O(N) segments).

    Parameters
    ----------
    toolpath
        The commanded path (mm).
    point
        Actual position ``(x, y)`` (mm).

    Returns
    -------
    float
        Orthogonal distance to the path (mm); sign as in the module docstring (positive outside a closed
        path, positive on the right of travel on an open one).

    Notes
    -----
    Rebuilds the path geometry on every call: for a stream of samples use
    :class:`ContourErrorEstimator`.
    """
    geo = _PathGeometry(toolpath)
    x, y = float(point[0]), float(point[1])
    i, d, _, where, left = geo.full_search(x, y)
    return geo.signed(i, x, y, d, where, left)


class ContourErrorEstimator:
    """Incremental signed contour error, one sample at a time, exact with bounded work per sample.

    Parameters
    ----------
    toolpath
        The commanded path (mm).
    search_window_mm
        Half-width, in path length, of the window of segments searched around the hint before the grid
        verification. The answer does not depend on it (the verification makes it exact); the work does:
        a window that covers the motion between two samples plus the lag of the actual position behind
        the hint usually finds the closest segment itself. Default 10 mm: 0.17 mm per 1 ms sample at the
        paper's 170 mm/s.
    max_window_segments
        Cap on the number of segments evaluated on each side of the hint segment, so that the work per
        sample stays bounded even on paths made of very short segments.

    Attributes
    ----------
    last_s_mm : float
        Path length of the last closest point (the hint for the next update).
    last_segment_index : int
        Segment holding the last closest point.
    evaluations_last_update : int
        Segment evaluations spent by the last update, window and verification (a full search counts every
        segment).
    total_evaluations, full_searches : int
        Counters for diagnostics and tests.

    Notes
    -----
    See the module docstring for the sign convention and the search.
    """

    def __init__(
        self,
        toolpath: Toolpath,
        search_window_mm: float = 10.0,
        max_window_segments: int = 32,
    ) -> None:
        if not search_window_mm > 0.0:
            raise ValueError("search_window_mm must be positive")
        if max_window_segments < 1:
            raise ValueError("max_window_segments must be at least 1")
        self.toolpath = toolpath
        self.search_window_mm = float(search_window_mm)
        self.max_window_segments = int(max_window_segments)
        self._geo = _PathGeometry(toolpath)
        # The two sides the window search walks: (step, the index one past the path's end that way, the
        # index a closed path continues at).
        self._sides = ((1, self._geo.n, 0), (-1, -1, self._geo.n - 1))
        # Only needed when the window can miss a segment; a path this short is searched whole.
        self._grid = _SegmentGrid(self._geo.segments, self._geo.distinct) if self._geo.n > 1 else None
        self.reset()

    def reset(self) -> None:
        """Forget the hint and the counters (the next update searches the whole path)."""
        self.last_s_mm = 0.0
        self.last_segment_index = 0
        self._initialised = False
        self.evaluations_last_update = 0
        self.total_evaluations = 0
        self.full_searches = 0
        # The segments of the last looked-up cell outside the last window, keyed by (cell, first, span).
        self._outside_key: tuple[int, int, int] | None = None
        self._outside: tuple[int, ...] = ()

    @property
    def closest_point(self) -> np.ndarray:
        """The last closest point on the path (mm), shape ``(2,)``."""
        g = self._geo.segments[self.last_segment_index]
        local = self.last_s_mm - self._geo.cum[self.last_segment_index]
        return np.array(g.point(local), dtype=float)

    def _locate(self, s: float) -> tuple[int, float]:
        geo = self._geo
        if geo.closed and geo.length > 0.0:
            s %= geo.length
        else:
            s = min(max(s, 0.0), geo.length)
        i = bisect.bisect_right(geo.cum, s) - 1
        return min(max(i, 0), geo.n - 1), s

    def update(self, actual_xy_mm: Sequence[float], reference_s_mm: float | None = None) -> float:
        """Signed contour error of one actual position.

        Parameters
        ----------
        actual_xy_mm
            Actual table position ``(x, y)`` (mm); extra elements are ignored.
        reference_s_mm
            Optional path length (mm) of the current reference point. When given it centres the search
            window (a closed path wraps it round); otherwise the window is centred on the previous
            closest point. Either way the result is the distance to the closest segment of the path.

        Returns
        -------
        float
            Signed contour error (mm): positive outside a closed path (right of travel on an open one).
        """
        geo = self._geo
        x = float(actual_xy_mm[0])
        y = float(actual_xy_mm[1])
        if reference_s_mm is not None:
            i0, s_hint = self._locate(float(reference_s_mm))
        elif self._initialised:
            i0, s_hint = self.last_segment_index, self.last_s_mm
        else:
            i0 = -1
            s_hint = 0.0
        if i0 < 0:
            best = geo.full_search(x, y)
            evals = len(geo.distinct)
            self.full_searches += 1
        else:
            best, evals, first = self._local_search(i0, s_hint, x, y)
            if evals < geo.n and best[1] > 0.0:
                best, evals = self._verify(x, y, best, evals, first)
        i, d, s_local, where, left = best
        err = geo.signed(i, x, y, d, where, left)
        self._initialised = True
        self.last_segment_index = i
        self.last_s_mm = geo.cum[i] + s_local
        self.evaluations_last_update = evals
        self.total_evaluations += evals
        return err

    def _verify(
        self, x: float, y: float, best: tuple[int, float, float, int, float], evals: int, first: int
    ) -> tuple[tuple[int, float, float, int, float], int]:
        """Replace the window's best by any segment strictly closer, found through the grid.

        The window covered the ``evals`` consecutive segments from ``first`` (wrapping round on a closed
        path); those are not evaluated again.
        """
        geo = self._geo
        n = geo.n
        span = evals
        grid = self._grid
        x0, y0, inv, nx, ny, eps, cells = grid.lookup
        # The usual case, inlined (it runs on every sample): the square lies inside one cell of the grid.
        r = (best[1] + eps) * inv
        fx = (x - x0) * inv
        fy = (y - y0) * inv
        ix = int(fx)
        iy = int(fy)
        if (
            fx >= 0.0
            and ix < nx
            and fy >= 0.0
            and iy < ny
            and r < fx - ix < 1.0 - r
            and r < fy - iy < 1.0 - r
        ):
            # Consecutive samples mostly stay in one cell with one window: keep what lies outside it.
            key = (ix * ny + iy, first, span)
            if key == self._outside_key:
                outside = self._outside
            else:
                outside = tuple(j for j in cells.get(key[0], ()) if (j - first) % n >= span)
                self._outside_key = key
                self._outside = outside
        else:
            near = grid.segments_near(x, y, best[1], n)
            if near is None:
                self.full_searches += 1
                full = geo.full_search(x, y)
                # On a tie keep the window's segment, as the grid does: the hint stays where it was.
                return (full if full[1] < best[1] else best), evals + len(geo.distinct)
            outside = [j for j in near if (j - first) % n >= span]
        segs = geo.segments
        for j in outside:
            d, s, where, left = segs[j].closest(x, y)
            evals += 1
            if d < best[1]:
                best = (j, d, s, where, left)
        return best, evals

    def _local_search(
        self, i0: int, s_hint: float, x: float, y: float
    ) -> tuple[tuple[int, float, float, int, float], int, int]:
        """Search the segments within the window around segment ``i0``: ahead of it, then behind it.

        A per-tick hot path (every update of the monitor and of the engine's metrics): one loop walks
        both sides on locals, each side described by :attr:`_sides` (step, the index past the path's end
        that way, and where a closed path continues), rather than through a helper per side, which would
        cost a call and a tuple per segment evaluated. A side whose first segment already lies outside
        the window (most samples, on segments longer than the window) is passed over at once.

        Returns
        -------
        best, evaluations, first
            The closest segment found ``(index, distance, s_local, where, left)``, the number of segments
            evaluated, and the index of the first of them: they are consecutive from there (wrapping round
            on a closed path).
        """
        geo = self._geo
        segs = geo.segments
        d, s, where, left = segs[i0].closest(x, y)
        best = (i0, d, s, where, left)
        n = geo.n
        if n == 1:
            return best, 1, i0
        cum = geo.cum
        window = self.search_window_mm
        evals = 1
        for step, edge, wrap in self._sides:
            # Ahead: segments whose start lies within the window; behind: those whose end does.
            gap = cum[i0 + 1] - s_hint if step > 0 else s_hint - cum[i0]
            j = i0
            if gap > window:
                continue
            cap = self.max_window_segments
            closed = geo.closed
            k = 0
            while evals < n:
                nj = j + step
                if nj == edge:
                    if not closed:
                        break
                    nj = wrap
                if gap > window or k >= cap:
                    break
                j = nj
                k += 1
                d, s, where, left = segs[j].closest(x, y)
                evals += 1
                if d < best[1]:
                    best = (j, d, s, where, left)
                gap += segs[j].length
        return best, evals, j


def contour_error_of_run(
    toolpath: Toolpath,
    actual_xy_mm: np.ndarray,
    reference_s_mm: np.ndarray | None = None,
    search_window_mm: float = 10.0,
) -> np.ndarray:
    """Signed contour error of a whole run, sample by sample, with :class:`ContourErrorEstimator`.

    Parameters
    ----------
    toolpath
        The commanded path (mm).
    actual_xy_mm
        Actual positions, shape ``(n, 2)`` (or ``(n, k)`` with x, y first), mm, in time order.
    reference_s_mm
        Optional reference path length per sample, shape ``(n,)`` (mm), to guide the search.
    search_window_mm
        Passed to :class:`ContourErrorEstimator`.

    Returns
    -------
    numpy.ndarray
        Signed contour error per sample, shape ``(n,)`` (mm).
    """
    pts = np.asarray(actual_xy_mm, dtype=float)
    if pts.ndim != 2 or pts.shape[1] < 2:
        raise ValueError(f"actual_xy_mm must have shape (n, 2), got {pts.shape}")
    est = ContourErrorEstimator(toolpath, search_window_mm=search_window_mm)
    out = np.empty(len(pts))
    xs = pts[:, 0].tolist()
    ys = pts[:, 1].tolist()
    if reference_s_mm is None:
        for k in range(len(pts)):
            out[k] = est.update((xs[k], ys[k]))
    else:
        ref = np.asarray(reference_s_mm, dtype=float).tolist()
        if len(ref) != len(pts):
            raise ValueError("reference_s_mm must have one entry per sample")
        for k in range(len(pts)):
            out[k] = est.update((xs[k], ys[k]), ref[k])
    return out
