"""The plant node's tick bookkeeping without ROS: the start gate, lockstep ticks, wall-clock statistics."""

from __future__ import annotations

import numpy as np
import pytest

from drive_plant_sim.ticking import (
    REJECTED_GRACE_S,
    LockstepTicks,
    RecorderBackpressure,
    StartGate,
    WallClockTicks,
    tick_book,
)

ALL_THERE = {"x": 1, "y": 1}


class FakeClock:
    """A monotonic clock the test moves by hand."""

    def __init__(self) -> None:
        self.now_s = 100.0

    def __call__(self) -> float:
        return self.now_s


# ---------------------------------------------------------------------------------------------- StartGate
def test_default_waits_for_one_feedback_reader_per_axis_and_no_true_state_reader():
    gate = StartGate(("x", "y", "z"), wait_for_subscribers=0, startup_timeout_s=0.0)
    assert (gate.feedback_readers, gate.true_state_readers) == (3, 0)
    assert gate.missing(3, 0, {"x": 1, "y": 1, "z": 1}) == []
    assert gate.missing(2, 0, {"x": 1, "y": 1, "z": 1}) == ["/drive/feedback readers 2/3"]


def test_readers_beyond_the_servos_must_read_the_true_state_too():
    gate = StartGate(("x", "y"), wait_for_subscribers=4, startup_timeout_s=0.0)
    assert gate.missing(4, 1, ALL_THERE) == ["/drive/true_state readers 1/2"]
    assert gate.missing(4, 2, {"x": 1, "y": 0}) == ["a publisher of /axis_y/command (axis y)"]


def test_what_the_node_finds_missing_itself_holds_tick_0_back_too():
    gate = StartGate(("x",), 0, 0.0, settle_s=0.0)
    service = ["the interpolator's /interpolator/amplifiers"]
    assert gate.check(1, 0, {"x": 1}, 0.0, service)[:2] == (
        False,
        "waiting for peers (0 s): missing " + service[0],
    )
    assert gate.check(1, 0, {"x": 1}, 1.0, [])[0]


def test_missing_peers_are_reported_at_once_and_then_every_period():
    gate = StartGate(("x", "y"), 0, 0.0, report_period_s=3.0)
    missing = gate.missing(0, 0, {"x": 0, "y": 0})
    reports = [(t, gate.poll(missing, t)[1]) for t in np.arange(0.0, 10.0, 0.5) + 50.0]
    said = [t - 50.0 for t, line in reports if line]
    assert said == [0.0, 3.0, 6.0, 9.0]
    line = reports[0][1]
    assert "/drive/feedback readers 0/2" in line
    assert "/axis_x/command (axis x)" in line and "/axis_y/command (axis y)" in line
    assert "(9 s)" in reports[-2][1]  # how long it has waited


def test_tick_0_waits_for_the_settle_time_after_the_last_match():
    gate = StartGate(("x",), 0, 0.0, settle_s=0.25)  # times in binary fractions: exact differences
    assert gate.poll(["a publisher of /axis_x/command (axis x)"], 9.75)[0] is False
    assert gate.poll([], 10.0) == (False, None)
    assert gate.poll([], 10.125) == (False, None)
    assert gate.poll(["/drive/feedback readers 0/1"], 10.1875)[0] is False  # lost again: the settle restarts
    assert gate.poll([], 10.25) == (False, None)
    assert gate.poll([], 10.375) == (False, None)
    assert gate.poll([], 10.5) == (True, None)


def test_startup_timeout_only_while_a_peer_is_missing_and_never_when_zero():
    gate = StartGate(("x",), 0, startup_timeout_s=5.0)
    gate.poll(["x"], 0.0)
    assert not gate.timed_out(5.0)
    assert gate.timed_out(5.1)
    gate.poll([], 5.2)
    assert not gate.timed_out(100.0)  # all matched, only settling
    forever = StartGate(("x",), 0, startup_timeout_s=0.0)
    forever.poll(["x"], 0.0)
    assert not forever.timed_out(1e9)


# ------------------------------------------------------------------------------------------- LockstepTicks
def test_tick_advances_with_every_axis_command_and_stops_after_ticks():
    book = LockstepTicks(("x", "y"), ticks=2, peer_timeout_s=1.0, clock=FakeClock())
    book.start()
    assert book.offer("x", 0, 0.5) is None and not book.due()
    assert book.missing_commands() == ["/axis_y/command (axis y)"]
    assert book.offer("y", 0, -0.25) is None and book.due()
    assert book.advance() == {"x": 0.5, "y": -0.25}
    assert (book.tick, book.finished) == (1, False)
    book.offer("y", 1, 1.0)
    book.offer("x", 1, 2.0)
    assert book.advance() == {"x": 2.0, "y": 1.0}
    assert (book.tick, book.finished) == (2, True)
    assert book.commands_received == 4


def test_ticks_zero_runs_until_shut_down():
    book = LockstepTicks(("x",), ticks=0, peer_timeout_s=0.0)
    book.start()
    for k in range(1000):
        book.offer("x", k, 0.0)
        book.advance()
    assert (book.tick, book.finished) == (1000, False)


def test_refuses_commands_of_another_tick_a_second_one_and_before_the_start():
    book = LockstepTicks(("x", "y"), ticks=0, peer_timeout_s=1.0)
    assert "tick 0 while at tick 0" in book.offer("x", 0, 1.0)  # not started yet
    book.start()
    assert "for tick 3 while at tick 0" in book.offer("x", 3, 1.0)
    assert book.offer("x", 0, 1.0) is None
    assert "second /axis_x/command for tick 0" in book.offer("x", 0, 9.0)
    book.offer("y", 0, 2.0)
    assert book.advance() == {"x": 1.0, "y": 2.0}


def test_watchdog_names_the_missing_command_after_the_peer_timeout():
    clock = FakeClock()
    book = LockstepTicks(("x", "y"), ticks=0, peer_timeout_s=1.0, clock=clock)
    assert book.overdue() is None  # not started: the start gate's business
    book.start()
    book.offer("x", 0, 0.0)
    clock.now_s += 1.0
    assert book.overdue() is None
    clock.now_s += 0.01
    reason = book.overdue()
    assert reason.startswith("no command for tick 0 within peer_timeout_s = 1 s from: ")
    assert reason.endswith("/axis_y/command (axis y)") and "axis x" not in reason
    book.offer("y", 0, 0.0)
    book.advance()  # progress resets the watchdog
    assert book.overdue() is None
    never = LockstepTicks(("x",), ticks=0, peer_timeout_s=0.0, clock=clock)
    never.start()
    clock.now_s += 1e6
    assert never.overdue() is None


# ------------------------------------------------------------------------------------------ WallClockTicks
def test_wall_clock_applies_the_newest_command_and_counts_late_ones():
    book = WallClockTicks(("x", "y"), ticks=3)
    book.start()
    assert book.on_timer(0) is False  # the first timer tick publishes tick 0
    book.offer("x", 0, 1.0)
    book.offer("y", 0, 2.0)
    assert book.on_timer(1_000_000) is True
    assert book.advance() == {"x": 1.0, "y": 2.0}
    book.offer("x", 1, 3.0)
    book.offer("x", 0, 99.0)  # older than what is held: dropped
    assert book.on_timer(3_000_000) is True  # y is late for tick 1: a deadline miss, its old command held
    assert book.advance() == {"x": 3.0, "y": 2.0}
    assert book.on_timer(3_500_000) is True  # both late
    book.advance()
    assert book.finished
    stats = book.statistics()
    assert stats["ticks"] == 3.0 and stats["commands_received"] == 4.0
    assert (stats["deadline_misses"], stats["deadline_misses_x"], stats["deadline_misses_y"]) == (
        2.0,
        1.0,
        2.0,
    )
    # Periods 1, 2, 0.5 ms; sorted 0.5, 1, 2: the median is 1, p99 interpolates 1 + 0.98 (2 - 1).
    assert stats["max_ms"] == 2.0 and stats["p50_ms"] == 1.0
    assert stats["p99_ms"] == pytest.approx(1.98, rel=1e-12)
    assert stats["p99.9_ms"] == pytest.approx(1.998, rel=1e-12)
    book.clear()
    assert book.advance() == {"x": 0.0, "y": 0.0}


def test_statistics_before_any_period_hold_no_percentiles():
    stats = WallClockTicks(("x",), ticks=0).statistics()
    assert stats == {
        "ticks": 0.0,
        "commands_received": 0.0,
        "deadline_misses": 0.0,
        "deadline_misses_x": 0.0,
        "longest_silence_ms_x": 0.0,
    }


def test_tick_book_by_clock_mode():
    run = {"ticks": 5, "peer_timeout_s": 1.0, "command_watchdog_ms": 20.0}
    assert isinstance(tick_book("lockstep", ("x",), run, 1e-3), LockstepTicks)
    wall = tick_book("wall", ("x",), run, 1e-3)
    assert isinstance(wall, WallClockTicks) and (wall.watchdog_ns, wall.period_ns) == (20_000_000, 1_000_000)
    with pytest.raises(ValueError, match="clock_mode"):
        tick_book("fast", ("x",), run, 1e-3)


def _book_at_tick_0(now):
    book = LockstepTicks(("x", "y"), ticks=0, peer_timeout_s=10.0, clock=lambda: now[0])
    book.start()
    return book


def test_a_refused_only_command_faults_after_the_grace_naming_the_axis():
    now = [0.0]
    book = _book_at_tick_0(now)
    assert book.wait_s() == 10.0
    assert book.offer("x", 0, 0.5) is None
    book.note_rejected("y", 0, "effort [nan] of joints ['y']")
    assert book.wait_s() == REJECTED_GRACE_S
    now[0] = REJECTED_GRACE_S * 0.9
    assert book.overdue() is None
    now[0] = REJECTED_GRACE_S * 1.1
    reason = book.overdue()
    assert "tick 0" in reason and "/axis_y/command" in reason and "nan" in reason


def test_a_good_command_after_a_refused_one_completes_the_tick():
    now = [0.0]
    book = _book_at_tick_0(now)
    book.note_rejected("y", None, "not a JointState")  # an unreadable stamp counts as the current tick
    assert book.offer("x", 0, 0.5) is None and book.offer("y", 0, -0.5) is None
    now[0] = 5.0
    assert book.due() and book.overdue() is None
    assert book.advance() == {"x": 0.5, "y": -0.5} and book.wait_s() == 10.0


def test_a_refused_command_of_another_tick_leaves_the_peer_timeout_alone():
    now = [0.0]
    book = _book_at_tick_0(now)
    book.note_rejected("y", 300, "effort [nan] of joints ['y']")
    now[0] = 5.0
    assert book.wait_s() == 10.0 and book.overdue() is None


def test_the_wall_clock_refuses_a_command_from_the_future():
    book = WallClockTicks(("x",), ticks=0)
    book.start()
    assert "future" in book.offer("x", 300, 9.0)
    assert book.offer("x", 0, 1.0) is None
    book.on_timer(0)
    book.on_timer(1_000_000)
    assert book.advance() == {"x": 1.0}


class FakeClockNs:
    """A monotonic clock in ns, moved by hand: when each command arrives."""

    def __init__(self) -> None:
        self.now_ns = 0

    def __call__(self) -> int:
        return self.now_ns


def _watched_book(watchdog_ms: float, axes=("x", "y")) -> tuple[WallClockTicks, FakeClockNs]:
    clock = FakeClockNs()
    book = WallClockTicks(axes, ticks=0, watchdog_ns=round(watchdog_ms * 1e6), clock_ns=clock)
    book.start()
    book.on_timer(0)  # tick 0 goes out
    return book, clock


def _tick(
    book: WallClockTicks, clock: FakeClockNs, k: int, answering: str, lateness_ns: int = 300_000
) -> str | None:
    """Tick k on time (k ms): the axes in ``answering`` send u(k) ``lateness_ns`` after its feedback;
    the timer of tick k + 1 then runs; the watchdog's reason, or None (and the plant advances)."""
    for a in answering:
        clock.now_ns = k * 1_000_000 + lateness_ns
        assert book.offer(a, k, 0.0) is None
    reason = None
    if book.on_timer((k + 1) * 1_000_000):
        reason = book.overdue()
        if reason is None:
            book.advance()
    return reason


def test_the_wall_clock_watchdog_disables_no_later_than_its_limit_after_the_last_command():
    """20 ms at 1 kHz: x's last command comes 0.3 ms into tick 4 (4.3 ms); at the timer that ends tick
    23 (24 ms) it has been silent 19.7 ms and one more period would make 20.7: the trip, at most 20 ms
    after the command. One period earlier (18.7 ms) it does not trip."""
    book, clock = _watched_book(20.0)
    reason = None
    for k in range(40):
        reason = _tick(book, clock, k, "xy" if k <= 4 else "y")
        if reason is not None:
            break
    assert book.tick == 23, reason
    assert reason == (
        "no command on /axis_x/command (axis x) for 19.7 ms at tick 23 (command_watchdog_ms = 20): "
        "its last was for tick 4"
    )
    assert book.longest_silence_ns["x"] == 19_700_000 and book.longest_silence_ns["y"] == 700_000
    never, clock = _watched_book(0.0, ("x",))  # 0: never
    for k in range(100):
        assert _tick(never, clock, k, "x" if k == 0 else "") is None


def test_the_wall_clock_watchdog_trips_when_every_servo_stalls_that_long():
    """Measured against the plant's own ticks: two servos silent at once are no less silent (the
    amplifiers hold a stale command either way); a stall one period shorter does not trip."""
    book, clock = _watched_book(20.0)
    for k in range(5):
        assert _tick(book, clock, k, "xy") is None
    for k in range(5, 23):  # silent up to the timer of tick 23: 18.7 ms
        assert _tick(book, clock, k, "") is None
    assert _tick(book, clock, 23, "xy") is None  # both answer again in time
    assert book.longest_silence_ns == {"x": 18_700_000, "y": 18_700_000}
    for k in range(24, 60):
        if (reason := _tick(book, clock, k, "")) is not None:
            break
    assert book.tick == 42 and "(axis x) for 19.7 ms at tick 42" in reason
    assert book.deadline_misses == 18 + 19


def test_the_wall_clock_stop_names_how_long_each_axis_was_silent():
    book, clock = _watched_book(0.0)
    _tick(book, clock, 0, "xy")
    _tick(book, clock, 1, "y")
    assert book.command_ages(2_500_000) == (
        "/axis_x/command (axis x) last for tick 0, 2.2 ms before; "
        "/axis_y/command (axis y) last for tick 1, 1.2 ms before"
    )
    fresh, _ = _watched_book(0.0, ("x",))
    assert fresh.command_ages(0) == "/axis_x/command (axis x) last for tick -1, none yet"


TOPICS = ("/drive/feedback", "/axis_x/command", "/monitor/contour_error")


def test_a_tick_waits_while_the_recorder_holds_max_lag_fewer_of_a_topic_it_has_a_publisher_of():
    now = [0.0]
    gate = RecorderBackpressure(TOPICS, 5000, 10.0, clock=lambda: now[0])
    assert not gate.holds_back(10**6)  # no recorder has reported: nobody to wait for
    publishers = {"/drive/feedback": 1, "/axis_x/command": 1}  # no monitor: its topic does not count
    gate.on_progress({"/drive/feedback": 7000, "/axis_x/command": 6000}, publishers)
    assert gate.recorded == 6000  # the slowest topic bounds the lag
    assert not gate.holds_back(6000 + 5000) and gate.holds_back(6000 + 5001)
    publishers["/monitor/contour_error"] = 1  # a monitor appeared, 5990 ticks behind on its output
    counts = {"/drive/feedback": 7000, "/axis_x/command": 6000, "/monitor/contour_error": 10}
    gate.on_progress(counts, publishers)
    assert gate.holds_back(5011)


def test_a_recorder_whose_counts_stand_still_is_given_up_once_and_zero_never_waits():
    now = [0.0]
    gate = RecorderBackpressure(TOPICS, 5000, 10.0, clock=lambda: now[0])
    gate.on_progress({"/drive/feedback": 100}, {"/drive/feedback": 1})
    now[0] = 9.0
    gate.on_progress({"/drive/feedback": 100}, {"/drive/feedback": 1})  # the same counts: no progress
    assert gate.holds_back(5101) and gate.silent() is None
    now[0] = 10.5
    reason = gate.silent()
    assert "stood at 100 for 10 s" in reason and gate.silent() is None
    assert not gate.holds_back(10**6)  # given up: the machine runs on
    off = RecorderBackpressure(TOPICS, 0, 10.0)
    off.on_progress({"/drive/feedback": 0}, {"/drive/feedback": 1})
    assert not off.holds_back(10**6)


def test_start_gate_check_is_missing_poll_and_timeout_in_one():
    gate = StartGate(("x", "y"), 0, startup_timeout_s=5.0, settle_s=0.25)
    ready, report, fault = gate.check(1, 0, {"x": 1, "y": 0}, 0.0)
    assert (ready, fault) == (False, None)
    assert report.endswith("missing /drive/feedback readers 1/2; a publisher of /axis_y/command (axis y)")
    ready, report, fault = gate.check(1, 0, {"x": 1, "y": 0}, 5.5)
    assert not ready and fault == (
        "peers not matched within startup_timeout_s: /drive/feedback readers 1/2; "
        "a publisher of /axis_y/command (axis y)"
    )
    assert gate.check(2, 0, {"x": 1, "y": 1}, 6.0) == (False, None, None)  # matched: the settle time runs
    assert gate.check(2, 0, {"x": 1, "y": 1}, 6.25) == (True, None, None)
