"""The one-step integration far from rest agrees with the sub-stepped integration it replaces."""

import numpy as np

from cnc_core.friction import FrictionParameters
from drive_plant_sim.drive import AxisDrive, DriveParameters

X = DriveParameters(
    amplifier_gain_a_per_v=6.4898,
    torque_constant_nm_per_a=0.4769,
    inertia_kg_m2=0.007650,
    viscous_friction_nm_s_per_rad=0.0321,
    screw_pitch_mm=10.0,
    encoder_counts_per_rev=4096,
    dac_bits=16,
    dac_range_v=10.0,
    current_limit_a=50.0,
    tachometer_noise_variance_rad2_s2=0.0,
    friction=FrictionParameters(3.647, -2.702, 2.0, -2.0, 2.205, -1.656, 2.0, -2.0),
)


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
