"""Eq. 32 friction curve against hand evaluation at w = ±1, ±10 rad/s (parameters of Section 4)."""

import math

import pytest

from cnc_core.friction import FrictionParameters, branch_friction_nm, branch_torque_nm

# Eq. 32 parameters as printed in Section 4.
FRICTION_X = FrictionParameters(3.647, -2.702, 2.0, -2.0, 2.205, -1.656, 2.0, -2.0)
FRICTION_Y = FrictionParameters(3.652, -3.218, 4.1, -3.6, 3.058, -2.739, 5.4, -4.2)


def test_x_axis_hand_values():
    # w = +1: 3.647 e^-0.5 + 2.205 (1 - e^-0.5)
    assert branch_friction_nm(1, 1.0, FRICTION_X) == pytest.approx(3.079617, abs=1e-6)
    # w = +10: 3.647 e^-5 + 2.205 (1 - e^-5)
    assert branch_friction_nm(1, 10.0, FRICTION_X) == pytest.approx(2.214716, abs=1e-6)
    # w = -1: -2.702 e^-0.5 - 1.656 (1 - e^-0.5)
    assert branch_friction_nm(-1, -1.0, FRICTION_X) == pytest.approx(-2.290431, abs=1e-6)
    assert branch_friction_nm(-1, -10.0, FRICTION_X) == pytest.approx(-1.663048, abs=1e-6)


def test_y_axis_hand_values():
    for w, stat, om1, coul, om2 in (
        (1.0, 3.652, 4.1, 3.058, 5.4),
        (10.0, 3.652, 4.1, 3.058, 5.4),
        (-1.0, -3.218, -3.6, -2.739, -4.2),
        (-10.0, -3.218, -3.6, -2.739, -4.2),
    ):
        expected = stat * math.exp(-w / om1) + coul * (1.0 - math.exp(-w / om2))
        direction = 1 if w > 0 else -1
        assert branch_friction_nm(direction, w, FRICTION_Y) == pytest.approx(expected, rel=1e-12)
        assert branch_torque_nm(w, FRICTION_Y.branch(direction)) == pytest.approx(expected, rel=1e-12)
    # y at +1 by hand: 3.652 e^(-1/4.1) + 3.058 (1 - e^(-1/5.4)) = 2.861576 + 0.516954
    assert branch_friction_nm(1, 1.0, FRICTION_Y) == pytest.approx(3.378530, abs=1e-6)


def test_static_limits_and_coulomb_asymptotes():
    assert branch_friction_nm(1, 0.0, FRICTION_X) == 3.647  # w -> 0+
    assert branch_friction_nm(-1, 0.0, FRICTION_X) == -2.702  # w -> 0-
    assert branch_friction_nm(1, 1e6, FRICTION_X) == pytest.approx(2.205)
    assert branch_friction_nm(-1, -1e6, FRICTION_X) == pytest.approx(-1.656)


def test_branch_constants_are_the_printed_parameters_with_reciprocal_velocities():
    assert FRICTION_Y.branch(1) == (3.652, 1.0 / 4.1, 3.058, 1.0 / 5.4)
    assert FRICTION_Y.branch(-1) == (-3.218, 1.0 / -3.6, -2.739, 1.0 / -4.2)


def test_small_velocity_keeps_the_coulomb_term_accurate():
    # Frictionless static term: Eq. 32 is T+coul (1 - e^(-w/Ω2)) = T+coul w/Ω2 (1 - w/(2 Ω2) + ...).
    coulomb_only = FrictionParameters(0.0, 0.0, 1.0, -1.0, 2.0, -2.0, 4.0, -4.0)
    w = 1e-9
    assert branch_friction_nm(1, w, coulomb_only) == pytest.approx(2.0 * w / 4.0, rel=1e-8)


def test_parameter_signs_are_validated():
    with pytest.raises(ValueError):
        FrictionParameters(3.6, 2.7, 2.0, -2.0, 2.2, -1.6, 2.0, -2.0)
    with pytest.raises(ValueError):
        FrictionParameters(3.6, -2.7, 2.0, 2.0, 2.2, -1.6, 2.0, -2.0)
