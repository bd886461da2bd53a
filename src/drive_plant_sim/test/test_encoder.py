"""The axis reads its position through the encoder of cnc_core: whole counts of 10 mm / 4096."""

import math

import numpy as np
import pytest

from drive_plant_sim.drive import AxisDrive


def test_one_revolution_is_4096_counts(x_axis):
    assert x_axis.encoder_resolution_mm == pytest.approx(2.441e-3, abs=1e-6)
    axis = AxisDrive(x_axis, 1e-3, np.random.default_rng(0), initial_position_mm=10.0)
    assert axis.measured_count == 4096
    assert axis.measured_position_mm == 10.0
    # One revolution of the motor angle.
    assert axis.motor_angle_rad == pytest.approx(2.0 * math.pi, rel=1e-15)


def test_reading_is_the_floor_of_the_true_position(x_axis):
    q = 10.0 / 4096
    axis = AxisDrive(x_axis, 1e-3, np.random.default_rng(0))
    for x in (-1.5 * q, -0.5 * q, 0.0, 0.25 * q, 0.999 * q, 7.0 * q, 7.5 * q):
        axis.set_position_mm(x)
        assert axis.measured_count == math.floor(x / q + 1e-12)
        assert axis.measured_position_mm == pytest.approx(math.floor(x / q + 1e-12) * q, abs=1e-15)
