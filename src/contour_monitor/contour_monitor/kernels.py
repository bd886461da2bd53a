"""The run's errors and metrics compiled with numba: :func:`errors_and_metrics` without a Python loop.

:func:`compiled_errors_and_metrics` returns what :func:`contour_monitor.analysis.errors_and_metrics`
returns, to the last bit (``tests/test_kernels.py``): the signed contour error of every tick from the
encoder and from the true position by :class:`~contour_monitor.contour.ContourErrorEstimator`'s own
search (the window about the last closest point, the grid's verification, the search of every segment),
the delay-aligned tracking error, and the running statistics of :class:`~contour_monitor.windows.
WindowedMetrics` over the same windows in the same order; the rest errors are NumPy means of the same
values, and the report is the Python one, built from the compiled statistics.

Only for paths in the XY plane: a 3-D path's distance (:mod:`contour_monitor.contour3d`) and an input
with a NaN or infinite value (which the Python statistics refuse with their own error) go to the Python
code. Nothing here imports rclpy.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from contour_monitor.analysis import errors_and_metrics
from contour_monitor.contour import ContourErrorEstimator
from contour_monitor.metrics import MM_TO_UM
from contour_monitor.statistics import RunningStatistics
from contour_monitor.windows import REST_KINDS, REST_WINDOW_TICKS, MetricWindows, WindowedMetrics

__all__ = ["compiled_errors_and_metrics"]

_TWO_PI = 2.0 * math.pi
_AT_START, _INTERIOR, _AT_END = -1, 0, 1
# Columns of a segment (from _SegmentGeometry).
_FIELDS = ("is_arc", "ax", "ay", "bx", "by", "tx", "ty", "length", "cx", "cy", "radius", "a0", "sgn")
_FIELDS += ("sweep_abs",)
IS_ARC, AX, AY, BX, BY, TX, TY, LENGTH, CX, CY, RADIUS, A0, SGN, SWEEP = range(len(_FIELDS))
# Running statistics (RunningStatistics' slots): count, max, min, mean, m2.
_COUNT, _MAX, _MIN, _MEAN, _M2 = range(5)


def _path_arrays(estimator: ContourErrorEstimator) -> tuple:
    """The estimator's geometry and grid as arrays: segments, cumulative lengths, the first segment of
    each shape, joint normals, and the grid's occupied cells as sorted keys with offsets into one list."""
    geo = estimator._geo
    seg = np.array([[float(getattr(g, f)) for f in _FIELDS] for g in geo.segments])
    grid = estimator._grid
    if grid is None:
        lookup = np.zeros(6)
        keys = np.zeros(0, dtype=np.int64)
        offsets = np.zeros(1, dtype=np.int64)
        entries = np.zeros(0, dtype=np.int64)
    else:
        x0, y0, inv, nx, ny, eps, cells = grid.lookup
        lookup = np.array([x0, y0, inv, nx, ny, eps], dtype=float)
        keys = np.array(sorted(cells), dtype=np.int64)
        lists = [cells[int(k)] for k in keys]
        offsets = np.zeros(len(lists) + 1, dtype=np.int64)
        offsets[1:] = np.cumsum([len(v) for v in lists])
        entries = np.array([j for v in lists for j in v], dtype=np.int64)
    return (
        seg,
        np.array(geo.cum, dtype=float),
        np.array(geo.distinct, dtype=np.int64),
        np.array(geo.joint_normals, dtype=float).reshape(-1, 2),
        geo.closed,
        geo.orientation,
        estimator.search_window_mm,
        estimator.max_window_segments,
        lookup,
        keys,
        offsets,
        entries,
    )


@njit(cache=True, inline="always")
def _closest(seg, j, x, y):
    """:meth:`_SegmentGeometry.closest` of segment ``j``: (distance, s, where, left)."""
    g = seg[j]
    if g[IS_ARC] != 0.0:
        dx = x - g[CX]
        dy = y - g[CY]
        r = math.sqrt(dx * dx + dy * dy)
        R = g[RADIUS]
        delta = ((math.atan2(dy, dx) - g[A0]) * g[SGN]) % _TWO_PI if r > 0.0 else 0.0
        if delta <= g[SWEEP]:
            return abs(r - R), R * delta, _INTERIOR, (R - r) * g[SGN]
        ex = x - g[AX]
        ey = y - g[AY]
        ds = math.sqrt(ex * ex + ey * ey)
        ex = x - g[BX]
        ey = y - g[BY]
        de = math.sqrt(ex * ex + ey * ey)
        if ds <= de:
            return ds, 0.0, _AT_START, 0.0
        return de, g[LENGTH], _AT_END, 0.0
    px = x - g[AX]
    py = y - g[AY]
    along = px * g[TX] + py * g[TY]
    if along <= 0.0 or g[LENGTH] == 0.0:
        return math.sqrt(px * px + py * py), 0.0, _AT_START, 0.0
    if along >= g[LENGTH]:
        ex = x - g[BX]
        ey = y - g[BY]
        return math.sqrt(ex * ex + ey * ey), g[LENGTH], _AT_END, 0.0
    left = g[TX] * py - g[TY] * px
    return abs(left), along, _INTERIOR, left


@njit(cache=True, inline="always")
def _cell(keys, offsets, key):
    """(start, stop) of the cell ``key``'s segments in the entries, (0, 0) for an empty cell."""
    at = np.searchsorted(keys, key)
    if at < keys.shape[0] and keys[at] == key:
        return offsets[at], offsets[at + 1]
    return 0, 0


@njit(cache=True, inline="always")
def _full_search(seg, distinct, x, y):
    """:meth:`_PathGeometry.full_search`: the first closest of the first segment of each shape."""
    bi, bd, bs, bw, bl = 0, math.inf, 0.0, _INTERIOR, 0.0
    for i in distinct:
        d, s, w, lf = _closest(seg, i, x, y)
        if d < bd:
            bi, bd, bs, bw, bl = i, d, s, w, lf
    return bi, bd, bs, bw, bl


@njit(cache=True, inline="always")
def _window_search(seg, cum, closed, window, cap, i0, s_hint, x, y):
    """:meth:`ContourErrorEstimator._local_search`: the best of the window about segment ``i0``, ahead
    and then behind; with the evaluations and the first segment of the consecutive run evaluated."""
    n = seg.shape[0]
    d, s, w, lf = _closest(seg, i0, x, y)
    bi, bd, bs, bw, bl = i0, d, s, w, lf
    if n == 1:
        return bi, bd, bs, bw, bl, 1, i0
    evals = 1
    j = i0
    for side in range(2):
        step = 1 if side == 0 else -1
        edge = n if side == 0 else -1
        wrap = 0 if side == 0 else n - 1
        gap = cum[i0 + 1] - s_hint if step > 0 else s_hint - cum[i0]
        j = i0
        if gap > window:
            continue
        walked = 0
        while evals < n:
            nj = j + step
            if nj == edge:
                if not closed:
                    break
                nj = wrap
            if gap > window or walked >= cap:
                break
            j = nj
            walked += 1
            d, s, w, lf = _closest(seg, j, x, y)
            evals += 1
            if d < bd:
                bi, bd, bs, bw, bl = j, d, s, w, lf
            gap += seg[j, LENGTH]
    return bi, bd, bs, bw, bl, evals, j


@njit(cache=True, inline="always")
def _one_cell(keys, offsets, entries, key, near):
    """The segments of cell ``key`` into ``near``: their count (a cell lists a segment once)."""
    lo, hi = _cell(keys, offsets, key)
    near[: hi - lo] = entries[lo:hi]
    return hi - lo


@njit(cache=True, inline="always")
def _near(lookup, keys, offsets, entries, x, y, bd, n, near, seen, stamp):
    """The segments listed near ``(x, y)`` into ``near``: their count, or -1 for "search every segment"
    (the inlined one-cell case of :meth:`ContourErrorEstimator._verify`, else
    :meth:`_SegmentGrid.segments_near` with the same de-duplication in the same order)."""
    x0, y0, inv = lookup[0], lookup[1], lookup[2]
    nx, ny, eps = int(lookup[3]), int(lookup[4]), lookup[5]
    rr = bd + eps
    r = rr * inv
    fx = (x - x0) * inv
    fy = (y - y0) * inv
    ix = int(fx)
    iy = int(fy)
    if fx >= 0.0 and ix < nx and fy >= 0.0 and iy < ny and r < fx - ix < 1.0 - r and r < fy - iy < 1.0 - r:
        return _one_cell(keys, offsets, entries, ix * ny + iy, near)
    fx0 = (x - rr - x0) * inv
    fx1 = (x + rr - x0) * inv
    fy0 = (y - rr - y0) * inv
    fy1 = (y + rr - y0) * inv
    if fx1 < 0.0 or fy1 < 0.0:
        return 0
    ix0 = int(fx0) if fx0 > 0.0 else 0
    iy0 = int(fy0) if fy0 > 0.0 else 0
    ix1 = min(int(fx1), nx - 1)
    iy1 = min(int(fy1), ny - 1)
    if ix0 > ix1 or iy0 > iy1:
        return 0
    if ix0 == ix1 and iy0 == iy1:
        return _one_cell(keys, offsets, entries, ix0 * ny + iy0, near)
    cols = ix1 - ix0 + 1
    rows = iy1 - iy0 + 1
    if cols * rows > n or 4 * cols * rows > nx * ny:
        return -1
    count = 0
    for cx in range(ix0, ix1 + 1):
        for cy in range(iy0, iy1 + 1):
            lo, hi = _cell(keys, offsets, cx * ny + cy)
            for e in range(lo, hi):
                j = entries[e]
                if seen[j] != stamp:
                    seen[j] = stamp
                    near[count] = j
                    count += 1
    return count


@njit(cache=True, inline="always")
def _signed(seg, normals, orientation, bi, bd, bw, bl, x, y):
    """:meth:`_PathGeometry.signed`."""
    if bw == _INTERIOR:
        return -bl * orientation
    if bw == _AT_START:
        vx, vy, mx, my = seg[bi, AX], seg[bi, AY], normals[bi, 0], normals[bi, 1]
    else:
        vx, vy, mx, my = seg[bi, BX], seg[bi, BY], normals[bi + 1, 0], normals[bi + 1, 1]
    return -bd * orientation if (x - vx) * mx + (y - vy) * my > 0.0 else bd * orientation


@njit(cache=True)
def _contour_errors(
    seg, cum, distinct, normals, closed, orientation, window, cap, lookup, keys, offsets, entries, xy, out
):
    """:meth:`ContourErrorEstimator.update` of every row of ``xy`` in turn (no reference hint)."""
    n = seg.shape[0]
    seen = np.full(n, -1, dtype=np.int64)
    near = np.empty(n, dtype=np.int64)
    last_i = 0
    last_s = 0.0
    for k in range(xy.shape[0]):
        x = xy[k, 0]
        y = xy[k, 1]
        if k == 0:  # the first sample searches every segment
            bi, bd, bs, bw, bl = _full_search(seg, distinct, x, y)
        else:
            bi, bd, bs, bw, bl, evals, first = _window_search(
                seg, cum, closed, window, cap, last_i, last_s, x, y
            )
            if evals < n and bd > 0.0:
                # The grid's verification: a segment listed near the point, outside the window, closer.
                count = _near(lookup, keys, offsets, entries, x, y, bd, n, near, seen, k)
                if count < 0:
                    fi, fd, fs, fw, fl = _full_search(seg, distinct, x, y)
                    if fd < bd:
                        bi, bd, bs, bw, bl = fi, fd, fs, fw, fl
                for c in range(count):
                    j = near[c]
                    if ((j - first) % n + n) % n >= evals:
                        d, s, w, lf = _closest(seg, j, x, y)
                        if d < bd:
                            bi, bd, bs, bw, bl = j, d, s, w, lf
        out[k] = _signed(seg, normals, orientation, bi, bd, bw, bl, x, y)
        last_i = bi
        last_s = cum[bi] + bs


@njit(cache=True, inline="always")
def _add(stats, v):
    """:meth:`RunningStatistics.update` (the value known finite)."""
    n = stats[_COUNT] + 1.0
    stats[_COUNT] = n
    if n == 1.0:
        stats[_MAX] = v
        stats[_MIN] = v
        stats[_MEAN] = v
        return
    if v > stats[_MAX]:
        stats[_MAX] = v
    elif v < stats[_MIN]:
        stats[_MIN] = v
    delta = v - stats[_MEAN]
    stats[_MEAN] += delta / n
    stats[_M2] += delta * (v - stats[_MEAN])


@njit(cache=True)
def _window_statistics(ref, fb, e_contour, e_contour_true, d, windows, stats, e_tracking):
    """:meth:`WindowedMetrics.update` of every tick but the rest errors: ``stats`` rows are the contour
    error, the true one, Table 2's contour, then per axis the tracking and Table 2's tracking error."""
    contour_lo, contour_hi, tracking_lo, tracking_hi, table2_first = windows
    axes = fb.shape[1]
    for k in range(fb.shape[0]):
        c = e_contour[k]
        if contour_lo <= k <= contour_hi:
            _add(stats[0], c)
            _add(stats[1], e_contour_true[k])
        in_table2 = k >= table2_first
        if in_table2:
            _add(stats[2], c)
        if k >= d:
            for i in range(axes):
                e = ref[k - d, i] - fb[k, i]
                e_tracking[k, i] = e
                if tracking_lo <= k <= tracking_hi:
                    _add(stats[3 + i], e)
                if in_table2:
                    _add(stats[3 + axes + i], e)


def _rest_errors(metrics: WindowedMetrics, windows: MetricWindows, axes, ref, fb, tr) -> None:
    """The rest errors of :meth:`WindowedMetrics._add_rest`: the NumPy mean of the same differences."""
    for when, span in windows.rest.items():
        if not span:
            continue
        for kind, position in zip(REST_KINDS, (fb, tr), strict=True):
            rows = ref[span.start : span.stop] - position[span.start : span.stop]
            metrics.rest_um[kind][when] = {
                a: float(np.mean(np.ascontiguousarray(rows[:, i]))) * MM_TO_UM for i, a in enumerate(axes)
            }


def _running_statistics(row: np.ndarray) -> RunningStatistics:
    stats = RunningStatistics()
    stats.count = int(row[_COUNT])
    if stats.count:
        stats.max, stats.min, stats._mean, stats._m2 = (float(v) for v in row[_MAX:])
    return stats


def compiled_errors_and_metrics(
    toolpath,
    reference_mm: np.ndarray,
    feedback_mm: np.ndarray,
    true_mm: np.ndarray,
    delay_steps: int,
    motion_start_tick: int,
    motion_end_tick: int,
    record_before_ticks: int | None = None,
    rest_window_ticks: int = REST_WINDOW_TICKS,
    axes: tuple[str, ...] = ("x", "y"),
) -> tuple[dict, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`contour_monitor.analysis.errors_and_metrics`, compiled (same arguments, same result)."""
    ref = np.ascontiguousarray(reference_mm, dtype=float)
    fb = np.ascontiguousarray(feedback_mm, dtype=float)
    tr = np.ascontiguousarray(true_mm, dtype=float)
    arguments = (toolpath, ref, fb, tr, delay_steps, motion_start_tick, motion_end_tick)
    arguments += (record_before_ticks, rest_window_ticks, axes)
    n = len(fb)
    finite = all(np.isfinite(a[:n]).all() for a in (ref, fb, tr))
    if toolpath.dimension != 2 or not finite or n == 0 or len(ref) < n:
        return errors_and_metrics(*arguments)
    d = int(delay_steps)
    windows = MetricWindows(
        int(motion_start_tick), int(motion_end_tick), d, n, record_before_ticks, int(rest_window_ticks)
    )
    path = _path_arrays(ContourErrorEstimator(toolpath))
    e_contour = np.empty(n)
    e_contour_true = np.empty(n)
    _contour_errors(*path, fb, e_contour)
    _contour_errors(*path, tr, e_contour_true)
    na = len(axes)
    stats = np.zeros((3 + 2 * na, 5))
    stats[:, _MAX:_MEAN] = math.nan
    e_tracking = np.full((n, na), np.nan)
    first = windows.table2_first
    bounds = (*windows.contour, *windows.tracking, n if first is None else first)
    # The tracking and rest errors take the first len(axes) columns, as the Python estimators do.
    ref_a, fb_a, tr_a = (np.ascontiguousarray(a[:n, :na]) for a in (ref, fb, tr))
    bounds = np.array(bounds, dtype=np.int64)
    _window_statistics(ref_a, fb_a, e_contour, e_contour_true, d, bounds, stats, e_tracking)
    metrics = WindowedMetrics(axes, windows)
    metrics.contour, metrics.contour_true, metrics.table2_contour = (
        _running_statistics(row) for row in stats[:3]
    )
    for i, a in enumerate(axes):
        metrics.tracking[a] = _running_statistics(stats[3 + i])
        metrics.table2_tracking[a] = _running_statistics(stats[3 + na + i])
    _rest_errors(metrics, windows, axes, ref_a, fb_a, tr_a)
    return metrics.report(), e_contour, e_contour_true, e_tracking
