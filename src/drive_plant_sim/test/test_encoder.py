"""Encoder: 4096 counts/rev, 10 mm pitch -> 2.441 µm per count, floor (edge counting)."""

import math

import numpy as np
import pytest

from cnc_core.encoder import encoder_count, encoder_position_mm
from drive_plant_sim.drive import AxisDrive


def test_one_revolution_is_4096_counts(x_axis):
    assert encoder_count(10.0, 4096, 10.0) == 4096
    assert x_axis.encoder_resolution_mm == pytest.approx(2.441e-3, abs=1e-6)
    axis = AxisDrive(x_axis, 1e-3, np.random.default_rng(0), initial_position_mm=10.0)
    assert axis.measured_count == 4096
    assert axis.measured_position_mm == 10.0
    # One revolution of the motor angle.
    assert axis.motor_angle_rad == pytest.approx(2.0 * math.pi, rel=1e-15)


def test_floor_quantisation_counts_edges():
    q = 10.0 / 4096
    assert encoder_count(0.5 * q, 4096, 10.0) == 0
    assert encoder_count(0.999 * q, 4096, 10.0) == 0
    assert encoder_count(q, 4096, 10.0) == 1
    assert encoder_count(-0.5 * q, 4096, 10.0) == -1  # floor, not truncation
    assert encoder_position_mm(3.0 * q + 1e-9, 4096, 10.0) == 3.0 * q
    for k in range(-5000, 5000, 37):
        assert encoder_count(k * q, 4096, 10.0) == k


def test_error_is_uniform_on_one_count():
    q = 10.0 / 4096
    x = np.random.default_rng(1).uniform(-50.0, 50.0, 200_000)
    err = np.array([encoder_position_mm(v, 4096, 10.0) for v in x]) - x
    assert err.max() <= 0.0 and err.min() > -q
    assert np.mean(err) == pytest.approx(-q / 2, abs=0.01 * q)
    assert np.var(err) == pytest.approx(4.9671e-7, rel=0.02)  # Rx~ of Eq. 4 = q**2/12
