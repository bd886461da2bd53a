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

Bounded work
------------
:class:`ContourErrorEstimator` evaluates only the segments whose path-length interval lies within
``search_window_mm`` of a hint (the path length of the previous closest point, or the reference path
length when given), at most ``max_window_segments`` on each side of the hint segment. A full search of
every segment (O(N)) runs on the first update (unless a reference path length is given), and as a
fallback when the local result is suspect (the closest point sits on the outer edge of the searched
range, or lies farther than ``search_window_mm`` from the path); fallbacks are rate-limited to at most
one per ``full_search_interval`` updates, so the amortised cost per sample stays bounded.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence

import numpy as np

from cnc_interpolator.toolpath import Arc, Line, Segment, Toolpath
from contour_monitor.statistics import RunningStatistics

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
        if self.is_arc:
            dx = x - self.cx
            dy = y - self.cy
            r = math.hypot(dx, dy)
            R = self.radius
            # At the centre every arc point is equally near: take the start angle.
            delta = ((math.atan2(dy, dx) - self.a0) * self.sgn) % _TWO_PI if r > 0.0 else 0.0
            if delta <= self.sweep_abs:
                return abs(r - R), R * delta, _INTERIOR, (R - r) * self.sgn
            # Unswept side: the nearer endpoint.
            ds = math.hypot(x - self.ax, y - self.ay)
            de = math.hypot(x - self.bx, y - self.by)
            if ds <= de:
                return ds, 0.0, _AT_START, 0.0
            return de, self.length, _AT_END, 0.0
        px = x - self.ax
        py = y - self.ay
        along = px * self.tx + py * self.ty
        if along <= 0.0 or self.length == 0.0:
            return math.hypot(px, py), 0.0, _AT_START, 0.0
        if along >= self.length:
            return math.hypot(x - self.bx, y - self.by), self.length, _AT_END, 0.0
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
        """Closest segment over the whole path: ``(index, distance, s_local, where, left)``."""
        best = (0, math.inf, 0.0, _INTERIOR, 0.0)
        for i, g in enumerate(self.segments):
            d, s, where, left = g.closest(x, y)
            if d < best[1]:
                best = (i, d, s, where, left)
        return best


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
    """Incremental signed contour error, one sample at a time, with bounded work per sample.

    Parameters
    ----------
    toolpath
        The commanded path (mm).
    search_window_mm
        Half-width, in path length, of the window of segments searched around the hint. It must cover
        the motion between two samples plus the lag of the actual position behind the hint (the
        reference path length, when given, leads the actual position by the tracking lag and by the
        ZPETC preview delay). Default 10 mm: 0.17 mm per 1 ms sample at the paper's 170 mm/s.
    max_window_segments
        Cap on the number of segments evaluated on each side of the hint segment, so that the work per
        sample stays bounded even on paths made of very short segments.
    full_search_interval
        Minimum number of updates between two fallback full searches (the first update's search does not
        count against it).

    Attributes
    ----------
    statistics : RunningStatistics
        Statistics of every returned error (mm).
    last_error_mm : float
        The last returned error (NaN before the first update).
    last_s_mm : float
        Path length of the last closest point (the hint for the next update).
    last_segment_index : int
        Segment holding the last closest point.
    evaluations_last_update : int
        Segment evaluations spent by the last update (a full search counts every segment).
    total_evaluations, updates, full_searches : int
        Counters for diagnostics and tests.

    Notes
    -----
    See the module docstring for the sign convention and the search policy.
    """

    def __init__(
        self,
        toolpath: Toolpath,
        search_window_mm: float = 10.0,
        max_window_segments: int = 32,
        full_search_interval: int = 100,
    ) -> None:
        if not search_window_mm > 0.0:
            raise ValueError("search_window_mm must be positive")
        if max_window_segments < 1:
            raise ValueError("max_window_segments must be at least 1")
        self.toolpath = toolpath
        self.search_window_mm = float(search_window_mm)
        self.max_window_segments = int(max_window_segments)
        self.full_search_interval = int(full_search_interval)
        self._geo = _PathGeometry(toolpath)
        self.statistics = RunningStatistics()
        self.reset()

    def reset(self) -> None:
        """Forget the hint, the counters and the statistics (the next update searches the whole path)."""
        self.statistics.reset()
        self.last_error_mm = math.nan
        self.last_s_mm = 0.0
        self.last_segment_index = 0
        self._last_where = _INTERIOR
        self._initialised = False
        self._since_full = 0
        self.evaluations_last_update = 0
        self.total_evaluations = 0
        self.updates = 0
        self.full_searches = 0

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
            closest point.

        Returns
        -------
        float
            Signed contour error (mm): positive outside a closed path (right of travel on an open one).
        """
        geo = self._geo
        x = float(actual_xy_mm[0])
        y = float(actual_xy_mm[1])
        self.updates += 1
        self._since_full += 1
        if reference_s_mm is not None:
            i0, s_hint = self._locate(float(reference_s_mm))
        elif self._initialised:
            i0, s_hint = self.last_segment_index, self.last_s_mm
        else:
            i0 = -1
            s_hint = 0.0
        if i0 < 0:
            best = geo.full_search(x, y)
            evals = geo.n
            self.full_searches += 1
            self._since_full = 0
        else:
            best, evals, suspect = self._local_search(i0, s_hint, x, y)
            if suspect and self._since_full >= self.full_search_interval:
                best = geo.full_search(x, y)
                evals += geo.n
                self.full_searches += 1
                self._since_full = 0
        i, d, s_local, where, left = best
        err = geo.signed(i, x, y, d, where, left)
        self._initialised = True
        self.last_segment_index = i
        self.last_s_mm = geo.cum[i] + s_local
        self._last_where = where
        self.last_error_mm = err
        self.evaluations_last_update = evals
        self.total_evaluations += evals
        self.statistics.update(err)
        return err

    def _local_search(
        self, i0: int, s_hint: float, x: float, y: float
    ) -> tuple[tuple[int, float, float, int, float], int, bool]:
        """Search the segments within the window around segment ``i0``; flag a suspect result."""
        geo = self._geo
        segs = geo.segments
        n = geo.n
        cum = geo.cum
        window = self.search_window_mm
        cap = self.max_window_segments
        closed = geo.closed

        d, s, where, left = segs[i0].closest(x, y)
        best = (i0, d, s, where, left)
        evals = 1
        # Forward: segments whose start lies within the window ahead of the hint.
        gap = cum[i0 + 1] - s_hint
        j = i0
        fwd_edge = -1  # index of the last segment searched ahead, when the window (not the path) stopped us
        k = 0
        while evals < n:
            nj = j + 1
            if nj >= n:
                if not closed:
                    break
                nj = 0
            if gap > window or k >= cap:
                fwd_edge = j
                break
            j = nj
            k += 1
            d, s, where, left = segs[j].closest(x, y)
            evals += 1
            if d < best[1]:
                best = (j, d, s, where, left)
            gap += segs[j].length
        # Backward: segments whose end lies within the window behind the hint.
        gap = s_hint - cum[i0]
        j = i0
        bwd_edge = -1
        k = 0
        while evals < n:
            nj = j - 1
            if nj < 0:
                if not closed:
                    break
                nj = n - 1
            if gap > window or k >= cap:
                bwd_edge = j
                break
            j = nj
            k += 1
            d, s, where, left = segs[j].closest(x, y)
            evals += 1
            if d < best[1]:
                best = (j, d, s, where, left)
            gap += segs[j].length
        bi, bd, _, bwhere, _ = best
        suspect = evals < n and (
            bd > window or (bi == fwd_edge and bwhere == _AT_END) or (bi == bwd_edge and bwhere == _AT_START)
        )
        return best, evals, suspect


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
