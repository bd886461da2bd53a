"""The monitor's work without ROS: the three inputs joined by tick, each tick's errors, the statistics.

The monitor node (:mod:`contour_monitor.monitor_node`) decodes ``/cnc/reference``, ``/drive/feedback``
and ``/drive/true_state`` into (tick, (x, y) mm) samples, hands them to :class:`MonitorCore`, and
publishes what :meth:`MonitorCore.process` returns. The core processes every tick for which it holds all
three, in tick order from the first feedback, with the contour and tracking estimators and the windowed
statistics of :mod:`contour_monitor.windows` (so its final figures are the engine's). ``/cnc/program_info``
(:meth:`MonitorCore.set_program`) gives the windows; until a program with a motion is known every tick
counts.

Nothing here imports rclpy. Positions and errors in mm; reports in µm.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any, NamedTuple

from cnc_core.plan import PATH_AXES, PATH_AXES_XYZ
from cnc_core.timebase import FIRST_TICK, MAX_TICK_JUMP
from cnc_interpolator.gcode import load_gcode, machine_options
from cnc_interpolator.toolpath import PAPER_PATHS, Toolpath
from contour_monitor.contour3d import contour_estimator
from contour_monitor.metrics import max_rms_um
from contour_monitor.statistics import RunningStatistics
from contour_monitor.tracking import TrackingErrorEstimator
from contour_monitor.windows import REST_KINDS, MetricWindows, WindowedMetrics

__all__ = ["MAX_PLANT_JUMP_TICKS", "PATH_AXES", "MonitorCore", "TickErrors", "load_toolpath"]

#: A plant input stamped more than this many ticks after the newest one taken from its topic is refused
#: (:data:`cnc_core.timebase.MAX_TICK_JUMP`).
MAX_PLANT_JUMP_TICKS = MAX_TICK_JUMP


def load_toolpath(path: str, config) -> Toolpath:
    """The toolpath geometry of ``circle``, ``diamond`` or a G-code file (mm) on ``config``'s machine
    (a :class:`cnc_core.config.MachineConfig`: its work offsets place the program, as they place the
    interpolator's)."""
    if path in PAPER_PATHS:
        return PAPER_PATHS[path]()
    return load_gcode(Path(path), **machine_options(config)).toolpath


class TickErrors(NamedTuple):
    """The errors of one tick (mm), and whether statistics are due after it."""

    tick: int
    contour_mm: float  #: from the encoder
    contour_true_mm: float  #: from the true position
    tracking_mm: tuple[float, ...] | None  #: ``r(k − d) − y(k)`` per axis; None for the first d ticks
    statistics: str | None  #: ``"running"`` or ``"final"``: publish the statistics after this tick


Xy = tuple[float, float]


class MonitorCore:
    """Contour and tracking error of a stream of ticks, with running statistics over the run's windows.

    Parameters
    ----------
    path, toolpath
        The program's name and its geometry (the contour error's reference).
    delay_steps
        ``d``, the ZPETC's causal delay the tracking error is aligned for (ticks).
    sample_period_s
        Ts (s), until the program info gives its own.
    record_before_s
        The rest before the motion inside Table 2's window (s).
    rest_window_ticks
        Ticks the rest errors are averaged over.
    statistics_period_ticks
        Statistics are due after every tick ``k`` with ``(k + 1) % statistics_period_ticks == 0``, and
        after the program's last tick (``num_samples − 1``), once, as ``"final"``.
    """

    def __init__(
        self,
        path: str,
        toolpath: Toolpath,
        delay_steps: int,
        sample_period_s: float,
        record_before_s: float,
        rest_window_ticks: int,
        statistics_period_ticks: int,
    ) -> None:
        self.delay_steps = int(delay_steps)
        self.sample_period_s = float(sample_period_s)
        self.record_before_s = float(record_before_s)
        self.rest_window_ticks = int(rest_window_ticks)
        self.statistics_period_ticks = int(statistics_period_ticks)
        self.set_toolpath(path, toolpath)
        #: The axes the contour and tracking errors are of: x, y, and z for a path in (x, y, z).
        self.axes = PATH_AXES_XYZ if toolpath.dimension == 3 else PATH_AXES
        self.tracking = TrackingErrorEstimator(self.axes, delay_steps=self.delay_steps)
        self.program: dict[str, Any] | None = None
        self.windows: MetricWindows | None = None
        self._last_tick: int | None = None
        self._reset_statistics()
        self._reference: dict[int, Xy] = {}
        self._feedback: dict[int, Xy] = {}
        self._true: dict[int, Xy] = {}
        self._newest: dict[str, int] = {}  #: plant topic -> the newest tick taken from it
        #: The next tick to process: tick 0, where every run starts, then each one after the other.
        self.next_tick: int = FIRST_TICK
        self.processed = 0  #: ticks processed

    # -- set-up ---------------------------------------------------------------------------------------
    def set_toolpath(self, path: str, toolpath: Toolpath) -> None:
        """Measure the contour error to ``toolpath`` from now on."""
        self.path = path
        self.toolpath = toolpath
        self.contour = contour_estimator(toolpath)
        self.contour_true = contour_estimator(toolpath)

    def set_program(self, info: Mapping[str, Any]) -> None:
        """The interpolator's program info (``sample_period_s``, ``motion_start_tick``,
        ``motion_end_tick``, ``num_samples``): the windows and the last tick. The first program info, and
        one with other windows, resets the statistics."""
        if info.get("sample_period_s"):
            self.sample_period_s = float(info["sample_period_s"])
        first, self.program = self.program is None, dict(info)
        ticks = info.get("num_samples")
        self._last_tick = None if ticks is None else int(ticks) - 1
        windows = None
        if info.get("motion_start_tick") is not None:
            windows = MetricWindows(
                int(info["motion_start_tick"]),
                int(info["motion_end_tick"]),
                self.delay_steps,
                None if ticks is None else int(ticks),
                round(self.record_before_s / self.sample_period_s),
                self.rest_window_ticks,
            )
        if first or windows != self.windows:
            self.windows = windows
            self._reset_statistics()

    def _reset_statistics(self) -> None:
        self.metrics = WindowedMetrics(self.axes, self.windows)
        self.final_published = False

    # -- inputs ---------------------------------------------------------------------------------------
    def stamp_problem(
        self, k: int, store: Mapping[int, Xy] | None = None, newest: int | None = None
    ) -> str | None:
        """Why an input of tick ``k`` is refused, or None: its tick is processed, before the run's first,
        already held in ``store`` (the first message of a tick wins: its producer sends one, and a
        stray copy must not replace it), or, on a plant topic whose ``newest`` tick is known, more than
        :data:`MAX_PLANT_JUMP_TICKS` after it (the plant sends its ticks in order; a far-future stamp
        taken would stand in for the real message when it comes)."""
        if k < FIRST_TICK:
            return f"tick {k}, before the run's first tick {FIRST_TICK}"
        if k < self.next_tick:
            return f"tick {k} again (processed up to {self.next_tick - 1})"
        if store is not None and k in store:
            return f"tick {k} again (one is held)"
        if newest is not None and k > (newest := max(newest, self.next_tick - 1)) + MAX_PLANT_JUMP_TICKS:
            return f"tick {k} from the future (newest {newest})"
        return None

    def _add(self, store: dict[int, Xy], k: int, xy_mm: Xy, plant: str | None = None) -> str | None:
        newest = None if plant is None else self._newest.get(plant, FIRST_TICK - 1)
        problem = self.stamp_problem(k, store, newest)
        if problem is None:
            store[k] = xy_mm
            if plant is not None and k > newest:
                self._newest[plant] = k
        return problem

    def add_reference(self, k: int, xy_mm: Xy) -> str | None:
        """The reference of tick ``k``; why it is refused, or None."""
        return self._add(self._reference, k, xy_mm)

    def add_feedback(self, k: int, xy_mm: Xy) -> str | None:
        """The encoder position of tick ``k``; why it is refused, or None."""
        return self._add(self._feedback, k, xy_mm, "feedback")

    def add_true_state(self, k: int, xy_mm: Xy) -> str | None:
        """The true position of tick ``k``; why it is refused, or None."""
        return self._add(self._true, k, xy_mm, "true_state")

    def process(self) -> list[TickErrors]:
        """The errors of every tick now complete, in tick order (consumed).

        Per-tick hot path of the monitor: one pass over the three estimators and the statistics.
        Nothing is processed before the program info: its windows decide which ticks count, and
        the latched ``/cnc/program_info`` may reach a monitor after the first ticks (seen under load:
        1057 of 1422 window ticks counted, a wrong maximum in the recorded statistics).
        """
        k = self.next_tick
        out: list[TickErrors] = []
        if self.program is None:
            return out
        fb, true, ref = self._feedback, self._true, self._reference
        while k in fb and k in true and k in ref:
            out.append(self._step(k, fb.pop(k), true.pop(k), ref.pop(k)))
            k += 1
        self.next_tick = k
        return out

    def _step(self, k: int, fb: Xy, true: Xy, ref: Xy) -> TickErrors:
        e = self.contour.update(fb)
        e_true = self.contour_true.update(true)
        tracking = self.tracking.update(ref, fb)
        self.metrics.update(k, e, e_true, tracking, ref, fb, true)
        self.processed += 1
        due = None
        if k == self._last_tick and not self.final_published:
            due = "final"
            self.final_published = True
        elif (k + 1) % self.statistics_period_ticks == 0:
            due = "running"
        return TickErrors(k, e, e_true, tracking, due)

    # -- reports --------------------------------------------------------------------------------------
    def statistics(self) -> dict[str, RunningStatistics]:
        """The running statistics by the monitor's metric name (mm)."""
        m = self.metrics
        out = {"contour_error": m.contour, "contour_error_true": m.contour_true}
        out.update({f"tracking_error_{a}": s for a, s in m.tracking.items()})
        out["table2_contour_error"] = m.table2_contour
        out.update({f"table2_tracking_error_{a}": s for a, s in m.table2_tracking.items()})
        return out

    def rest_values(self) -> dict[str, float]:
        """The rest errors of the windows complete so far (µm): ``rest_before_x_um``,
        ``rest_true_before_x_um``, ..., ``rest_after_y_um``, ``rest_true_after_y_um``."""
        out: dict[str, float] = {}
        for when in ("before", "after"):
            for kind, prefix in zip(REST_KINDS, ("rest", "rest_true"), strict=True):
                for a, value in self.metrics.rest_um[kind].get(when, {}).items():
                    out[f"{prefix}_{when}_{a}_um"] = value
        return out

    def status_values(self, k: int, final: bool) -> list[tuple[str, list[tuple[str, str]]]]:
        """The content of ``/monitor/statistics`` after tick ``k``: ``(status name, [(key, value)])``.

        One status per metric (``max_um``, ``rms_um`` as ``repr``, the exact float; ``count``), then
        ``monitor`` with the tick, ``final``, the windows once known and the complete rest errors.
        """
        out = []
        for name, stats in self.statistics().items():
            um = max_rms_um(stats)
            out.append(
                (
                    name,
                    [("max_um", repr(um["max"])), ("rms_um", repr(um["rms"])), ("count", str(stats.count))],
                )
            )
        values = [("tick", str(k)), ("final", "true" if final else "false")]
        if self.windows is not None:
            for key, (lo, hi) in (
                ("contour_window", self.windows.contour),
                ("tracking_window", self.windows.tracking),
            ):
                values.append((key, f"{lo}..{hi}"))
        values += [(key, repr(v)) for key, v in self.rest_values().items()]
        out.append(("monitor", values))
        return out

    def summary(self) -> str:
        """One line of the final statistics (µm)."""
        return ", ".join(
            f"{n} max {max_rms_um(s)['max']:.3f} rms {max_rms_um(s)['rms']:.3f} um"
            for n, s in self.statistics().items()
        )
