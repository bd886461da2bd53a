"""The one-step integration far from rest agrees with the sub-stepped integration it replaces."""

import dataclasses

import numpy as np

from drive_plant_sim.drive import AxisDrive

from .conftest import X_AXIS

# The x axis of the paper (conftest.py), with a noiseless tachometer.
X = dataclasses.replace(X_AXIS, tachometer_noise_variance_rad2_s2=0.0)


def _run(fast_velocity_factor, substeps):
    drive = AxisDrive(
        X, 1e-3, np.random.default_rng(0), substeps=substeps, fast_velocity_factor=fast_velocity_factor
    )
    t = np.arange(1500) * 1e-3
    # Open loop: accelerate, reverse through zero, and come back, so every regime is visited.
    command = 3.0 * np.sin(2 * np.pi * 1.5 * t)
    x, w = [], []
    for u in command:
        drive.step(float(u))
        x.append(drive.true_position_mm)
        w.append(drive.true_velocity_rad_s)
    return np.array(x), np.array(w)


def test_fast_step_matches_fine_sub_steps():
    reference_x, reference_w = _run(None, 200)  # always sub-stepped, 5 µs steps: the reference solution
    x, w = _run(8.0, 10)
    assert np.max(np.abs(w)) > 100.0  # the run does go fast enough for the one-step path
    # The 10 sub-steps themselves are first order near zero crossings (about 6e-5 mm here); the
    # one-step path must not add to that visibly.
    assert np.max(np.abs(x - reference_x)) < 1e-4  # mm, a 24th of an encoder count
    assert np.max(np.abs(w - reference_w)) < 1e-3  # rad/s


def test_fast_step_is_used_far_from_rest_only():
    slow_x, _ = _run(None, 10)
    x, _ = _run(8.0, 10)
    assert not np.array_equal(x, slow_x)  # the one-step path was taken somewhere
    assert np.max(np.abs(x - slow_x)) < 1e-6
