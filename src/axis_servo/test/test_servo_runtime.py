"""The servo's bookkeeping outside ROS: its axis from the namespace, the pairing of reference and feedback."""

import pytest

from axis_servo.servo_runtime import (
    MAX_FEEDBACK_JUMP_TICKS,
    REJECTED_GRACE_S,
    AxisError,
    TickPairing,
    resolve_axis,
    updated_strategy,
)
from cnc_core.strategy import ControlStrategy

XY = ("x", "y")


class FakeClock:
    """Monotonic seconds that move only when the test says so."""

    def __init__(self) -> None:
        self.now_s = 100.0

    def __call__(self) -> float:
        return self.now_s


@pytest.mark.parametrize(
    ("namespace", "axis", "expected"),
    [("/axis_x", "", "x"), ("/axis_y", "", "y"), ("/axis_y", "y", "y")],
)
def test_the_axis_comes_from_the_namespace_or_agrees_with_it(namespace, axis, expected):
    assert resolve_axis(namespace, axis, XY) == expected


@pytest.mark.parametrize(
    ("namespace", "axis", "problem", "fix"),
    [
        ("/", "", "no axis", "-r __ns:=/axis_x"),
        ("/", "y", "outside its namespace /axis_y", "-r __ns:=/axis_y"),
        ("/robot", "", "namespace /robot is not /axis_<a>", "-r __ns:=/axis_x"),
        ("/axis_x", "y", "disagrees with the namespace /axis_x", "-r __ns:=/axis_y"),
        ("/axis_z", "", "no axis 'z' on this machine (axis_names: x, y)", "-r __ns:=/axis_x"),
        ("/axis_x", "z", "no axis 'z' on this machine", "-r __ns:=/axis_x"),
        ("/", "z", "no axis 'z' on this machine", "-r __ns:=/axis_x"),
    ],
)
def test_a_missing_or_inconsistent_axis_is_refused_in_one_line(namespace, axis, problem, fix):
    with pytest.raises(AxisError) as err:
        resolve_axis(namespace, axis, XY)
    message = str(err.value)
    assert "\n" not in message
    assert problem in message
    assert f"ros2 run axis_servo servo --ros-args {fix}" in message


def test_feedback_waits_for_its_reference_and_ticks_come_out_in_order():
    pairing = TickPairing(clock=FakeClock())
    assert pairing.add_feedback(0, 5.0, 0.25)
    assert pairing.pop_ready() is None  # the reference of tick 0 is still to come
    assert pairing.add_reference(0, 5.5)  # a feedback waits: the caller pops
    assert pairing.pop_ready() == (0, 5.5, 5.0, 0.25, None)  # None: the first tick
    assert pairing.pop_ready() is None
    for k in range(1, 4):
        assert not pairing.add_reference(k, 5.5 + k)  # nothing waits for these yet
    assert pairing.add_feedback(1, 5.1, 0.5)
    assert pairing.pop_ready() == (1, 6.5, 5.1, 0.5, 1)
    assert pairing.next_tick == 2
    assert sorted(pairing.references) == [2, 3]


def test_a_jump_in_feedback_drops_the_references_it_skipped():
    pairing = TickPairing(clock=FakeClock())
    for k in range(6):
        pairing.add_reference(k, float(k))
    pairing.add_feedback(0, 0.0, 0.0)
    assert pairing.pop_ready()[0] == 0
    pairing.add_feedback(4, 0.0, 0.0)
    k, ref_mm, _, _, expected = pairing.pop_ready()
    assert (k, ref_mm, expected) == (4, 4.0, 1)
    assert list(pairing.references) == [5]
    assert not pairing.add_reference(3, 3.0)  # already past it
    assert list(pairing.references) == [5]


def test_feedback_of_a_computed_tick_is_refused():
    pairing = TickPairing(clock=FakeClock())
    pairing.add_reference(0, 1.0)
    pairing.add_feedback(0, 1.0, 0.0)
    pairing.pop_ready()
    assert not pairing.add_feedback(0, 1.0, 0.0)
    assert pairing.pending == {}


def test_a_feedback_waiting_longer_than_the_timeout_is_overdue():
    clock = FakeClock()
    pairing = TickPairing(clock=clock)
    assert pairing.overdue_tick(1.0) is None
    pairing.add_feedback(7, 0.0, 0.0)
    clock.now_s += 1.0
    assert pairing.overdue_tick(1.0) is None  # exactly the timeout: not yet
    clock.now_s += 0.001
    assert pairing.overdue_tick(1.0) == 7
    assert pairing.overdue_tick(0.0) is None  # 0: never
    pairing.add_reference(7, 0.0)
    pairing.pop_ready()
    assert pairing.overdue_tick(1.0) is None


def test_what_is_missing_is_said_once_per_period_without_feedback():
    clock = FakeClock()
    pairing = TickPairing(report_period_s=3.0, clock=clock)
    assert pairing.waiting_for() is None  # not yet waited a period
    clock.now_s += 3.0
    assert pairing.waiting_for() == "/cnc/reference (the interpolator) and /drive/feedback (the plant)"
    clock.now_s += 1.0
    assert pairing.waiting_for() is None  # said 1 s ago
    pairing.add_reference(0, 0.0)
    clock.now_s += 2.0
    assert pairing.waiting_for() == "/drive/feedback of the first tick (the plant)"
    pairing.add_feedback(0, 0.0, 0.0)
    pairing.pop_ready()
    pairing.add_feedback(1, 0.0, 0.0)
    clock.now_s += 2.9
    assert pairing.waiting_for() is None  # the feedback came 2.9 s ago
    clock.now_s += 0.1
    assert pairing.waiting_for() == "/cnc/reference of tick 1 (the interpolator; its feedback is here)"
    pairing.add_reference(1, 0.0)
    pairing.pop_ready()
    clock.now_s += 3.0
    assert pairing.waiting_for() == "/drive/feedback of tick 2 (the plant)"


def test_run_time_switches_change_only_the_named_components():
    on = ControlStrategy(True, True, True)
    assert updated_strategy(on, {}) == on
    assert updated_strategy(on, {"controller.zpetc": False}) == ControlStrategy(True, False, True)
    changes = {"controller.disturbance_cancellation": False, "controller.friction_feedforward": False}
    assert updated_strategy(on, changes) == ControlStrategy(False, True, False)
    assert updated_strategy(on, {"axes.x.friction_compensation_alpha": 0.5}) == on


def test_feedback_from_the_past_or_far_future_is_refused_and_a_refused_expected_one_times_out():
    now = [0.0]
    pairing = TickPairing(clock=lambda: now[0])
    # Before the first feedback tick 0 is expected, where every run starts: a stray message stamped in
    # the past (before 0) or the far future must not become the servo's first tick.
    assert "before the run's first tick 0" in pairing.feedback_problem(-100)
    assert "future" in pairing.feedback_problem(MAX_FEEDBACK_JUMP_TICKS + 1)
    assert pairing.feedback_problem(MAX_FEEDBACK_JUMP_TICKS) is None
    assert "before the run's first tick 0" in pairing.reference_problem(-50)
    pairing.add_reference(0, 0.0)
    pairing.add_feedback(0, 0.0, 0.0)
    assert pairing.pop_ready()[0] == 0
    assert "again" in pairing.feedback_problem(0)
    assert "future" in pairing.feedback_problem(1 + MAX_FEEDBACK_JUMP_TICKS + 1)
    assert pairing.feedback_problem(1) is None
    assert "again" in pairing.reference_problem(0) and pairing.reference_problem(1) is None
    pairing.add_reference(1, 0.0)
    assert "again" in pairing.reference_problem(1)
    pairing.note_refused_feedback(300, "a stray message")  # not the expected tick: no grace
    assert pairing.refused is None
    pairing.note_refused_feedback(1, "position [nan] of joints ['x']")
    now[0] = REJECTED_GRACE_S * 0.9
    assert pairing.refused_overdue() is None
    now[0] = REJECTED_GRACE_S * 1.1
    assert "tick 1" in pairing.refused_overdue() and "nan" in pairing.refused_overdue()
    pairing.add_feedback(1, 0.0, 0.0)  # a good one came after all
    assert pairing.refused is None and pairing.refused_overdue() is None


def test_a_bad_copy_after_the_good_feedback_of_the_tick_is_no_fault():
    now = [0.0]
    pairing = TickPairing(clock=lambda: now[0])
    # The good feedback of tick 0 waits for its reference; a NaN copy of tick 0 then comes.
    pairing.add_feedback(0, 0.0, 0.0)
    pairing.note_refused_feedback(0, "position [nan] of joints ['x']")
    now[0] = 10 * REJECTED_GRACE_S  # the reference is late
    assert pairing.refused_overdue() is None
    pairing.add_reference(0, 0.0)
    assert pairing.pop_ready()[0] == 0
    pairing.note_refused_feedback(None, "unreadable stamp")  # tick 1 expected, none here: grace runs
    now[0] += REJECTED_GRACE_S * 1.1
    assert "tick 1" in pairing.refused_overdue()
