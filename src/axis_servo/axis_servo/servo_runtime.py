"""The servo's bookkeeping outside ROS: which axis it serves, each tick's reference paired with its feedback.

A servo process serves one axis, named by its namespace ``/axis_<a>`` (docs/node_graph.md): its
``command`` and ``estimate`` are published by relative name, so a servo in the wrong namespace would
publish where no plant listens. :func:`resolve_axis` refuses every such start with one line.

Per tick k the servo needs two messages that arrive in either order: the interpolator's reference of
tick k (published well ahead, buffered by stamp) and the plant's feedback of tick k. :class:`TickPairing`
holds both and hands out, in tick order, every tick whose pair is complete; it also says how long a
feedback has waited for its reference (the peer timeout) and, every few seconds while nothing arrives,
what the servo is waiting for. :func:`updated_strategy` applies the run-time switches of the strategy.
Nothing here imports rclpy.
"""

from __future__ import annotations

import math
import re
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import replace
from typing import TYPE_CHECKING, Any

from cnc_core.strategy import ControlStrategy
from cnc_core.timebase import FIRST_TICK, MAX_TICK_JUMP

if TYPE_CHECKING:
    from axis_servo.controller import AxisController

__all__ = [
    "MAX_FEEDBACK_JUMP_TICKS",
    "REJECTED_GRACE_S",
    "AxisError",
    "TickPairing",
    "apply_changes",
    "describe_controller",
    "resolve_axis",
    "updated_strategy",
]

#: A feedback stamped more than this many ticks after the expected one is refused
#: (:data:`cnc_core.timebase.MAX_TICK_JUMP`).
MAX_FEEDBACK_JUMP_TICKS = MAX_TICK_JUMP

#: How long the expected tick waits for a good feedback after its only one was refused (s): the plant
#: sends one feedback per tick, so none will come, and the run must stop within 2 s naming why. As long
#: as the plant's (:data:`drive_plant_sim.ticking.REJECTED_GRACE_S`): a good feedback can come that
#: late after a refused copy (the lockstep stands still for 0.2-0.6 s now and then).
REJECTED_GRACE_S = 1.0

#: The namespace a servo of axis a runs in.
_NAMESPACE = re.compile(r"/axis_([^/]+)")


class AxisError(ValueError):
    """The servo's axis is missing or inconsistent; ``str()`` is one line saying how to start it."""


def _start_line(axis: str) -> str:
    return f"ros2 run axis_servo servo --ros-args -r __ns:=/axis_{axis}"


def resolve_axis(namespace: str, axis_parameter: str, axis_names: Sequence[str]) -> str:
    """The axis a servo in ``namespace`` serves: ``axis_parameter``, or when empty the namespace's axis.

    Raises
    ------
    AxisError
        When the namespace is not ``/axis_<a>``, the parameter names another axis than the namespace,
        or the axis is not one of ``axis_names``.
    """
    match = _NAMESPACE.fullmatch(namespace)
    namespace_axis = match.group(1) if match else None
    axis = axis_parameter or namespace_axis
    if axis is not None and axis not in axis_names:
        raise AxisError(
            f"no axis {axis!r} on this machine (axis_names: {', '.join(axis_names)}): start one servo per "
            f"configured axis, e.g.  {_start_line(axis_names[0])}"
        )
    if namespace_axis is None:
        if namespace != "/":
            problem = f"namespace {namespace} is not /axis_<a>"
        elif axis is None:
            problem = "no axis"
        else:
            problem = f"axis {axis!r} outside its namespace /axis_{axis}"
        raise AxisError(f"{problem}: start it as  {_start_line(axis or axis_names[0])}")
    if axis != namespace_axis:
        raise AxisError(
            f"axis {axis!r} disagrees with the namespace {namespace}: drop -p axis:={axis} or start it "
            f"as  {_start_line(axis)}"
        )
    return axis


class TickPairing:
    """The references (by tick) and the feedbacks waiting for theirs, released in tick order.

    Parameters
    ----------
    report_period_s
        :meth:`waiting_for` says what is missing at most this often, and only after this long without
        a feedback.
    clock
        Monotonic time in seconds (``time.monotonic``; a test passes its own).
    """

    def __init__(self, report_period_s: float = 3.0, clock: Callable[[], float] = time.monotonic) -> None:
        self.references: dict[int, float] = {}  #: tick -> reference (mm)
        self.pending: dict[int, tuple[float, float]] = {}  #: tick -> (xm mm, wm rad/s) awaiting its reference
        self.next_tick: int | None = None  #: the tick expected next (None before the first)
        self.pending_since_s: float | None = None  #: since when a feedback waits for its reference
        self.refused: tuple[float, str] | None = None  #: (since, why) the expected feedback was refused
        self.report_period_s = report_period_s
        self._clock = clock
        self._last_feedback_s = self._last_report_s = clock()

    def reference_problem(self, tick: int) -> str | None:
        """Why a reference of ``tick`` is refused, or None: one is buffered or its tick already computed
        (the first wins, so a stray message cannot replace the interpolator's), or it is stamped before
        the run's first tick."""
        if tick < FIRST_TICK:
            return f"reference of tick {tick}, before the run's first tick {FIRST_TICK}"
        if tick in self.references or self.next_tick is not None and tick < self.next_tick:
            return f"reference of tick {tick} again"
        return None

    def add_reference(self, tick: int, reference_mm: float) -> bool:
        """Buffer the reference of ``tick``; True when a feedback is waiting (call :meth:`pop_ready`).

        A NaN or inf reference is dropped (False): the tick waits for a usable one or the peer timeout."""
        if self.next_tick is not None and tick < self.next_tick or not math.isfinite(reference_mm):
            return False  # already past it, or unusable
        self.references[tick] = reference_mm
        return bool(self.pending)

    def feedback_problem(self, tick: int) -> str | None:
        """Why a feedback of ``tick`` is refused (already computed, before the run's first tick, or too
        far ahead of the one expected), or None.

        The first expected is tick 0, where every run starts (the plant's first /clock): a stray message
        that reached a servo before the plant's tick 0, stamped in the past or the future, would
        otherwise become its first tick and leave it waiting for a reference that never comes."""
        expected = FIRST_TICK if self.next_tick is None else self.next_tick
        if tick < FIRST_TICK:
            return f"feedback of tick {tick}, before the run's first tick {FIRST_TICK}"
        if tick < expected:
            return f"feedback of tick {tick} again (expected {expected})"
        if tick > expected + MAX_FEEDBACK_JUMP_TICKS:
            return f"feedback of tick {tick} from the future (expected {expected})"
        return None

    def note_refused_feedback(self, tick: int | None, reason: str) -> None:
        """A feedback of ``tick`` (None: unreadable stamp) was refused: if it was the expected one and
        no good one of that tick is here yet, the expected tick has :data:`REJECTED_GRACE_S` for a good
        one (see :meth:`refused_overdue`).

        A good feedback already waiting for its reference settles the tick: a bad copy after it (the CI
        saw one at tick 0, whose reference came late) must not fault a servo that has what it needs."""
        expected = FIRST_TICK if self.next_tick is None else self.next_tick
        if self.refused is None and tick in (None, expected) and expected not in self.pending:
            self.refused = (self._clock(), reason)

    def refused_overdue(self) -> str | None:
        """Why the servo cannot go on: its expected feedback was refused and no good one followed."""
        if self.refused is None or self._clock() - self.refused[0] <= REJECTED_GRACE_S:
            return None
        tick = "the first tick" if self.next_tick is None else f"tick {self.next_tick}"
        return f"the only /drive/feedback of {tick} was rejected: {self.refused[1]}"

    def add_feedback(self, tick: int, position_mm: float, velocity_rad_s: float) -> bool:
        """Queue the feedback of ``tick``; False (ignored) when that tick was already computed or a value
        is NaN or inf (it would make the Kalman state NaN for the rest of the run)."""
        if self.next_tick is not None and tick < self.next_tick:
            return False
        if not (math.isfinite(position_mm) and math.isfinite(velocity_rad_s)):
            return False
        self.pending[tick] = (position_mm, velocity_rad_s)
        self.refused = None
        now = self._clock()
        self._last_feedback_s = now
        if self.pending_since_s is None:
            self.pending_since_s = now
        return True

    def pop_ready(self) -> tuple[int, float, float, float, int | None] | None:
        """The earliest waiting tick if its reference is here: ``(k, ref mm, xm mm, wm rad/s, expected)``.

        ``expected`` is the tick that was due (None for the first tick, k unless feedback jumped). The
        tick counts as computed from here on: its reference and every older one are dropped.
        """
        pending = self.pending
        if not pending:
            return None
        k = min(pending)
        refs = self.references
        ref = refs.get(k)
        if ref is None:
            return None
        xm, wm = pending.pop(k)
        del refs[k]
        # References arrive in tick order, so the stale ones are at the front of the dict; scanning the
        # whole dict instead would cost the whole lookahead (10 000 entries) every tick.
        while refs:
            oldest = next(iter(refs))
            if oldest > k:
                break
            del refs[oldest]
        expected = self.next_tick
        self.next_tick = k + 1
        self.pending_since_s = self._clock() if pending else None
        return k, ref, xm, wm, expected

    def overdue_tick(self, timeout_s: float) -> int | None:
        """The tick whose feedback has waited longer than ``timeout_s`` for its reference (0: never)."""
        since = self.pending_since_s
        if since is None or timeout_s <= 0 or self._clock() - since <= timeout_s:
            return None
        return min(self.pending)

    def waiting_for(self) -> str | None:
        """What the servo waits for, once per ``report_period_s`` without feedback; None otherwise."""
        now = self._clock()
        if now - max(self._last_feedback_s, self._last_report_s) < self.report_period_s:
            return None
        self._last_report_s = now
        if self.pending:
            return f"/cnc/reference of tick {min(self.pending)} (the interpolator; its feedback is here)"
        if self.next_tick is not None:
            return f"/drive/feedback of tick {self.next_tick} (the plant)"
        if self.references:
            return "/drive/feedback of the first tick (the plant)"
        return "/cnc/reference (the interpolator) and /drive/feedback (the plant)"


#: The run-time switches of the strategy: parameter -> field of :class:`ControlStrategy`.
_SWITCHES = {
    f"controller.{name}": name for name in ("disturbance_cancellation", "zpetc", "friction_feedforward")
}


def updated_strategy(strategy: ControlStrategy, changes: Mapping[str, Any]) -> ControlStrategy:
    """``strategy`` with the switches among ``changes`` (``controller.zpetc``, ...) applied."""
    return replace(
        strategy, **{field: bool(changes[key]) for key, field in _SWITCHES.items() if key in changes}
    )


def apply_changes(controller: AxisController, axis: str, changes: Mapping[str, Any]) -> list[str]:
    """Apply the run-time changes the schema accepted (strategy switches, this axis' α); what changed."""
    done = []
    strategy = updated_strategy(controller.strategy, changes)
    if strategy != controller.strategy:
        controller.set_strategy(strategy)
        done.append(f"strategy now {strategy}, delay {controller.delay_steps} tick(s)")
    alpha = changes.get(f"axes.{axis}.friction_compensation_alpha")
    if alpha is not None:
        controller.set_friction_feedforward(replace(controller.friction_feedforward, alpha=float(alpha)))
        done.append(f"friction_compensation_alpha now {alpha}")
    return done


def describe_controller(axis: str, controller: AxisController) -> str:
    """The servo's start-up line: its axis, strategy, α and the ZPETC's delay."""
    return (
        f"servo of axis {axis}: strategy {controller.strategy}, "
        f"alpha {controller.friction_feedforward.alpha}, delay {controller.delay_steps} tick(s)"
    )
