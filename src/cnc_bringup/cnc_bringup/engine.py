"""The in-process engine: interpolator, servos and plant stepped tick by tick with no middleware.

It runs the same cores the nodes run, in the lockstep order of design.md: at tick k the plant's feedback
of tick k is read, each servo computes u(k) from the reference of tick k and that feedback, and the plant
advances over [k·Ts, (k+1)·Ts) with u(k) held. The node graph converts every value it publishes to SI
units and back; the engine applies the same conversions (``_through_si``) so that both see bit-for-bit
the same numbers.

Nothing here imports rclpy.
"""

from __future__ import annotations

from array import array
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from axis_servo.build import axis_controller, design_for_axis
from axis_servo.design import ServoDesign
from axis_servo.following_error import trip_report
from cnc_core.config import MachineConfig
from cnc_core.parameters import RUN_PARAMETERS
from cnc_core.plan import ProgramPlan
from cnc_core.strategy import ControlStrategy
from cnc_interpolator.build import build_interpolator
from cnc_interpolator.gcode import GCodeProgram
from cnc_interpolator.interpolator import Interpolator
from cnc_interpolator.lookahead import held_from_tick
from cnc_interpolator.toolpath import Toolpath
from contour_monitor.analysis import errors_and_metrics
from contour_monitor.ballbar import ballbar_report
from drive_plant_sim.build import drive_plant, initial_positions_mm
from drive_plant_sim.saturation import saturation_ticks

from .plan import path_axes, plan_program, program_machine
from .preflight import CUTTING_NOT_COMPILED, KERNELS, compiled_kernels_pay

#: Ticks of the reference turned into Python floats at a time (bounded memory on a long program).
_REFERENCE_CHUNK_TICKS = 4096


def _through_si(value_mm: float) -> float:
    """A length as the node graph sees it after publishing it in metres: mm -> m -> mm."""
    return (value_mm * 1e-3) * 1e3


@dataclass
class RunRecord:
    """Per-tick signals of one run (arrays of length ``ticks``; positions in mm, commands in V)."""

    time_s: np.ndarray
    reference_mm: np.ndarray  #: interpolator reference x_R(k), ticks × axes
    feedback_position_mm: np.ndarray  #: encoder, ticks × axes
    feedback_velocity_rad_s: np.ndarray  #: tachometer
    true_position_mm: np.ndarray
    true_velocity_rad_s: np.ndarray
    disturbance_torque_nm: np.ndarray
    command_v: np.ndarray
    estimate: np.ndarray  #: ticks × axes × 3: x^ (mm), w^ (rad/s), d^ (V)
    contour_error_mm: np.ndarray  #: signed, from the encoder position
    contour_error_true_mm: np.ndarray  #: signed, from the true position
    tracking_error_mm: np.ndarray  #: ticks × axes, reference(k - d) - encoder(k); NaN for the first d ticks
    #: The encoder and true positions in metres exactly as the plant node publishes them (``feedback``,
    #: ``true``: ticks × axes); the engine's runs only (``cnc sim --record`` writes them).
    published_m: dict[str, np.ndarray] | None = None


@dataclass
class RunResult:
    """What `cnc sim` reports."""

    path: str
    strategy: str
    seed: int
    cutting: bool
    axes: tuple[str, ...]
    ticks: int
    sample_period_s: float
    motion_start_tick: int
    motion_end_tick: int  #: first tick at which the reference is at rest again
    delay_steps: int
    toolpath: Toolpath
    record: RunRecord
    metrics: dict = field(default_factory=dict)
    #: Ticks of each axis on a DAC rail and at the current limit (:func:`saturation_ticks`).
    saturation_ticks: dict = field(default_factory=dict)
    #: The first following-error trip (axis, tick, error_mm, limit_mm, speed_mm_s), None without one.
    fault: dict | None = None

    def summary(self) -> dict:
        """The JSON object of `cnc sim --json` (and of `cnc run`); ``fault`` only after a trip."""
        fault = {} if self.fault is None else {"fault": self.fault}
        return {
            "path": self.path,
            "strategy": self.strategy,
            "seed": self.seed,
            "cutting": self.cutting,
            "ticks": self.ticks,
            "sample_period_s": self.sample_period_s,
            "duration_s": (self.motion_end_tick - self.motion_start_tick) * self.sample_period_s,
            "delay_steps": self.delay_steps,
            **self.metrics,
            "saturation_ticks": self.saturation_ticks,
            **fault,
        }


@dataclass(frozen=True)
class RunSetup:
    """What the report of a run needs beside its signals: the machine, the plan, the toolpath, the seed
    and whether it cut. The engine and the graph runner evaluate their runs through it."""

    config: MachineConfig
    plan: ProgramPlan
    toolpath: Toolpath
    seed: int
    cutting: bool

    def _metrics(self, ref, fb_x, true_x, compiled=False):
        """The windows' metrics (and, for a circular program, the ballbar's) with the per-tick errors;
        ``compiled``: through :func:`contour_monitor.kernels.compiled_errors_and_metrics` (same bits)."""
        Ts = self.config.sample_period_s
        plan = self.plan
        if compiled:
            from contour_monitor.kernels import compiled_errors_and_metrics as metrics_of_run
        else:
            metrics_of_run = errors_and_metrics
        metrics, *errors = metrics_of_run(
            self.toolpath,
            ref,
            fb_x,
            true_x,
            plan.delay_steps,
            plan.motion_start_tick,
            plan.motion_end_tick,
            record_before_ticks=round(self.config.simulation["record_before_s"] / Ts),
            axes=plan.axes,
        )
        # A circular program is also a ballbar test: the ballbar measures the table's true position.
        ballbar = ballbar_report(ref[:, :2], true_x[:, :2], self.toolpath, Ts)
        if ballbar is not None:
            metrics["ballbar"] = ballbar
        return (metrics, *errors)

    def evaluate(
        self,
        time_s,
        ref,
        fb_x,
        fb_w,
        true_x,
        true_w,
        dist,
        cmd,
        est,
        fault=None,
        published_m=None,
        compiled=False,
    ) -> RunResult:
        """Metrics of a run from its per-tick signals (ticks × axes arrays; positions in mm).

        :meth:`Engine.run` calls it on what the engine computed; `cnc run` calls it on what a recording
        of the node graph holds, so that both report through the same code
        (:func:`contour_monitor.analysis.errors_and_metrics`, and the DAC and current-limit counts of
        :func:`drive_plant_sim.saturation.saturation_ticks`). ``fault`` is the first following-error
        trip (:func:`axis_servo.following_error.trip_report`): the amplifiers were disabled from its tick;
        ``compiled``: the errors and windows through numba (:mod:`contour_monitor.kernels`), same bits."""
        Ts = self.config.sample_period_s
        plan = self.plan
        d, start, end = plan.delay_steps, plan.motion_start_tick, plan.motion_end_tick
        metrics, e_contour, e_contour_true, e_tracking = self._metrics(ref, fb_x, true_x, compiled)
        record = RunRecord(
            time_s=time_s,
            reference_mm=ref,
            feedback_position_mm=fb_x,
            feedback_velocity_rad_s=fb_w,
            true_position_mm=true_x,
            true_velocity_rad_s=true_w,
            disturbance_torque_nm=dist,
            command_v=cmd,
            estimate=est,
            contour_error_mm=e_contour,
            contour_error_true_mm=e_contour_true,
            tracking_error_mm=e_tracking,
            published_m=published_m,
        )
        disabled_at = None if fault is None else int(fault["tick"])
        return RunResult(
            path=plan.path,
            strategy=plan.strategy,
            seed=self.seed,
            cutting=self.cutting,
            axes=plan.axes,
            ticks=len(time_s),
            sample_period_s=Ts,
            motion_start_tick=start,
            motion_end_tick=end,
            delay_steps=d,
            toolpath=self.toolpath,
            record=record,
            metrics=metrics,
            saturation_ticks=saturation_ticks(self.config, plan.axes, cmd, disabled_at),
            fault=fault,
        )


@dataclass(frozen=True)
class PreparedRun:
    """What the engine and the node graph both build before a run: the machine as the program sets it
    (its spindle), the program, the interpolator, the servo designs, the plan and the report's set-up."""

    config: MachineConfig
    program: GCodeProgram | None
    interpolator: Interpolator
    designs: dict[str, ServoDesign]
    plan: ProgramPlan
    setup: RunSetup


def prepare_run(
    config: MachineConfig,
    path: str,
    strategy: str,
    seed: int = 0,
    cutting: bool = False,
    designs: dict[str, ServoDesign] | None = None,
) -> PreparedRun:
    """Read ``path`` for ``config``'s machine and plan running it with ``strategy``.

    Parameters
    ----------
    config
        The validated machine configuration (as the program sets it up: :func:`program_machine`).
    path
        ``"circle"``, ``"diamond"`` or a G-code file.
    strategy
        One of :data:`cnc_core.strategy.STRATEGY_NAMES`.
    seed
        Seed of the plant's single random generator.
    cutting
        Apply the milling-force model of Section 5.2.
    designs
        Servo designs by axis (computed from ``config`` when omitted).
    """
    config, program = program_machine(config, path)
    interpolator = build_interpolator(path, config, program)
    designs = designs or {a: design_for_axis(config, a) for a in path_axes(config)}
    plan = plan_program(config, path, strategy, interpolator=interpolator, designs=designs)
    setup = RunSetup(config, plan, interpolator.toolpath, seed, cutting)
    return PreparedRun(config, program, interpolator, designs, plan, setup)


class Engine:
    """Interpolator, per-axis servos and the plant of one machine, stepped in one process.

    ``Engine(config, path, strategy, seed=0, cutting=False, designs=None)``: the parameters of
    :func:`prepare_run`; the program's warnings are in :attr:`program`. :meth:`from_prepared` builds
    one on a run prepared already.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        # One signature, prepare_run's (the graph runner reads the program the same way).
        self._build(prepare_run(*args, **kwargs))

    @classmethod
    def from_prepared(cls, run: PreparedRun, seed: int) -> Engine:
        """An engine of ``run`` (:func:`prepare_run`'s) with the plant seeded ``seed``: its own servos
        and plant on the program, reference and plan of ``run``, which no run changes, so that runs
        differing only in the seed share them (a sweep's: they cost a third of a compiled run)."""
        engine = cls.__new__(cls)
        engine._build(replace(run, setup=replace(run.setup, seed=seed)))
        return engine

    def _build(self, run: PreparedRun) -> None:
        self.config = config = run.config
        self.program, self.interpolator, self.designs, self.plan, self.setup = (
            run.program,
            run.interpolator,
            run.designs,
            run.plan,
            run.setup,
        )
        self.strategy = ControlStrategy.from_name(self.plan.strategy)
        self.axes = self.plan.axes
        self.toolpath = self.interpolator.toolpath
        self.controllers = {a: axis_controller(config, a, self.strategy, self.designs[a]) for a in self.axes}
        self.plant = drive_plant(config, self.axes, self.setup.seed, self.setup.cutting)
        # The table starts short of the start point, as a previous positioning move would leave it; the
        # plant node gets the same position in metres, and each servo resets to the first reference.
        initial_m = self.plan.initial_positions_m(config.simulation["initial_offset_mm"])
        self.plant.set_positions_mm(initial_positions_mm(self.axes, initial_m))
        for a, start_mm in zip(self.axes, self.plan.start_mm, strict=True):
            self.controllers[a].reset(_through_si(start_mm))

    def run(self, kernels: str = "python") -> RunResult:
        """Run the program from tick 0 to the end of the dwell after the motion; an engine runs once.

        ``kernels``: ``"python"``, the servos' and plant's own Python code (the nodes' code, the
        reference); ``"compiled"``, the same ticks through numba (:mod:`cnc_bringup.compiled_engine`),
        equal to the last bit, where it applies (not with the cutting-force model); ``"auto"``,
        compiled where it applies and pays: in a process that has loaded the kernels already, or for a
        run of at least :data:`~cnc_bringup.preflight.AUTO_COMPILED_MIN_TICKS`; else Python. The choice
        changes no bit.
        """
        if kernels not in KERNELS:
            raise ValueError(f"kernels must be one of {', '.join(KERNELS)}, got {kernels!r}")
        if kernels == "auto":
            pays = compiled_kernels_pay(self.plan.ticks)
            kernels = "compiled" if pays and self.compiled_unsupported() is None else "python"
        if kernels == "compiled":
            from .compiled_engine import run_compiled

            return run_compiled(self)
        return self._run_python()

    def compiled_unsupported(self) -> str | None:
        """Why this run cannot go through the compiled kernels, or None when it can."""
        return CUTTING_NOT_COMPILED if self.plant.cutting is not None else None

    def _run_python(self) -> RunResult:
        """The tick loop on the cores' Python code (per-tick hot path: the engine's, every tick)."""
        n = self.plan.ticks
        # mm -> m -> mm as the graph's readers see the reference: element-wise IEEE products, the values
        # _through_si gives one by one.
        refs = (np.asarray(self.interpolator.position_mm, dtype=float) * 1e-3) * 1e3
        # Each tick's nine signals of each axis as raw doubles, appended per tick (element-wise numpy
        # stores cost more than the physics here): 8 bytes a value, where the tuples of Python floats
        # kept before cost about 40, and a 10-minute program's run held 1.4 KB a tick.
        signals = array("d")
        extend = signals.extend
        drives = [self.plant[a] for a in self.axes]
        pairs = list(zip(self.axes, drives, [self.controllers[a] for a in self.axes], strict=True))
        commands = dict.fromkeys(self.axes, 0.0)
        step = self.plant.step
        fault = None
        for k in range(n):
            if k % _REFERENCE_CHUNK_TICKS == 0:  # the reference as Python floats, a chunk at a time
                chunk = refs[k : k + _REFERENCE_CHUNK_TICKS].tolist()
            ref_k = chunk[k % _REFERENCE_CHUNK_TICKS]
            for i, (name, drive, ctl) in enumerate(pairs):
                xm_m = drive.measured_position_mm * 1e-3  # as the plant publishes it; the servo reads m*1e3
                wm = drive.measured_velocity_rad_s
                out = ctl.update(ref_k[i], xm_m * 1e3, wm)
                commands[name] = out.command_v
                # Disturbance over the period that ended at tick k (0 at tick 0), as /drive/true_state has it.
                extend(
                    (
                        xm_m,
                        wm,
                        drive.true_position_mm * 1e-3,
                        drive.true_velocity_rad_s,
                        drive.disturbance_torque_nm,
                        out.command_v,
                        out.estimated_position_mm,
                        out.estimated_velocity_rad_s,
                        out.estimated_disturbance_v,
                    )
                )
            if fault is None and (fault := self._first_trip(k)) is not None:
                self.plant.disable_amplifiers()  # before u(k) is applied, as the plant node does
                for _, _, ctl in pairs:  # and every servo told so before tick k + 1, as the plant tells them
                    ctl.set_amplifiers_enabled(False)
            step(commands)
        data = np.frombuffer(signals, dtype=float).reshape(n, len(self.axes), 9)
        return self.evaluate_signals(refs, data, fault)

    def evaluate_signals(self, refs, data, fault, compiled=False) -> RunResult:
        """The run's result from the reference (ticks × axes, mm) and each tick's nine signals of each
        axis (ticks × axes × 9: the encoder and true positions in m as the plant publishes them, the
        tachometer and true velocity, the disturbance torque, u and x^, w^, d^), as both loops keep them."""
        time_s = np.arange(len(data)) * self.config.sample_period_s
        # m -> mm element by element as the graph's readers convert (numpy's product is the IEEE one).
        return self.setup.evaluate(
            time_s,
            reference_after_abort(refs, fault),
            data[:, :, 0] * 1e3,
            data[:, :, 1],
            data[:, :, 2] * 1e3,
            data[:, :, 3],
            data[:, :, 4],
            data[:, :, 5],
            data[:, :, 6:9],
            fault,
            published_m={"feedback": data[:, :, 0], "true": data[:, :, 2]},
            compiled=compiled,
        )

    def _first_trip(self, k: int) -> dict | None:
        """The following-error trip of tick k (the first axis in stepping order), or None."""
        for a in self.axes:
            trip = self.controllers[a].following_error_trip
            if trip is not None:
                return trip_report(a, k, trip)
        return None


def reference_after_abort(refs: np.ndarray, fault: dict | None) -> np.ndarray:
    """The reference (ticks × axes, mm) as the interpolator node publishes it: after a trip at tick k
    the plant tells it the amplifiers are off, and it abandons its program, the reference of tick k
    held from the first tick it had not yet published (:func:`cnc_interpolator.lookahead.held_from_tick`
    with the node's lookahead); ``refs`` itself without a trip or when every tick was out already."""
    if fault is None:
        return refs
    run = RUN_PARAMETERS["interpolator"]
    k = int(fault["tick"])
    start = held_from_tick(k, len(refs), run["lookahead_ticks"].default, run["hold_lookahead_ticks"].default)
    if start >= len(refs):
        return refs
    held = refs.copy()
    held[start:] = refs[k]
    return held
