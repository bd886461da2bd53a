"""The run-time controller against the design's closed loop and against closed forms."""

import control
import numpy as np
import pytest

from axis_servo.axis_model import AxisModelParameters
from axis_servo.controller import AxisController, DacSettings, FrictionFeedforward
from axis_servo.design import ServoDesignSettings, design_servo
from cnc_core.friction import FrictionParameters
from cnc_core.strategy import STRATEGY_NAMES, ControlStrategy

X_AXIS = AxisModelParameters(6.4898, 0.4769, 0.007650, 0.0321, 10.0)
X_FRICTION = FrictionParameters(3.647, -2.702, 2.0, -2.0, 2.205, -1.656, 2.0, -2.0)
DESIGN = design_servo(X_AXIS, ServoDesignSettings())
# A DAC so fine and wide that it neither quantises nor saturates: the loop is then exactly linear.
IDEAL_DAC = DacSettings(bits=52, range_v=1e6)


def _ffric(alpha=0.6):
    return FrictionFeedforward(X_FRICTION, alpha, 1e-3, X_AXIS.volts_to_torque_nm_per_v)


def _run_linear_plant(strategy, reference_mm, disturbance_v=0.0):
    """The controller on the noise-free plant xn(k+1) = Ad xn + Bd (u - d), the model of Eq. 20."""
    ctl = AxisController(DESIGN, ControlStrategy.from_name(strategy), _ffric(), IDEAL_DAC)
    ctl.reset(float(reference_mm[0]))
    Ad, Bd = DESIGN.model.Ad, DESIGN.model.Bd.ravel()
    x = np.array([float(reference_mm[0]), 0.0])
    out = []
    for r in reference_mm:
        out.append(x[0])
        u = ctl.update(float(r), x[0], x[1]).command_v
        x = Ad @ x + Bd * (u - disturbance_v)
    return np.array(out)


@pytest.mark.parametrize("strategy", ["ppc", "ppc+dc"])
def test_runtime_loop_equals_the_designed_g11(strategy):
    # The position response of the run-time controller on the model plant must equal G11 of Eq. 26.
    t = np.arange(400) * 1e-3
    reference = 0.1 * np.sin(2 * np.pi * 8 * t) + 0.05 * t
    got = _run_linear_plant(strategy, reference)
    loop = DESIGN.closed_loop_ppc_dc if strategy == "ppc+dc" else DESIGN.closed_loop_ppc
    expected = control.forced_response(loop[0, 0], T=t, U=reference - reference[0]).outputs + reference[0]
    np.testing.assert_allclose(got, expected, atol=1e-12)


def test_zpetc_runtime_is_the_designed_cascade_delayed():
    # With ZPETC the position follows G11·Gzpetc, i.e. the reference delayed by the preview, nearly exactly.
    t = np.arange(600) * 1e-3
    reference = 0.2 * np.sin(2 * np.pi * 5 * t)
    got = _run_linear_plant("zpetc+ppc+dc", reference)
    d = DESIGN.zpetc.preview_steps
    b, a = DESIGN.zpetc.causal_coefficients()
    cascade = control.tf(b, a, 1e-3) * DESIGN.closed_loop_ppc_dc[0, 0]
    expected = control.forced_response(cascade, T=t, U=reference).outputs
    np.testing.assert_allclose(got[50:], expected[50:], atol=1e-9)
    # Near-unity gain, zero phase: within 0.1 % of the 5 Hz amplitude of the delayed reference.
    assert np.max(np.abs(got[50:] - reference[50 - d : len(t) - d])) < 0.2 * 1e-3


def test_disturbance_cancellation_removes_constant_disturbance_and_ppc_does_not():
    reference = np.zeros(3000)
    d = 0.5  # V at the amplifier input
    ppc = _run_linear_plant("ppc", reference, disturbance_v=d)
    dc = _run_linear_plant("ppc+dc", reference, disturbance_v=d)
    assert ppc[-1] == pytest.approx(-d / DESIGN.feedback_gain[0, 0], rel=1e-6)
    assert abs(dc[-1]) < 1e-9


def test_friction_feedforward_is_eq33():
    ff = _ffric(alpha=0.6)
    kakt = X_AXIS.volts_to_torque_nm_per_v
    for wr in (5.0, 50.0):
        torque = 3.647 * np.exp(-wr / 2.0) + 2.205 * (1 - np.exp(-wr / 2.0))
        assert ff.command_v(wr) == pytest.approx(0.6 * torque / kakt, rel=1e-12)
        torque = -2.702 * np.exp(wr / 2.0 * -1) + -1.656 * (1 - np.exp(-wr / 2.0))
        assert ff.command_v(-wr) == pytest.approx(0.6 * torque / kakt, rel=1e-12)
    assert ff.command_v(0.5e-3) == 0.0 and ff.command_v(-1e-3) == 0.0


def test_kalman_filter_is_fed_u_ppc_not_u():
    # Section 4: with FFRIC the estimator input excludes u_fc, so d^ estimates only what the feedforward left.
    ctl = AxisController(DESIGN, ControlStrategy.from_name("zpetc+ppc+dc+ffric"), _ffric(), IDEAL_DAC)
    ctl.reset(0.0)
    for k in range(50):
        out = ctl.update(0.01 * k, 0.0, 0.0)
    assert out.friction_command_v != 0.0
    assert ctl._u_kf_prev == pytest.approx(out.ppc_command_v)


def test_command_is_dac_quantised_and_saturated():
    ctl = AxisController(DESIGN, ControlStrategy.from_name("ppc"), _ffric(), DacSettings(16, 10.0))
    ctl.reset(0.0)
    q = 20.0 / 2**16
    out = ctl.update(0.0123, 0.0, 0.0)
    assert out.command_v / q == pytest.approx(round(out.command_v / q), abs=1e-9)
    ctl.reset(0.0)
    assert ctl.update(10.0, 0.0, 0.0).command_v == pytest.approx(10.0 - q)


def test_strategy_names_round_trip():
    for name in STRATEGY_NAMES:
        assert ControlStrategy.from_name(name).name == name
    with pytest.raises(ValueError, match="unknown strategy"):
        ControlStrategy.from_name("pid")
    assert AxisController(DESIGN, ControlStrategy.from_name("ppc"), _ffric()).delay_steps == 0
    assert AxisController(DESIGN, ControlStrategy.from_name("zpetc+ppc+dc"), _ffric()).delay_steps == 2


def _guarded_controller(strategy="zpetc+ppc+dc+ffric"):
    from axis_servo.following_error import FollowingErrorGuard

    guard = FollowingErrorGuard(1.0, 0.2, 100.0, 1e-3, max_delay_steps=DESIGN.zpetc.preview_steps)
    ctl = AxisController(DESIGN, ControlStrategy.from_name(strategy), _ffric(), IDEAL_DAC, guard)
    ctl.reset(0.0)
    return ctl


def test_amplifiers_off_give_0_v_and_the_filter_is_fed_0_v_not_the_ignored_command():
    ctl = _guarded_controller()
    for k in range(50):  # moving, enabled: a non-zero command the filter is fed
        ctl.update(0.01 * k, 0.0098 * k, 0.05)
    assert ctl.last.command_v != 0.0
    ctl.set_amplifiers_enabled(False)  # the command of the last tick went to a disabled amplifier
    xhat = np.array(ctl._xhat)
    F = (np.eye(3) - DESIGN.kalman_gain @ DESIGN.model.C) @ DESIGN.model.A
    measurements = [(0.49 + 0.001 * j, 0.3 - 0.01 * j) for j in range(40)]
    for j, (ym, wm) in enumerate(measurements):
        # A reference 5 mm away (the interpolator's program runs on): no trip while disabled.
        out = ctl.update(5.0 + j, ym, wm)
        xhat = F @ xhat + DESIGN.kalman_gain @ np.array([ym, wm])  # Eq. 3 with u = 0, in numpy
        assert out.command_v == 0.0 and out.ppc_command_v == 0.0 and out.friction_command_v == 0.0
        np.testing.assert_allclose(
            [out.estimated_position_mm, out.estimated_velocity_rad_s, out.estimated_disturbance_v],
            xhat,
            rtol=1e-12,
            atol=1e-12,
        )
    assert ctl.following_error_trip is None
    assert ctl.hold_mm == measurements[-1][0]


def test_amplifiers_on_again_hold_where_the_axis_stopped_whatever_the_reference():
    def disabled_then_enabled():
        ctl = _guarded_controller()
        for k in range(30):
            ctl.update(0.02 * k, 0.02 * k - 0.001, 0.1)
        ctl.set_amplifiers_enabled(False)
        for j in range(20):
            ctl.update(10.0, 0.6 + 0.001 * j, 0.05)
        ctl.set_amplifiers_enabled(True)
        return ctl

    a, b = disabled_then_enabled(), disabled_then_enabled()
    hold = a.hold_mm
    assert hold == 0.6 + 0.001 * 19
    for j in range(200):
        ym = hold + 0.002 * np.exp(-j / 20.0)
        out_a = a.update(3.0 + j, ym, 0.0)  # the program's reference, far away and moving
        out_b = b.update(hold, ym, 0.0)  # the held position itself
        assert out_a == out_b
    # It holds: the command pulls the axis back to the hold, and the guard, reset there, stays quiet.
    assert a.following_error_trip is None and out_a.reference_velocity_rad_s == 0.0


def test_a_trip_stays_latched_when_the_amplifiers_are_told_on():
    ctl = _guarded_controller("ppc")
    ctl.update(0.0, 0.0, 0.0)
    ctl.update(0.0, -0.5, 0.0)  # 0.5 mm error at rest: above MIN_FERROR 0.2 mm
    trip = ctl.following_error_trip
    assert trip is not None
    ctl.set_amplifiers_enabled(False)
    ctl.update(0.0, -0.5, 0.0)
    ctl.set_amplifiers_enabled(True)
    assert ctl.following_error_trip is trip
    assert ctl.update(0.0, -0.5, 0.0).command_v == 0.0
