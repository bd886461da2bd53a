"""Simulated time: tick k of the servo period Ts and the ROS header stamp it is published with.

Every message of the graph is stamped with the tick it belongs to (design.md, "Time: lockstep by
default"). The arithmetic is exact in integer nanoseconds, so that a stamp read back gives its tick on
any machine, and it is the one definition the plant, the servos, the interpolator, the monitor, the
recorder and the in-process engine share.
"""

from __future__ import annotations

__all__ = ["FIRST_TICK", "MAX_TICK_JUMP", "period_ns", "stamp_to_tick", "tick_to_stamp"]

#: The tick every run starts at: the plant's first ``/clock`` and the first sample of every per-tick topic.
#: A message stamped before it is never part of a run.
FIRST_TICK = 0
#: A per-tick message stamped more than this many ticks after the newest one its reader expects or took
#: of the topic is a stray. Each per-tick topic has one publisher sending its ticks in order: in lockstep
#: the plant sends tick k+1 only after u(k), so no jump at all; on the wall clock a reader that lost a few
#: messages jumps by a few (20 ticks: 20 ms at 1 kHz). Taken, a far-future stamp stood in for the real
#: message when it came (a /drive/feedback 300 ticks ahead made every real one "already computed" and
#: stalled the graph). The servos, the monitor and the analysis of a recording all apply it.
MAX_TICK_JUMP = 20


def period_ns(sample_period_s: float) -> int:
    """The servo period Ts in whole nanoseconds (1 ms -> 1 000 000)."""
    ns = round(sample_period_s * 1e9)
    if ns <= 0:
        raise ValueError(f"sample_period_s: {sample_period_s!r} s is not a positive period")
    return ns


def tick_to_stamp(tick: int, period_ns: int) -> tuple[int, int]:
    """``(sec, nanosec)`` of tick k for a period of ``period_ns`` nanoseconds (exact integer arithmetic)."""
    ns = tick * period_ns
    return ns // 1_000_000_000, ns % 1_000_000_000


def stamp_to_tick(sec: int, nanosec: int, period_ns: int) -> int:
    """The tick a header stamp belongs to (nearest multiple of the period)."""
    ns = sec * 1_000_000_000 + nanosec
    return (ns + period_ns // 2) // period_ns
