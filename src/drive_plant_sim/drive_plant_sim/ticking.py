"""The plant node's tick bookkeeping, without rclpy (docs/node_graph.md, "Time").

:class:`StartGate` decides when tick 0 may go out: every peer matched, and for a settle time already,
and says every few seconds what it still waits for. :class:`LockstepTicks` holds the commands of tick k
as they come in, says when every axis' command is there, advances, stops after ``ticks`` and names what
is missing when the peer timeout runs out. :class:`RecorderBackpressure` holds the lockstep back while
a recorder lags too far behind to be sure of every sample. :class:`WallClockTicks` applies the newest
command at each wall-timer tick and keeps the tick-period and deadline statistics. The node
(:mod:`drive_plant_sim.plant_node`) gives them the times and peer counts and does the ROS side.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = [
    "REJECTED_GRACE_S",
    "LockstepTicks",
    "RecorderBackpressure",
    "StartGate",
    "WallClockTicks",
    "tick_book",
]

#: How long the current tick waits for a good command of an axis whose command of that tick was refused
#: (s). The servo sends one command per tick: when the only one was refused (NaN, wrong name, ...) nothing
#: else will come, and the run must stop within 2 s naming it, not after the peer timeout. A good command
#: that follows the refused one (an injected message beside a healthy servo) may still take a while: the
#: lockstep stands still for 0.2-0.6 s now and then (a tick held for the recorder; the start-up), and a
#: grace of 0.5 s once faulted a healthy servo whose feedback was that late (the clean-clone CI run).
REJECTED_GRACE_S = 1.0


def _command_topic(axis: str) -> str:
    return f"/axis_{axis}/command (axis {axis})"


def _not_finite(axis: str, tick: int, command_v: float) -> str:
    return f"/axis_{axis}/command for tick {tick}: effort {command_v} V is not finite: ignored"


class StartGate:
    """Whether tick 0 may go out, what is still missing, and when to say so.

    Parameters
    ----------
    axes : Sequence[str]
        The plant's axes: each needs a command publisher (its servo).
    wait_for_subscribers : int
        ``/drive/feedback`` readers needed (0: one per axis, the servos). Those beyond the servos (a
        monitor, a recorder) read the true state too: ``/drive/true_state`` needs as many readers.
    startup_timeout_s : float
        A peer still missing this long after the first poll is a fault (0: wait for ever).
    settle_s : float, optional
        How long every peer must have been matched before tick 0: a reader that has not yet matched the
        plant's writer at its own end drops what it is sent (volatile), and a servo that misses tick 0
        stalls the run.
    report_period_s : float, optional
        While a peer is missing, what is missing is reported at the first poll and then this often.
    """

    def __init__(
        self,
        axes: Sequence[str],
        wait_for_subscribers: int,
        startup_timeout_s: float,
        settle_s: float = 0.3,
        report_period_s: float = 3.0,
    ) -> None:
        self.axes = tuple(axes)
        self.feedback_readers = wait_for_subscribers or len(self.axes)
        self.true_state_readers = max(self.feedback_readers - len(self.axes), 0)
        self.startup_timeout_s = startup_timeout_s
        self.settle_s = settle_s
        self.report_period_s = report_period_s
        self._first_poll_s: float | None = None
        self._matched_since_s: float | None = None
        self._next_report_s: float | None = None

    def describe(self) -> str:
        """What the gate waits for, in one line."""
        return (
            f"{self.feedback_readers} /drive/feedback reader(s), {self.true_state_readers} /drive/true_state "
            f"reader(s) and a publisher of " + ", ".join(_command_topic(a) for a in self.axes)
        )

    def missing(
        self,
        feedback_readers: int,
        true_state_readers: int,
        command_publishers: Mapping[str, int],
        others: Sequence[str] = (),
    ) -> list[str]:
        """What is not matched yet, given the matched counts and the ``others`` the node found missing
        itself (empty when every peer is there)."""
        out = list(others)
        if feedback_readers < self.feedback_readers:
            out.append(f"/drive/feedback readers {feedback_readers}/{self.feedback_readers}")
        if true_state_readers < self.true_state_readers:
            out.append(f"/drive/true_state readers {true_state_readers}/{self.true_state_readers}")
        out += [f"a publisher of {_command_topic(a)}" for a in self.axes if command_publishers[a] < 1]
        return out

    def poll(self, missing: Sequence[str], now_s: float) -> tuple[bool, str | None]:
        """Note what is ``missing`` at ``now_s``; return (tick 0 may go out, a line to log or None)."""
        if self._first_poll_s is None:
            self._first_poll_s = self._next_report_s = now_s
        if missing:
            self._matched_since_s = None
            if now_s < self._next_report_s:
                return False, None
            self._next_report_s = now_s + self.report_period_s
            waited_s = now_s - self._first_poll_s
            return False, f"waiting for peers ({waited_s:.0f} s): missing " + "; ".join(missing)
        if self._matched_since_s is None:
            self._matched_since_s = now_s
        return now_s - self._matched_since_s >= self.settle_s, None

    def check(
        self,
        feedback_readers: int,
        true_state_readers: int,
        command_publishers: Mapping[str, int],
        now_s: float,
        others: Sequence[str] = (),
    ) -> tuple[bool, str | None, str | None]:
        """:meth:`missing` and :meth:`poll` at ``now_s``, and :meth:`timed_out`: (tick 0 may go out, a
        line to log or None, the fault of a start-up timeout or None)."""
        missing = self.missing(feedback_readers, true_state_readers, command_publishers, others)
        ready, report = self.poll(missing, now_s)
        fault = None
        if not ready and self.timed_out(now_s):
            fault = "peers not matched within startup_timeout_s: " + "; ".join(missing)
        return ready, report, fault

    def timed_out(self, now_s: float) -> bool:
        """A peer has been missing for longer than ``startup_timeout_s`` (never when it is 0)."""
        return (
            self.startup_timeout_s > 0.0
            and self._first_poll_s is not None
            and self._matched_since_s is None
            and now_s - self._first_poll_s > self.startup_timeout_s
        )


class _TickBook:
    """What both tick books keep: the axes, the ticks to run (0: until shut down), the current tick,
    whether the run has started and finished, and the commands received."""

    def __init__(self, axes: Sequence[str], ticks: int) -> None:
        self.axes = tuple(axes)
        self.ticks = ticks
        self.tick = 0
        self.started = False
        self.finished = False
        self.commands_received = 0

    def clear(self) -> None:
        raise NotImplementedError

    def stop(self) -> None:
        """End the run at the current tick (a shutdown before ``ticks``): no further step."""
        self.clear()
        self.finished = self.started


class LockstepTicks(_TickBook):
    """Lockstep: tick k advances when u(k) of every axis is in; ``ticks`` ticks, then finished.

    Parameters
    ----------
    axes : Sequence[str]
        Every axis whose command tick k needs.
    ticks : int
        Ticks to run (0: until shut down).
    peer_timeout_s : float
        Without progress for this long the tick's missing commands are a fault (0: never).
    clock : Callable[[], float], optional
        Seconds of a monotonic clock (what the watchdog measures progress with).
    """

    def __init__(
        self,
        axes: Sequence[str],
        ticks: int,
        peer_timeout_s: float,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        super().__init__(axes, ticks)
        self.peer_timeout_s = peer_timeout_s
        self._clock = clock
        self._commands: dict[str, float] = {}
        self._rejected: dict[str, tuple[float, str]] = {}  #: axis -> (when, why) its command was refused
        self._progress_s = 0.0

    def start(self) -> None:
        """Tick 0 goes out now."""
        self.started = True
        self._progress_s = self._clock()

    def offer(self, axis: str, tick: int, command_v: float) -> str | None:
        """Take u(``tick``) of ``axis``; return why it is refused, or None (a NaN or inf never reaches
        the DAC: it is refused here, and the tick waits for a usable command or the peer timeout)."""
        self.commands_received += 1
        if not math.isfinite(command_v):
            return _not_finite(axis, tick, command_v)
        if tick != self.tick or not self.started:
            return f"/axis_{axis}/command for tick {tick} while at tick {self.tick}: ignored"
        if axis in self._commands:
            return f"second /axis_{axis}/command for tick {tick}: ignored"
        self._commands[axis] = command_v
        return None

    def note_rejected(self, axis: str, tick: int | None, reason: str) -> None:
        """A command of ``axis`` stamped ``tick`` (None: unreadable) was refused: if that is the current
        tick, which still lacks the axis' command, a good one has :data:`REJECTED_GRACE_S` to come."""
        current = tick is None or tick == self.tick
        if current and self.started and not self.finished and axis not in self._commands:
            self._rejected.setdefault(axis, (self._clock(), reason))

    def progress(self) -> tuple[int, bool, int]:
        """(tick, finished, refused commands): what a wait for the current tick is woken by a change of."""
        return self.tick, self.finished, len(self._rejected)

    def due(self) -> bool:
        """Every command of the current tick is in."""
        return len(self._commands) == len(self.axes)

    def wait_s(self) -> float | None:
        """How long to wait for the current tick before :meth:`overdue` is worth asking (None: no limit)."""
        limits = [t for t in (self.peer_timeout_s, REJECTED_GRACE_S if self._rejected else 0.0) if t > 0]
        return min(limits) if limits else None

    def advance(self) -> dict[str, float]:
        """The commands to apply over the current tick; the tick is then the next one."""
        commands, self._commands = self._commands, {}
        self._rejected = {}
        self.tick += 1
        self.finished = 0 < self.ticks <= self.tick
        self._progress_s = self._clock()
        return commands

    def resume(self) -> None:
        """The current tick goes out only now (it was held back): its peers' time starts now."""
        self._progress_s = self._clock()

    def missing_commands(self) -> list[str]:
        """The command topics the current tick still lacks."""
        return [_command_topic(a) for a in self.axes if a not in self._commands]

    def overdue(self) -> str | None:
        """The fault when the current tick has waited longer than ``peer_timeout_s``, else None."""
        if not self.started or self.finished:
            return None
        now_s = self._clock()
        for axis, (since_s, reason) in self._rejected.items():
            if axis not in self._commands and now_s - since_s > REJECTED_GRACE_S:
                return (
                    f"the only command of tick {self.tick} from {_command_topic(axis)} was rejected: {reason}"
                )
        waited_s = now_s - self._progress_s
        if not self.peer_timeout_s > 0.0 or waited_s <= self.peer_timeout_s:
            return None
        return self.timeout_reason()

    def timeout_reason(self) -> str:
        """Why the run stopped waiting: the tick and the commands it lacks."""
        return (
            f"no command for tick {self.tick} within peer_timeout_s = {self.peer_timeout_s:g} s from: "
            + ", ".join(self.missing_commands())
        )

    def clear(self) -> None:
        """Forget the commands held (the plant faulted and holds)."""
        self._commands, self._rejected = {}, {}


@dataclass
class RecorderBackpressure:
    """Whether the lockstep must wait for a recorder before it publishes tick k.

    A reliable KEEP_LAST publisher keeps only its ``depth`` newest samples (:data:`PUBLISHER_DEPTH
    <cnc_ros.contract.PUBLISHER_DEPTH>`, 10 000 ticks): once it has written that many more, a sample a
    slow reader has not yet acknowledged is gone. The recorder runs niced, off the critical path; on a
    loaded 2-core host it fell more than 10 s behind an 18 s program and lost 16 commands. So the plant
    holds tick k while a per-tick topic the recorder has a publisher of holds fewer than
    ``k - max_lag_ticks`` messages in the recorder (its ``/recorder/progress``, 5 Hz, counts what it
    has written: conservative). The held-back tick is published once the recorder catches up; timing
    and results are otherwise untouched (the engine's numbers, bit for bit).

    No recorder, no progress: no wait. A recorder whose counts stop growing for ``silence_s`` while the
    plant waits is given up (:meth:`silent` says why, once): the machine runs on without it.

    Parameters
    ----------
    topics : Sequence[str]
        The per-tick topics (one message per tick) whose counts bound the lag.
    max_lag_ticks : int
        The largest lag allowed (0: never wait).
    silence_s : float
        Seconds without growing counts after which a lagging recorder is given up (0: never).
    clock : Callable[[], float], optional
        Seconds of a monotonic clock.
    """

    topics: Sequence[str]
    max_lag_ticks: int
    silence_s: float
    clock: Callable[[], float] = time.monotonic
    #: the fewest messages of a per-tick topic the recorder holds (None: no report yet)
    recorded: int | None = field(default=None, init=False)
    given_up: bool = field(default=False, init=False)
    waits: int = field(default=0, init=False)  #: ticks held back

    def __post_init__(self) -> None:
        self.topics = tuple(self.topics)
        self.max_lag_ticks, self.silence_s = int(self.max_lag_ticks), float(self.silence_s)
        self._changed_s = self.clock()

    def on_progress(self, counts: Mapping[str, int], publishers: Mapping[str, int]) -> None:
        """A ``/recorder/progress``: messages held and publishers matched, per topic. Topics without a
        publisher (a graph without a monitor) do not count."""
        held = [int(counts.get(t, 0)) for t in self.topics if publishers.get(t, 0) > 0]
        recorded = min(held) if held else None
        if recorded != self.recorded:
            self.recorded, self._changed_s = recorded, self.clock()

    def holds_back(self, tick: int) -> bool:
        """Tick ``tick`` must wait: the recorder is more than ``max_lag_ticks`` behind it."""
        if self.max_lag_ticks <= 0 or self.recorded is None or self.given_up:
            return False
        return tick - self.recorded > self.max_lag_ticks

    def silent(self) -> str | None:
        """Why the recorder is given up (its counts stood still for ``silence_s``), once; else None."""
        if self.given_up or self.silence_s <= 0 or self.clock() - self._changed_s <= self.silence_s:
            return None
        self.given_up = True
        return (
            f"the recorder's counts stood at {self.recorded} for {self.silence_s:g} s: running on without "
            "waiting for it (its recording may lack samples from here on)"
        )


def recorder_backpressure(
    per_tick: Sequence[str], clock_mode: str, run: Mapping[str, Any]
) -> RecorderBackpressure:
    """The plant's wait for its recorder, from its run parameters (``recorder_max_lag_ticks``,
    ``peer_timeout_s`` as the silence); in lockstep only: a wall clock does not wait for anybody."""
    lag = run["recorder_max_lag_ticks"] if clock_mode == "lockstep" else 0
    return RecorderBackpressure(per_tick, lag, run["peer_timeout_s"])


class WallClockTicks(_TickBook):
    """Wall clock: each timer tick applies the newest command of every axis; a late one is a miss.

    Parameters
    ----------
    axes : Sequence[str]
        The plant's axes.
    ticks : int
        Ticks to run (0: until shut down).
    watchdog_ns : int, optional
        The command watchdog (0: never): the amplifiers go off no later than this long after an axis'
        newest command came, i.e. at the first timer tick from which one more period without a newer
        one would exceed it (:meth:`overdue`). Measured on the monotonic clock from the command's
        arrival, against the plant's own ticks, not against the other servos: a servo that is dead, or
        stalled that long, leaves its amplifier on a stale command either way. Armed for each axis by
        its first command (a servo that dies before it is the runner's to see: its process exits).
    period_ns : int, optional
        The sample period (ns).
    clock_ns : Callable[[], int], optional
        The monotonic clock (ns) each command's arrival is read from; the timer ticks pass their own.
    """

    def __init__(
        self,
        axes: Sequence[str],
        ticks: int,
        watchdog_ns: int = 0,
        period_ns: int = 1_000_000,
        clock_ns: Callable[[], int] = time.perf_counter_ns,
    ) -> None:
        super().__init__(axes, ticks)
        self.watchdog_ns = watchdog_ns
        self.period_ns = period_ns
        self._clock_ns = clock_ns
        self.deadline_misses = 0
        self.misses_by_axis = dict.fromkeys(self.axes, 0)
        self._held = dict.fromkeys(self.axes, 0.0)
        self._newest_tick = dict.fromkeys(self.axes, -1)
        self._newest_at_ns: dict[str, int | None] = dict.fromkeys(self.axes, None)
        self.longest_silence_ns = dict.fromkeys(self.axes, 0)  #: at a timer tick, since the newest command
        self._periods_ns: list[int] = []
        self._last_ns: int | None = None
        self._silent: str | None = None  #: the watchdog's reason, from the timer tick that tripped it

    def start(self) -> None:
        """The wall timer runs from now on; its first tick publishes tick 0."""
        self.started = True

    def offer(self, axis: str, tick: int, command_v: float) -> str | None:
        """Hold u(``tick``) of ``axis`` if it is the newest yet; refuse a NaN or inf (the command held
        before stays) and one stamped after the current tick (held, it would shadow every real command
        until the run reached its stamp)."""
        self.commands_received += 1
        if not math.isfinite(command_v):
            return _not_finite(axis, tick, command_v)
        if tick > self.tick:
            return f"/axis_{axis}/command for tick {tick} while at tick {self.tick}: from the future"
        if tick > self._newest_tick[axis]:
            self._newest_tick[axis] = tick
            self._held[axis] = command_v
            self._newest_at_ns[axis] = self._clock_ns()
        return None

    def _watch(self, now_ns: int) -> None:
        """The watchdog at a timer tick: an axis silent so long that the next period would pass the
        limit is named, with how long it was silent and the tick of its last command."""
        for a in self.axes:
            at = self._newest_at_ns[a]
            if at is None:
                continue
            silence = now_ns - at
            self.longest_silence_ns[a] = max(self.longest_silence_ns[a], silence)
            if self.watchdog_ns > 0 and self._silent is None and silence + self.period_ns > self.watchdog_ns:
                self._silent = (
                    f"no command on {_command_topic(a)} for {silence * 1e-6:.1f} ms at tick {self.tick} "
                    f"(command_watchdog_ms = {self.watchdog_ns * 1e-6:g}): its last was for tick "
                    f"{self._newest_tick[a]}"
                )

    def command_ages(self, now_ns: int) -> str:
        """Each axis' newest command and how long ago (at ``now_ns``) it came, for the log of a stop."""
        ages = []
        for a in self.axes:
            at = self._newest_at_ns[a]
            since = "none yet" if at is None else f"{(now_ns - at) * 1e-6:.1f} ms before"
            ages.append(f"{_command_topic(a)} last for tick {self._newest_tick[a]}, {since}")
        return "; ".join(ages)

    def note_rejected(self, axis: str, tick: int | None, reason: str) -> None:
        """Nothing to do: the newest good command stays held (a deadline miss if none came)."""

    def overdue(self) -> str | None:
        """The watchdog: why the run must stop (an axis silent for about ``watchdog_ns``), or None."""
        return None if self.finished else self._silent

    def due(self) -> bool:
        """Never on a command: the timer drives the ticks."""
        return False

    def on_timer(self, now_ns: int) -> bool:
        """A timer tick at ``now_ns``: True when the plant advances, False for the first (tick 0 only)."""
        if self._last_ns is None:
            self._last_ns = now_ns
            return False
        self._periods_ns.append(now_ns - self._last_ns)
        self._last_ns = now_ns
        self._watch(now_ns)
        missed = [a for a in self.axes if self._newest_tick[a] != self.tick]
        if missed:
            self.deadline_misses += 1
            for a in missed:
                self.misses_by_axis[a] += 1
        return True

    def advance(self) -> dict[str, float]:
        """The held commands (the newest of every axis) for the current tick; then the next tick."""
        self.tick += 1
        self.finished = 0 < self.ticks <= self.tick
        return dict(self._held)

    def clear(self) -> None:
        """Hold zero commands (the plant faulted)."""
        self._held = dict.fromkeys(self.axes, 0.0)

    def report(self, wall_s: float) -> tuple[str, bool, dict[str, str]]:
        """The run's :meth:`statistics` with ``wall_s``: (a log line, no deadline missed, the values as
        text for /diagnostics)."""
        stats = {**self.statistics(), "wall_s": wall_s}
        line = "wall-clock timing: " + ", ".join(f"{k} {v:.4g}" for k, v in stats.items())
        return line, stats["deadline_misses"] == 0, {k: f"{v:.6g}" for k, v in stats.items()}

    def statistics(self) -> dict[str, float]:
        """Ticks, commands, deadline misses (all and per axis), tick-period percentiles and maximum (ms)."""
        stats = {
            "ticks": float(self.tick),
            "commands_received": float(self.commands_received),
            "deadline_misses": float(self.deadline_misses),
        }
        for a, n in self.misses_by_axis.items():
            stats[f"deadline_misses_{a}"] = float(n)
        for a, ns in self.longest_silence_ns.items():
            stats[f"longest_silence_ms_{a}"] = ns * 1e-6
        periods_ms = np.asarray(self._periods_ns, dtype=float) * 1e-6
        if periods_ms.size:
            for name, q in (("p50_ms", 50.0), ("p99_ms", 99.0), ("p99.9_ms", 99.9)):
                stats[name] = float(np.percentile(periods_ms, q))
            stats["max_ms"] = float(periods_ms.max())
        return stats


def tick_book(
    clock_mode: str, axes: Sequence[str], run: Mapping[str, Any], sample_period_s: float
) -> LockstepTicks | WallClockTicks:
    """The bookkeeping of ``clock_mode`` (``lockstep`` or ``wall``) for the plant's run parameters
    ``run`` (``ticks``; ``peer_timeout_s`` in lockstep, ``command_watchdog_ms`` on the wall clock)."""
    if clock_mode == "wall":
        period_ns = round(sample_period_s * 1e9)
        return WallClockTicks(axes, run["ticks"], round(run["command_watchdog_ms"] * 1e6), period_ns)
    if clock_mode == "lockstep":
        return LockstepTicks(axes, run["ticks"], run["peer_timeout_s"])
    raise ValueError(f"clock_mode must be lockstep or wall, got {clock_mode!r}")
