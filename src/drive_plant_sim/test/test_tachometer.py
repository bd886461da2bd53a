"""Tachometer noise statistics and bit-for-bit reproducibility of the seeded plant."""

import math

import numpy as np
import pytest

from drive_plant_sim.drive import AxisDrive, DrivePlant


def test_noise_variance_is_0_05(x_axis):
    axis = AxisDrive(x_axis, 1e-3, np.random.default_rng(123))
    n = 20_000
    samples = np.empty(n)
    for k in range(n):
        axis.step(0.0)  # stays stuck at rest: true velocity exactly 0
        samples[k] = axis.measured_velocity_rad_s
    assert axis.true_velocity_rad_s == 0.0
    # Sample variance of n Gaussian samples has standard deviation 0.05 sqrt(2/(n-1)) = 5.0e-4: allow 5 sigma.
    assert np.var(samples, ddof=1) == pytest.approx(0.05, abs=5 * 0.05 * math.sqrt(2 / (n - 1)))
    assert abs(np.mean(samples)) < 5 * math.sqrt(0.05 / n)


def _record(x_axis, y_axis, seed):
    plant = DrivePlant({"x": x_axis, "y": y_axis}, 1e-3, seed)
    out = []
    for k in range(300):
        u = 2.0 * math.sin(2 * math.pi * 5.0 * k * 1e-3)
        plant.step({"x": u, "y": -u})
        for name in plant.axis_names:
            a = plant[name]
            out.append(
                (
                    a.measured_position_mm,
                    a.measured_velocity_rad_s,
                    a.true_position_mm,
                    a.disturbance_torque_nm,
                )
            )
    return out, plant


def test_same_seed_is_bit_identical_and_different_seed_differs(x_axis, y_axis):
    a, plant = _record(x_axis, y_axis, 7)
    b, _ = _record(x_axis, y_axis, 7)
    c, _ = _record(x_axis, y_axis, 8)
    assert a == b
    assert [r[1] for r in a] != [r[1] for r in c]
    # Noise only enters the measurement: the true trajectories do not depend on the seed.
    assert [r[2] for r in a] == [r[2] for r in c]
    assert plant.tick == 300 and plant.time_s == pytest.approx(0.3)


def test_plant_requires_every_axis_command(x_axis, y_axis):
    plant = DrivePlant({"x": x_axis, "y": y_axis}, 1e-3, 0)
    with pytest.raises(KeyError):
        plant.step({"x": 0.0})
