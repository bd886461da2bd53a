"""Rigid inertia + viscous friction: ZOH step response against the closed form, current limit, convergence."""

import dataclasses
import math

import numpy as np
import pytest

from drive_plant_sim.drive import AxisDrive, zoh_coefficients


def _analytic(torque_nm, j, b, rg, t):
    """w(t) = (K/B)(1 - e^{-Bt/J}), x(t) = rg (K/B)(t - (J/B)(1 - e^{-Bt/J})) from rest at x = 0."""
    e = math.exp(-b * t / j)
    return (torque_nm / b) * (1.0 - e), rg * (torque_nm / b) * (t - (j / b) * (1.0 - e))


@pytest.mark.parametrize("n_periods", [1, 7, 200, 1000])
def test_step_response_matches_closed_form(frictionless_x, n_periods):
    p = frictionless_x
    axis = AxisDrive(p, 1e-3, np.random.default_rng(0))
    u = 1.25  # exactly on the DAC grid (4096 LSB), well below the current limit
    for _ in range(n_periods):
        axis.step(u)
    assert axis.applied_command_v == u
    torque = p.torque_constant_nm_per_a * p.amplifier_gain_a_per_v * u
    w, x = _analytic(
        torque, p.inertia_kg_m2, p.viscous_friction_nm_s_per_rad, 10.0 / (2 * math.pi), n_periods * 1e-3
    )
    assert axis.true_velocity_rad_s == pytest.approx(w, rel=1e-9)
    assert axis.true_position_mm == pytest.approx(x, rel=1e-9)
    assert axis.disturbance_torque_nm == 0.0


def test_first_period_matches_paper_discrete_model(frictionless_x):
    # Eq. 2 (x axis): Ad[1,1] = 0.995813, Bd[1] = 0.403726 (rad/s per V), Ad[0,1] = 0.001588 mm per rad/s.
    p = frictionless_x
    e, pp, g, _ = zoh_coefficients(p.inertia_kg_m2, p.viscous_friction_nm_s_per_rad, 1e-3)
    assert e == pytest.approx(0.995813, abs=1e-6)
    assert pp * p.amplifier_gain_a_per_v * p.torque_constant_nm_per_a == pytest.approx(0.403726, abs=2e-6)
    assert g * p.rg_mm_per_rad == pytest.approx(0.001588, abs=1e-6)


def test_pure_inertia_is_a_parabola(frictionless_x):
    p = dataclasses.replace(frictionless_x, viscous_friction_nm_s_per_rad=0.0)
    axis = AxisDrive(p, 1e-3, np.random.default_rng(0))
    for _ in range(100):
        axis.step(1.25)
    torque = p.torque_constant_nm_per_a * p.amplifier_gain_a_per_v * 1.25
    t = 0.1
    assert axis.true_velocity_rad_s == pytest.approx(torque / p.inertia_kg_m2 * t, rel=1e-12)
    assert axis.true_position_mm == pytest.approx(
        p.rg_mm_per_rad * 0.5 * torque / p.inertia_kg_m2 * t * t, rel=1e-12
    )


def test_current_limit(frictionless_x):
    p = frictionless_x
    axis = AxisDrive(p, 1e-3, np.random.default_rng(0))
    axis.step(9.0)  # Ka u = 58.4 A > 50 A
    assert axis.current_a == 50.0
    assert axis.motor_torque_nm == pytest.approx(50.0 * 0.4769, rel=1e-15)
    w, _ = _analytic(50.0 * 0.4769, p.inertia_kg_m2, p.viscous_friction_nm_s_per_rad, 1.0, 1e-3)
    assert axis.true_velocity_rad_s == pytest.approx(w, rel=1e-9)
    axis.step(-9.0)
    assert axis.current_a == -50.0
    axis.step(5.0)  # 32.4 A: inside the limit
    assert axis.current_a == pytest.approx(6.4898 * 5.0, rel=1e-15)


def _run(params, substeps, commands):
    axis = AxisDrive(params, 1e-3, np.random.default_rng(0), substeps=substeps)
    for u in commands:
        axis.step(u)
    return axis.true_position_mm, axis.true_velocity_rad_s


def test_substep_refinement_converges_with_friction(x_axis):
    # Constant 1.5 V: Kt Ka u = 4.64 N·m > T+stat = 3.647, so the axis breaks away and runs on the Stribeck
    # branch (friction varies with w). The mid-point scheme is second order: halving the sub-step divides the
    # error by about 4.
    commands = [1.5] * 60
    ref_x, ref_w = _run(x_axis, 1280, commands)
    errors = []
    for n in (5, 10, 20, 40):
        x, w = _run(x_axis, n, commands)
        errors.append((abs(x - ref_x), abs(w - ref_w)))
    for (ex0, ew0), (ex1, ew1) in zip(errors, errors[1:], strict=False):
        assert ex1 < ex0 / 3.0 and ew1 < ew0 / 3.0
    # At the default 10 sub-steps the error is far below one encoder count (2.4e-3 mm).
    assert errors[1][0] < 1e-6 and errors[1][1] < 1e-5 * abs(ref_w)


def test_substep_refinement_converges_through_reversals(x_axis):
    # Reversing command: zero crossings and sticking inside the run. Convergence holds (at least first order).
    commands = [2.0 * math.sin(2 * math.pi * 10.0 * k * 1e-3) for k in range(250)]
    ref_x, _ = _run(x_axis, 1280, commands)
    errs = [abs(_run(x_axis, n, commands)[0] - ref_x) for n in (5, 20, 80)]
    assert errs[1] < errs[0] / 2.0 or errs[1] < 1e-9
    assert errs[2] < errs[1] / 2.0 or errs[2] < 1e-9
    assert errs[1] < 1e-4  # 20 sub-steps: 0.1 µm
