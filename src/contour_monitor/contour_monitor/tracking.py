"""Per-axis tracking error: reference minus actual position, aligned for the ZPETC preview delay.

The servo applies the zero phase error tracking controller with a causal delay of ``d`` samples to every
axis alike, so the actual position at tick ``k`` answers the reference of tick ``k − d``. The tracking
error at tick ``k`` is therefore ``e(k) = r(k − d) − y(k)``. Units: mm in, mm out.

:func:`contour_error_of_run` (the batch contour error) is re-exported here for convenience; it lives in
:mod:`contour_monitor.contour`.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence

import numpy as np

from contour_monitor.contour import contour_error_of_run

__all__ = ["TrackingErrorEstimator", "contour_error_of_run", "tracking_error_of_run"]


class TrackingErrorEstimator:
    """Incremental per-axis tracking error with a delay-aligned reference.

    Parameters
    ----------
    axes
        Axis names, in the order of the position tuples passed to :meth:`update`.
    delay_steps
        The servo's preview delay ``d`` (samples, ≥ 0): the actual position of tick ``k`` is compared
        with the reference of tick ``k − d``.

    Notes
    -----
    O(number of axes) per update: one ring buffer of ``d + 1`` references. The statistics over the
    run's windows are :class:`contour_monitor.windows.WindowedMetrics`'.
    """

    def __init__(self, axes: Sequence[str] = ("x", "y"), delay_steps: int = 0) -> None:
        if int(delay_steps) != delay_steps or delay_steps < 0:
            raise ValueError(f"delay_steps must be a non-negative integer, got {delay_steps!r}")
        self.axes = tuple(axes)
        if not self.axes:
            raise ValueError("at least one axis is needed")
        self.delay_steps = int(delay_steps)
        self._buffer: deque[tuple[float, ...]] = deque(maxlen=self.delay_steps + 1)

    def update(
        self, reference_xy_mm: Sequence[float], actual_xy_mm: Sequence[float]
    ) -> tuple[float, ...] | None:
        """Push the reference and actual position of one tick; return the aligned tracking error.

        Parameters
        ----------
        reference_xy_mm
            Reference position of this tick, one value per axis (mm).
        actual_xy_mm
            Actual position of this tick, one value per axis (mm).

        Returns
        -------
        tuple of float or None
            ``r(k − d) − y(k)`` per axis, in :attr:`axes` order (mm), or None for the first ``d`` ticks
            while the delay buffer fills.
        """
        n = len(self.axes)
        if len(reference_xy_mm) < n or len(actual_xy_mm) < n:
            raise ValueError(f"expected {n} values per position ({self.axes})")
        self._buffer.append(tuple(float(reference_xy_mm[i]) for i in range(n)))
        if len(self._buffer) <= self.delay_steps:
            return None
        ref = self._buffer[0]
        return tuple(ref[i] - float(actual_xy_mm[i]) for i in range(n))


def tracking_error_of_run(
    reference_mm: np.ndarray, actual_mm: np.ndarray, delay_steps: int = 0
) -> np.ndarray:
    """Batch tracking error ``r(k − d) − y(k)`` of a whole run.

    Parameters
    ----------
    reference_mm, actual_mm
        Positions per tick, shape ``(n, n_axes)`` (mm).
    delay_steps
        The preview delay ``d`` (samples).

    Returns
    -------
    numpy.ndarray
        Shape ``(n, n_axes)``; the first ``d`` rows are NaN (no aligned reference yet).
    """
    r = np.asarray(reference_mm, dtype=float)
    y = np.asarray(actual_mm, dtype=float)
    if r.shape != y.shape or r.ndim != 2:
        raise ValueError(
            f"reference and actual must have the same (n, n_axes) shape, got {r.shape}, {y.shape}"
        )
    d = int(delay_steps)
    if d < 0:
        raise ValueError("delay_steps must be non-negative")
    out = np.full(r.shape, np.nan)
    if d < len(r):
        out[d:] = r[: len(r) - d] - y[d:]
    return out
