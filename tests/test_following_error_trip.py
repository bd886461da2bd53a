"""Following-error protection in the in-process engine (`cnc sim`), and the saturation counts.

Faults injected: the encoders and tachometers frozen mid-circle (the plant's ``feedback_frozen_from_tick``
sensor fault), and an amplifier limited to 1 mA (1 mA x Kt = 0.48 mN·m against 2.7-3.6 N·m of static
friction: the axis cannot move, and used to run to 35 mm of tracking error and exit 0). The expected trip
tick is computed here from the recorded signals with LinuxCNC's rule, limit = max(MIN_FERROR,
FERROR |v| / v_max), trip when |x_R(k - d) - xm(k)| > limit; the coasting after it from the physics of
an axis with no motor torque (friction only slows it down, and static friction holds it once at rest).
"""

import numpy as np
import pytest

from cnc_bringup.cli import main
from cnc_bringup.engine import Engine
from cnc_core.config import apply_overrides, load_config
from cnc_core.dac import dac_step_v
from drive_plant_sim.saturation import saturation_ticks

STRATEGY = "zpetc+ppc+dc+ffric"
#: Mid-circle: the motion runs from tick 880 to 2299.
FROZEN_FROM = 1500


def expected_trip(result, config) -> tuple[int, int]:
    """(tick, axis index) where |x_R(k - d) - xm(k)| first exceeds max(MIN_FERROR, FERROR |v| / v_max)."""
    rec, d, ts = result.record, result.delay_steps, config.sample_period_s
    ref, fb = rec.reference_mm, rec.feedback_position_mm
    vmax = config.trajectory["feed_mm_s"]
    for k in range(d + 1, len(ref)):
        for i, a in enumerate(result.axes):
            ferror = config.axis(a)["following_error_limit_mm"]
            min_ferror = config.axis(a)["following_error_limit_at_rest_mm"]
            speed = abs(ref[k - d, i] - ref[k - d - 1, i]) / ts
            if abs(ref[k - d, i] - fb[k, i]) > max(min_ferror, ferror * speed / vmax):
                return k, i
    raise AssertionError("the error never crossed the limit")


@pytest.fixture(scope="module")
def frozen():
    config = load_config()
    engine = Engine(config, "circle", STRATEGY, seed=0)
    engine.plant.feedback_frozen_from_tick = FROZEN_FROM
    return config, engine, engine.run()


def test_frozen_feedback_trips_on_the_tick_the_error_crosses_the_limit(frozen):
    config, _engine, result = frozen
    fb = result.record.feedback_position_mm
    assert np.all(fb[FROZEN_FROM:] == fb[FROZEN_FROM])  # the injected fault: the encoders stand still
    k, i = expected_trip(result, config)
    assert k > FROZEN_FROM
    fault = result.fault
    assert fault is not None and fault["axis"] == result.axes[i]
    assert abs(fault["tick"] - k) <= 1 and fault["tick"] == k
    assert abs(fault["error_mm"]) > fault["limit_mm"] >= config.axis("x")["following_error_limit_at_rest_mm"]
    assert result.summary()["fault"] == fault


def test_after_the_trip_0_v_and_every_amplifier_off(frozen):
    _config, engine, result = frozen
    k, axis = result.fault["tick"], result.axes.index(result.fault["axis"])
    cmd = result.record.command_v
    assert np.all(cmd[k:, axis] == 0.0)  # from the trip tick on, so from the next one too
    assert np.any(cmd[k - 5 : k, axis] != 0.0)
    assert engine.plant.amplifiers_disabled_at_tick == k
    for a in result.axes:
        assert engine.plant[a].current_a == 0.0 and engine.plant[a].motor_torque_nm == 0.0
    # No torque: friction alone slows every axis (|w| never grows after the first period without
    # current) and static friction holds it once at rest, well before the end of the run.
    w = np.abs(result.record.true_velocity_rad_s[k + 1 :])
    assert np.all(np.diff(w, axis=0) <= 1e-12)
    assert np.all(w[-1] == 0.0)


def test_cnc_sim_with_a_1_ma_amplifier_trips_and_exits_1(capsys):
    args = ["--path", "circle", "--strategy", STRATEGY, "--set", "axes.x.current_limit_a=0.001"]
    assert main(["sim", *args, "--json"]) == 1
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("cnc sim: following error on axis x at tick ")
    assert '"fault": {"axis": "x"' in out
    config = apply_overrides(load_config(), ["axes.x.current_limit_a=0.001"])
    result = Engine(config, "circle", STRATEGY).run()
    k, i = expected_trip(result, config)
    assert (result.fault["tick"], result.fault["axis"]) == (k, "x") and i == 0
    fb = result.record.feedback_position_mm[: k + 1, 0]
    assert np.all(fb == fb[0])  # the axis never moved: 1 mA cannot break static friction
    assert k > result.motion_start_tick  # it trips once the reference leaves, not at rest
    # Every nonzero command is above 1 mA: one DAC step already gives Ka q = 2.0 mA.
    ka = config.axis("x")["amplifier_gain_a_per_v"]
    assert ka * dac_step_v(16, 10.0) > 0.001
    counts = result.summary()["saturation_ticks"]
    assert counts["current_limit"]["x"] == int(np.count_nonzero(result.record.command_v[:k, 0]))
    assert counts["current_limit"]["y"] == 0


def test_the_paper_runs_neither_trip_nor_saturate():
    config = load_config()
    result = Engine(config, "circle", "ppc", seed=0).run()  # the largest errors of Table 2
    assert result.fault is None and "fault" not in result.summary()
    zero = {"x": 0, "y": 0}
    assert result.summary()["saturation_ticks"] == {"dac": zero, "current_limit": zero}
    # Independently: the largest command stays below the DAC rail and Ka |u| below the current limit.
    u = np.abs(result.record.command_v).max(axis=0)
    for i, a in enumerate(result.axes):
        p = config.axis(a)
        assert u[i] < p["dac_range_v"] - dac_step_v(p["dac_bits"], p["dac_range_v"])
        assert p["amplifier_gain_a_per_v"] * u[i] < p["current_limit_a"]


def test_saturation_counts_the_rails_and_the_current_limit():
    config = load_config()
    q = dac_step_v(16, 10.0)
    ilim_v = 50.0 / config.axis("x")["amplifier_gain_a_per_v"]  # 7.70 V gives 50 A on x
    x = [0.0, 10.0 - q, -10.0, 10.0 - 2 * q, ilim_v * 1.01, -ilim_v * 1.01, ilim_v * 0.99, np.nan]
    y = [0.0] * 7 + [-10.0]
    counts = saturation_ticks(config, ("x", "y"), np.array([x, y]).T)
    # Rails: +10 - q and -10 (x: ticks 1, 2); y: its last tick.
    assert counts["dac"] == {"x": 2, "y": 1}
    # Above 50 A: both rails (64.9 A), one step below the rail, and the two commands 1 % above 7.70 V.
    assert counts["current_limit"] == {"x": 5, "y": 1}
    # With the amplifiers disabled from tick 3 on, only what came before counts.
    assert saturation_ticks(config, ("x", "y"), np.array([x, y]).T, 3)["current_limit"] == {"x": 2, "y": 0}


def test_after_a_trip_every_servo_knows_the_amplifiers_are_off():
    # Axis x, limited to 1 mA, trips while y has just started to move. The plant then disables every
    # amplifier, and the engine tells every controller so (as the plant node tells the servos): from the
    # next tick on y commands 0 V too, and, no longer following a reference it cannot reach, never trips
    # itself (before, y drove its disabled amplifier at the 10 V rail for 53 ticks, until its own
    # following error tripped). Its estimate, fed the 0 V the amplifier applied, stays at rest.
    config = apply_overrides(load_config(), ["axes.x.current_limit_a=0.001"])
    engine = Engine(config, "circle", STRATEGY)
    result = engine.run()
    k = result.fault["tick"]
    assert result.fault["axis"] == "x"
    assert np.all(result.record.command_v[k + 1 :] == 0.0)
    assert engine.controllers["y"].following_error_trip is None
    assert not engine.controllers["y"].amplifiers_enabled
    # At rest (static friction holds y from the trip on) with no input, the disturbance is zero: d^ is
    # the estimator's noise around 0, its mean over the last second within a tenth of its spread.
    assert np.all(result.record.true_velocity_rad_s[k + 1 :, 1] == 0.0)
    d_hat = result.record.estimate[-1000:, 1, 2]
    assert abs(d_hat.mean()) < 0.1 * d_hat.std()
