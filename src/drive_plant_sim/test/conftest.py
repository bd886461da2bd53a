"""Shared fixtures: the x and y axes of Erkorkmaz & Altintas (2001), Part III (Section 4, Eq. 2 / Eq. 32)."""

from __future__ import annotations

import dataclasses

import pytest

from cnc_core.friction import FrictionParameters
from drive_plant_sim.drive import DriveParameters

# Eq. 32 parameters as printed in Section 4.
FRICTION_X = FrictionParameters(3.647, -2.702, 2.0, -2.0, 2.205, -1.656, 2.0, -2.0)
FRICTION_Y = FrictionParameters(3.652, -3.218, 4.1, -3.6, 3.058, -2.739, 5.4, -4.2)


def _axis(ka: float, j: float, b: float, friction: FrictionParameters) -> DriveParameters:
    return DriveParameters(
        amplifier_gain_a_per_v=ka,
        torque_constant_nm_per_a=0.4769,
        inertia_kg_m2=j,
        viscous_friction_nm_s_per_rad=b,
        screw_pitch_mm=10.0,
        encoder_counts_per_rev=4096,
        dac_bits=16,
        dac_range_v=10.0,
        current_limit_a=50.0,
        tachometer_noise_variance_rad2_s2=0.05,
        friction=friction,
    )


X_AXIS = _axis(6.4898, 0.007650, 0.0321, FRICTION_X)
Y_AXIS = _axis(7.5768, 0.00979005, 0.0287, FRICTION_Y)


@pytest.fixture
def x_axis() -> DriveParameters:
    return X_AXIS


@pytest.fixture
def y_axis() -> DriveParameters:
    return Y_AXIS


@pytest.fixture
def frictionless_x() -> DriveParameters:
    return dataclasses.replace(X_AXIS, friction=FrictionParameters.frictionless())
