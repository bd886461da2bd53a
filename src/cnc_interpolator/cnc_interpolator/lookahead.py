"""What the interpolator node publishes ahead of the plant's clock, and when: its bookkeeping, no rclpy.

Tick ``k`` of the reference is the interpolator's sample of tick ``k`` of a program started at
``start_tick`` (sample ``k - start_tick``), in SI units: positions in metres (``mm * 1e-3``), velocities
in m/s (``mm/s * 1e-3``). Multiply, never divide: the in-process engine applies the same conversion,
and the graph and the engine see bit for bit the same numbers. Before the start the start point is
held, past the end of the program the end point, both at zero velocity.

Timing. Ticks of a started program go out up to ``lookahead_ticks`` ahead of the clock; ticks that
only hold a point at rest (before the start, past the end) only ``min(hold_lookahead_ticks,
lookahead_ticks)`` ahead (:func:`last_tick_allowed`). Each tick goes out exactly once, in order: a
program starts, and a newly loaded one is placed, at the first tick not yet published, so that the
references already sent are never rewritten.

Abort. When the amplifiers go off at tick ``k`` (an e-stop, a following-error trip, a plant fault: the
plant tells the interpolator then, as it tells the servos), :meth:`ReferenceStream.abort` abandons the
program: every tick not yet published holds the reference of tick ``k`` at rest, from the tick after
those due at clock ``k`` on (:func:`held_from_tick`), for the rest of the run. What went out before
cannot be recalled; the servos ignore every reference from the amplifiers' off on, and hold their axes
where they stopped for the rest of the run (``axis_servo.controller``). The program does not resume
when the amplifiers come on again.
"""

from __future__ import annotations

from typing import Any

from cnc_interpolator.interpolator import Interpolator

__all__ = ["Program", "ReferenceStream", "held_from_tick", "last_tick_allowed"]


def last_tick_allowed(
    clock_tick: int, end_tick: int | None, lookahead_ticks: int, hold_lookahead_ticks: int
) -> int:
    """The last reference tick the interpolator publishes once ``/clock`` has reached ``clock_tick``.

    Ticks of the program (up to ``end_tick``, the absolute tick count through its end; None before the
    start) go out ``lookahead_ticks`` ahead, ticks that only hold a point at rest
    ``min(hold_lookahead_ticks, lookahead_ticks)`` ahead: sending 10 s of a resting reference costs every
    reader of ``/cnc/reference`` a message per tick and tells the servos nothing new. ``clock_tick`` is
    -1 before the first ``/clock``.
    """
    near = clock_tick + min(hold_lookahead_ticks, lookahead_ticks)
    if end_tick is None:  # not started: the start point is held
        return near
    return min(clock_tick + lookahead_ticks, max(near, end_tick - 1))


def held_from_tick(abort_tick: int, end_tick: int, lookahead_ticks: int, hold_lookahead_ticks: int) -> int:
    """The first tick an abort at clock ``abort_tick`` holds: the first not yet published once the ticks
    due at that clock went out. The engine's emulation of :meth:`ReferenceStream.abort` for a program
    started at tick 0 that ends at ``end_tick``."""
    return last_tick_allowed(abort_tick, end_tick, lookahead_ticks, hold_lookahead_ticks) + 1


class Program:
    """A loaded program: per-tick references in SI units and its placement on the tick clock.

    Parameters
    ----------
    path
        What the program was loaded from (``circle``, ``diamond`` or a G-code file).
    interpolator
        Its sampled reference.
    """

    def __init__(self, path: str, interpolator: Interpolator) -> None:
        self.path = path
        state = interpolator.sampled  # position and velocity from one sampling
        self.position_m = (state.position_mm * 1e-3).tolist()
        self.velocity_m_s = (state.velocity_mm_s * 1e-3).tolist()
        self.num_samples = interpolator.num_samples
        self.sample_period_s = interpolator.settings.sample_period_s
        self.motion_ticks = (interpolator.motion_start_tick, interpolator.motion_end_tick)
        self.start_tick: int | None = None  #: absolute tick of sample 0; None before the start
        self._rest = [0.0] * len(self.position_m[0])
        self.held_from: int | None = None  #: from this tick on the reference holds ``_held``, at rest
        self._held: list[float] = self.position_m[0]

    @property
    def started(self) -> bool:
        return self.start_tick is not None

    @property
    def end_tick(self) -> int | None:
        """Absolute tick count through the program's end (None before the start)."""
        return None if self.start_tick is None else self.start_tick + self.num_samples

    def reference(self, k: int) -> tuple[list[float], list[float]]:
        """Reference of absolute tick ``k``: ``(position_m, velocity_m_s)``."""
        if self.held_from is not None and k >= self.held_from:
            return self._held, self._rest
        if self.start_tick is None or k < self.start_tick:
            return self.position_m[0], self._rest
        i = k - self.start_tick
        if i >= self.num_samples:
            return self.position_m[-1], self._rest
        return self.position_m[i], self.velocity_m_s[i]


class ReferenceStream:
    """The ticks published so far, the program they come from, and which ticks are due next.

    Parameters
    ----------
    program
        The first program.
    lookahead_ticks, hold_lookahead_ticks
        How far ahead of the clock ticks of a program and resting ticks go out (the latter capped at
        the former).
    autostart
        Start ``program`` at tick 0 (else it holds its start point until :meth:`start`).
    """

    def __init__(
        self, program: Program, lookahead_ticks: int, hold_lookahead_ticks: int, autostart: bool
    ) -> None:
        self.lookahead_ticks = lookahead_ticks
        self.hold_lookahead_ticks = min(hold_lookahead_ticks, lookahead_ticks)
        self.next_tick = 0  #: the first tick not yet published
        self.program = program
        if autostart:
            program.start_tick = 0

    def due(self, clock_tick: int) -> range:
        """The ticks to publish, in order, once ``/clock`` has reached ``clock_tick``; they count as sent."""
        prog = self.program
        end = prog.end_tick if prog.held_from is None else prog.held_from  # an abandoned one is at rest
        last = last_tick_allowed(clock_tick, end, self.lookahead_ticks, self.hold_lookahead_ticks)
        ticks = range(self.next_tick, last + 1)
        if ticks:
            self.next_tick = last + 1
        return ticks

    def running(self) -> bool:
        """A program is started, not abandoned, and its last tick is not yet published."""
        end = self.program.end_tick
        return end is not None and self.next_tick < end and self.program.held_from is None

    def abort(self, clock_tick: int) -> str:
        """The amplifiers went off at ``clock_tick`` (the ticks due at that clock are out): abandon a
        program the clock has not yet run through (its last tick may be out already), holding the
        reference of ``clock_tick`` from the first tick not yet published; returns what was done (see
        the module docstring)."""
        prog = self.program
        end = prog.end_tick
        if end is None or clock_tick >= end or prog.held_from is not None:  # not started, over, or abandoned
            return f"amplifiers off at tick {clock_tick}: no program running, nothing to abort"
        prog._held = prog.reference(clock_tick)[0]
        prog.held_from = self.next_tick
        sent = (
            f" (ticks up to {self.next_tick - 1} were out already)" if self.next_tick > clock_tick + 1 else ""
        )
        return (
            f"program {prog.path!r} aborted at tick {clock_tick} (amplifiers off): the reference of that "
            f"tick held from tick {self.next_tick} on{sent}; it does not resume"
        )

    def describe(self) -> str:
        """The program and whether it runs, for the log and the services' answers."""
        prog = self.program
        state = f"started at tick {prog.start_tick}" if prog.started else "waiting for ~/start"
        return f"{prog.path!r}: {prog.num_samples} ticks, {state}"

    def start(self) -> tuple[bool, str]:
        """Start the program at the first tick not yet published; ``(success, message)``."""
        prog = self.program
        if prog.started:
            return False, f"program {prog.path!r} already started at tick {prog.start_tick}"
        prog.start_tick = self.next_tick
        return True, f"program {prog.path!r} starts at tick {prog.start_tick}"

    def load_refusal(self) -> str | None:
        """Why no program may be loaded now (while one runs), or None."""
        if not self.running():
            return None
        prog = self.program
        return f"program {prog.path!r} is running (ticks up to {prog.end_tick - 1}); load refused"

    def load(self, program: Program, autostart: bool) -> str:
        """Replace the program (see :meth:`load_refusal`); returns what was loaded."""
        self.program = program
        if autostart:
            program.start_tick = self.next_tick
        return f"loaded {self.describe()}"

    def info(self) -> dict[str, Any]:
        """The program's placement on the tick clock: the JSON object of ``/cnc/program_info``.

        ``num_samples`` is the absolute tick count through the program's end (``start_tick`` + the
        interpolator's sample count): a run of that many plant ticks covers the whole program.
        ``motion_start_tick`` and ``motion_end_tick`` (the first tick at rest again) are absolute. Before
        the start ``started`` is false and those three are None.
        """
        prog = self.program
        motion_start = motion_end = None
        if prog.start_tick is not None:
            motion_start, motion_end = (prog.start_tick + k for k in prog.motion_ticks)
        return {
            "path": prog.path,
            "sample_period_s": prog.sample_period_s,
            "started": prog.started,
            "start_tick": prog.start_tick,
            "num_samples": prog.end_tick,
            "motion_start_tick": motion_start,
            "motion_end_tick": motion_end,
            "program_ticks": prog.num_samples,
            "lookahead_ticks": self.lookahead_ticks,
            "hold_lookahead_ticks": self.hold_lookahead_ticks,
        }
