"""monitor_core.py: the monitor's join by tick, its statistics schedule and its report, without ROS."""

from __future__ import annotations

import pytest

from cnc_interpolator.toolpath import Line, Toolpath
from contour_monitor.monitor_core import MAX_PLANT_JUMP_TICKS, MonitorCore

#: A straight path along +x: the contour error of (x, y), x inside the line, is -y (right of travel > 0).
LINE = Toolpath((Line((-10.0, 0.0), (110.0, 0.0)),), name="line")
N, START, END, D = 40, 10, 29, 2


def _core(**overrides) -> MonitorCore:
    args = {
        "path": "line",
        "toolpath": LINE,
        "delay_steps": D,
        "sample_period_s": 0.001,
        "record_before_s": 0.004,
        "rest_window_ticks": 5,
        "statistics_period_ticks": 10,
    }
    return MonitorCore(**{**args, **overrides})


def _program(**overrides) -> dict:
    return {"motion_start_tick": START, "motion_end_tick": END, "num_samples": N, **overrides}


def test_ticks_are_processed_in_order_once_all_three_inputs_are_in():
    core = _core()
    core.set_program(_program())
    core.add_reference(1, (2.0, 0.0))
    core.add_true_state(1, (2.0, -0.003))
    core.add_feedback(1, (2.0, -0.004))
    assert core.process() == []  # every run starts at tick 0: tick 1 waits for it
    core.add_reference(0, (1.0, 0.0))
    core.add_true_state(0, (1.0, 0.0))
    core.add_feedback(0, (1.0, 0.0))
    assert [t.tick for t in core.process()] == [0, 1]
    # A message of a tick already processed, or stamped before tick 0, is refused (never stored).
    assert "again" in core.add_feedback(1, (9.0, 9.0))
    assert "before the run's first tick 0" in core.add_true_state(-100, (9.0, 9.0))
    # A stray copy of a tick held does not replace the first; a plant input far ahead is refused.
    core.add_reference(5, (6.0, 0.0))
    assert "again (one is held)" in core.add_reference(5, (99.0, 0.0))
    assert core.add_reference(5 + 1000, (1.0, 0.0)) is None  # the interpolator runs ahead
    assert "future" in core.add_feedback(1 + MAX_PLANT_JUMP_TICKS + 1, (9.0, 9.0))
    assert "future" in core.add_true_state(1 + MAX_PLANT_JUMP_TICKS + 1, (9.0, 9.0))
    core.add_feedback(3, (4.0, 0.0))
    core.add_true_state(3, (4.0, 0.0))
    core.add_reference(3, (4.0, 0.0))
    assert core.process() == []  # tick 3 waits for tick 2
    core.add_feedback(2, (3.0, -0.001))
    core.add_reference(2, (3.0, 0.0))
    assert core.process() == []  # tick 2 still lacks its true state
    core.add_true_state(2, (3.0, -0.002))
    ticks = core.process()
    assert [t.tick for t in ticks] == [2, 3] and core.next_tick == 4 and core.processed == 4
    assert ticks[0].contour_mm == pytest.approx(0.001) and ticks[0].contour_true_mm == pytest.approx(0.002)
    # Tracking r(k - d) - y(k) with d = 2, from tick 2 on: r(0) - y(2) = (-2, 0.001) mm, r(1) - y(3).
    assert ticks[0].tracking_mm == pytest.approx((-2.0, 0.001))
    assert ticks[1].tracking_mm == pytest.approx((-2.0, 0.0))


def _run(core: MonitorCore, ticks: range):
    out = []
    for k in ticks:
        core.add_reference(k, (float(k), 0.0))
        core.add_feedback(k, (float(k), -0.001))
        core.add_true_state(k, (float(k), -0.002))
        out += core.process()
    return out


def test_statistics_every_period_and_final_once_at_the_last_tick():
    core = _core()
    core.set_program(_program())
    due = {t.tick: t.statistics for t in _run(core, range(N + 15)) if t.statistics}
    # Every 10 ticks (k + 1 divisible by 10); the program's last tick N - 1 = 39 is the final one, once.
    assert due == {9: "running", 19: "running", 29: "running", 39: "final", 49: "running"}


def test_report_names_windows_and_rest_errors():
    core = _core()
    core.set_program(_program())
    _run(core, range(N))
    status = dict(core.status_values(N - 1, final=True))
    assert list(status) == [
        "contour_error",
        "contour_error_true",
        "tracking_error_x",
        "tracking_error_y",
        "table2_contour_error",
        "table2_tracking_error_x",
        "table2_tracking_error_y",
        "monitor",
    ]
    contour = dict(status["contour_error"])
    assert contour["count"] == str(END + D - START + 1)
    assert float(contour["max_um"]) == pytest.approx(1.0) and float(contour["rms_um"]) == pytest.approx(1.0)
    # Table 2 from 4 ticks (record_before_s 0.004 s at 1 ms) before the motion to the last tick.
    assert dict(status["table2_contour_error"])["count"] == str(N - (START - 4))
    monitor = dict(status["monitor"])
    assert monitor["tick"] == str(N - 1) and monitor["final"] == "true"
    assert monitor["contour_window"] == "10..31" and monitor["tracking_window"] == "12..31"
    # r - y at rest: (0, +1 µm) from the encoder, (0, +2 µm) from the true position.
    assert float(monitor["rest_before_y_um"]) == pytest.approx(1.0)
    assert float(monitor["rest_true_after_y_um"]) == pytest.approx(2.0)
    assert float(monitor["rest_after_x_um"]) == 0.0


def test_ticks_wait_for_the_program_info_and_count_in_its_windows():
    # The latched program info can reach the monitor after the first ticks: they wait for it, so the
    # statistics are those of a monitor that had it from the start.
    late, early = _core(), _core()
    early.set_program(_program())
    assert _run(late, range(N)) == []
    late.set_program(_program())
    assert [t.tick for t in late.process()] == list(range(N))
    _run(early, range(N))
    assert late.status_values(N - 1, final=True) == early.status_values(N - 1, final=True)
    assert late.metrics.contour.count == END + D - START + 1


def test_program_info_sets_the_windows_and_its_sample_period():
    core = _core()
    core.set_program(_program(sample_period_s=0.002))
    # Table 2's window starts record_before_s / Ts = 0.004 / 0.002 = 2 ticks before the motion.
    assert core.windows.table2_first == START - 2 and core.sample_period_s == 0.002
    _run(core, range(12))
    counted = core.metrics.contour.count
    core.set_program(_program(sample_period_s=0.002))  # the same program again: nothing is lost
    assert core.metrics.contour.count == counted == 2
    core.set_program(_program(motion_start_tick=START + 1))  # another program: statistics from scratch
    assert core.metrics.contour.count == 0


def test_a_new_toolpath_measures_the_contour_error_to_it():
    core = _core()
    core.set_program(_program())
    core.set_toolpath("shifted", Toolpath((Line((-10.0, -0.001), (110.0, -0.001)),), name="shifted"))
    (tick,) = _run(core, range(1))
    assert core.path == "shifted" and tick.contour_mm == pytest.approx(0.0, abs=1e-12)
