"""The metric windows of a run and the statistics over them: the one definition.

The in-process engine and the analysis of a recording (:func:`contour_monitor.analysis.errors_and_metrics`)
and the monitor node (through :class:`contour_monitor.monitor_core.MonitorCore`) all feed a
:class:`WindowedMetrics` tick by tick, so their figures are the same numbers, computed in the same order.

With the motion on ticks ``S`` (its first tick) to ``E`` (the first tick with the reference at rest
again), the ZPETC's causal delay ``d`` (the table answers the reference ``d`` ticks late, Eq. 29),
``N`` ticks in the run, Table 2's ``B`` = ``round(simulation.record_before_s / Ts)`` and the rest window
``w`` (ticks inclusive):

============================================  ====================================================
statistic                                     ticks
============================================  ====================================================
contour error, encoder and true position      ``S ≤ k ≤ E + d`` (the motion, shifted by the delay)
tracking error ``r(k − d) − y(k)`` per axis   ``S + d ≤ k ≤ E + d``
Table 2's window (contour and tracking)       ``max(S − B, d) ≤ k ≤ N − 1`` (the paper's log holds
                                              part of the rest before the motion and all after it)
rest error before, mean of ``r(k) − y(k)``    ``max(S − w, 0) ≤ k < S``
rest error after                              ``N − w ≤ k < N``
============================================  ====================================================

Nothing here imports rclpy. Units: mm in (the cores' unit), µm in the reports.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from cnc_core.parameters import RUN_PARAMETERS
from contour_monitor.metrics import MM_TO_UM, error_report
from contour_monitor.statistics import RunningStatistics

__all__ = ["REST_WINDOW_TICKS", "REST_KINDS", "MetricWindows", "WindowedMetrics"]

#: Rest errors are averaged over this many ticks: the monitor's ``rest_window_ticks`` default.
REST_WINDOW_TICKS: int = RUN_PARAMETERS["monitor"]["rest_window_ticks"].default
#: The report keys of the rest errors: from the encoder, from the true position.
REST_KINDS = ("rest_error_um", "rest_error_true_um")


@dataclass(frozen=True)
class MetricWindows:
    """The windows of one run; see the module docstring.

    Parameters
    ----------
    motion_start_tick, motion_end_tick
        ``S`` and ``E``: the motion's first tick and the first tick with the reference at rest again.
    delay_steps
        ``d``, the ZPETC's causal delay (ticks, ≥ 0).
    ticks
        ``N``, the ticks of the run; None when unknown (then there is no rest window after the motion).
    record_before_ticks
        ``B``, the ticks of rest before the motion inside Table 2's window; None: no Table 2 window.
    rest_window_ticks
        ``w`` (≥ 1).
    """

    motion_start_tick: int
    motion_end_tick: int
    delay_steps: int
    ticks: int | None = None
    record_before_ticks: int | None = None
    rest_window_ticks: int = REST_WINDOW_TICKS

    def __post_init__(self) -> None:
        if self.delay_steps < 0 or self.rest_window_ticks < 1:
            raise ValueError(
                f"delay_steps {self.delay_steps} must be >= 0 and rest_window_ticks "
                f"{self.rest_window_ticks} >= 1"
            )
        if self.motion_end_tick < self.motion_start_tick:
            raise ValueError(
                f"motion ends (tick {self.motion_end_tick}) before it starts ({self.motion_start_tick})"
            )

    @property
    def contour(self) -> tuple[int, int]:
        """First and last tick of the contour statistics."""
        return self.motion_start_tick, self.motion_end_tick + self.delay_steps

    @property
    def tracking(self) -> tuple[int, int]:
        """First and last tick of the tracking statistics."""
        return self.motion_start_tick + self.delay_steps, self.motion_end_tick + self.delay_steps

    @property
    def table2_first(self) -> int | None:
        """First tick of Table 2's window (it runs to the last tick); None without ``record_before_ticks``."""
        if self.record_before_ticks is None:
            return None
        return max(self.motion_start_tick - self.record_before_ticks, self.delay_steps)

    @property
    def rest(self) -> dict[str, range]:
        """The rest windows, ``"before"`` and (when ``ticks`` is known) ``"after"`` the motion."""
        w, s = self.rest_window_ticks, self.motion_start_tick
        out = {"before": range(max(s - w, 0), s)}
        if self.ticks is not None:
            out["after"] = range(max(self.ticks - w, 0), self.ticks)
        return out


class WindowedMetrics:
    """Running statistics of a run's errors over its windows, fed one tick at a time in tick order.

    Parameters
    ----------
    axes
        The axes of the tracking error and of the rest errors, in the order of the values passed to
        :meth:`update`.
    windows
        The run's windows; None: every tick counts for the contour and tracking statistics, and there is
        neither a Table 2 nor a rest window (the monitor before it knows the program).

    Attributes
    ----------
    contour, contour_true, table2_contour : RunningStatistics
        Contour error from the encoder and from the true position; from the encoder in Table 2's window.
    tracking, table2_tracking : dict[str, RunningStatistics]
        Tracking error per axis, over the motion and in Table 2's window.
    rest_um : dict[str, dict[str, dict[str, float]]]
        ``{"rest_error_um" | "rest_error_true_um": {"before" | "after": {axis: µm}}}``, each window as soon
        as its last tick has been fed.
    """

    def __init__(self, axes: Sequence[str], windows: MetricWindows | None = None) -> None:
        self.axes = tuple(axes)
        self.windows = windows
        self.contour = RunningStatistics()
        self.contour_true = RunningStatistics()
        self.tracking = {a: RunningStatistics() for a in self.axes}
        self.table2_contour = RunningStatistics()
        self.table2_tracking = {a: RunningStatistics() for a in self.axes}
        self._tracking = tuple(self.tracking.values())
        self._table2_tracking = tuple(self.table2_tracking.values())
        if windows is None:
            self._contour_window = self._tracking_window = (-math.inf, math.inf)
            self._table2_first: float = math.inf
            self._rest: tuple[tuple[str, int, int], ...] = ()
        else:
            self._contour_window = windows.contour
            self._tracking_window = windows.tracking
            first = windows.table2_first
            self._table2_first = math.inf if first is None else first
            self._rest = tuple((when, r.start, r.stop) for when, r in windows.rest.items() if r)
        # r - y (mm) of the ticks of each rest window so far: [window][kind][axis] -> list
        self._rest_rows = {
            when: ([[] for _ in self.axes], [[] for _ in self.axes]) for when, _, _ in self._rest
        }
        self.rest_um: dict[str, dict[str, dict[str, float]]] = {kind: {} for kind in REST_KINDS}

    def update(
        self,
        k: int,
        contour_mm: float,
        contour_true_mm: float,
        tracking_mm: Sequence[float] | None,
        reference_mm: Sequence[float],
        feedback_mm: Sequence[float],
        true_mm: Sequence[float],
    ) -> None:
        """Add tick ``k``: its contour errors, tracking errors (None while the delay fills) and the
        reference, encoder and true positions (for the rest errors), all in mm.

        Per-tick hot path of the engine's metrics and of the monitor: plain comparisons, no allocation
        outside the rest windows.
        """
        lo, hi = self._contour_window
        if lo <= k <= hi:
            self.contour.update(contour_mm)
            self.contour_true.update(contour_true_mm)
        in_table2 = k >= self._table2_first
        if in_table2:
            self.table2_contour.update(contour_mm)
        if tracking_mm is not None:
            lo, hi = self._tracking_window
            if lo <= k <= hi:
                for stats, value in zip(self._tracking, tracking_mm):  # noqa: B905 - hot path
                    stats.update(value)
            if in_table2:
                for stats, value in zip(self._table2_tracking, tracking_mm):  # noqa: B905 - hot path
                    stats.update(value)
        for when, lo, hi in self._rest:
            if lo <= k < hi:
                self._add_rest(when, k == hi - 1, reference_mm, feedback_mm, true_mm)

    def _add_rest(self, when: str, last: bool, reference_mm, feedback_mm, true_mm) -> None:
        for kind, position, rows in zip(
            REST_KINDS, (feedback_mm, true_mm), self._rest_rows[when], strict=True
        ):
            for i, row in enumerate(rows):
                row.append(reference_mm[i] - position[i])
            if last:
                self.rest_um[kind][when] = {
                    a: float(np.mean(np.array(row))) * MM_TO_UM
                    for a, row in zip(self.axes, rows, strict=True)
                }

    def report(self) -> dict:
        """The error report of the run (µm), as `cnc sim` prints it.

        ``contour_error_um``, ``tracking_error_um`` (per axis), ``contour_error_true_um`` (``max``, ``rms``),
        ``table2_error_um`` (when the windows have a Table 2 window: contour and tracking) and the rest
        errors (``before`` / ``after`` per axis; NaN for a window not complete or empty).
        """
        metrics = error_report(self.contour, self.tracking)
        metrics["contour_error_true_um"] = error_report(self.contour_true)["contour_error_um"]
        if self.windows is None:
            return metrics
        if self.windows.table2_first is not None:
            metrics["table2_error_um"] = error_report(self.table2_contour, self.table2_tracking)
        for kind in REST_KINDS:
            done = self.rest_um[kind]
            metrics[kind] = {w: done.get(w) or dict.fromkeys(self.axes, math.nan) for w in self.windows.rest}
        return metrics
