"""Encoder: 4096 counts/rev, 10 mm pitch -> 2.441 µm per count, floor (edge counting); tachometer noise."""

import math

import numpy as np
import pytest

from cnc_core.encoder import encoder_count, encoder_position_mm, tachometer_noise_rad_s

Q_MM = 10.0 / 4096  # one count of the paper's encoder on a 10 mm pitch


def test_one_revolution_is_4096_counts():
    assert encoder_count(10.0, 4096, 10.0) == 4096
    assert encoder_position_mm(10.0, 4096, 10.0) == 10.0
    assert pytest.approx(2.441e-3, abs=1e-6) == Q_MM


def test_floor_quantisation_counts_edges():
    assert encoder_count(0.5 * Q_MM, 4096, 10.0) == 0
    assert encoder_count(0.999 * Q_MM, 4096, 10.0) == 0
    assert encoder_count(Q_MM, 4096, 10.0) == 1
    assert encoder_count(-0.5 * Q_MM, 4096, 10.0) == -1  # floor, not truncation
    assert encoder_position_mm(3.0 * Q_MM + 1e-9, 4096, 10.0) == 3.0 * Q_MM
    for k in range(-5000, 5000, 37):
        assert encoder_count(k * Q_MM, 4096, 10.0) == k


def test_error_is_uniform_on_one_count():
    x = np.random.default_rng(1).uniform(-50.0, 50.0, 200_000)
    err = np.array([encoder_position_mm(v, 4096, 10.0) for v in x]) - x
    assert err.max() <= 0.0 and err.min() > -Q_MM
    assert np.mean(err) == pytest.approx(-Q_MM / 2, abs=0.01 * Q_MM)
    assert np.var(err) == pytest.approx(4.9671e-7, rel=0.02)  # Rx~ of Eq. 4 = q**2/12


def test_tachometer_noise_is_one_scaled_normal_draw_per_call():
    rng, reference = np.random.default_rng(5), np.random.default_rng(5)
    for _ in range(100):
        assert tachometer_noise_rad_s(0.05, rng) == math.sqrt(0.05) * reference.standard_normal()


def test_tachometer_noise_variance_is_0_05():
    rng = np.random.default_rng(2)
    n = 20_000
    samples = np.array([tachometer_noise_rad_s(0.05, rng) for _ in range(n)])
    # The sample variance of n normal draws has standard deviation 0.05 sqrt(2/(n-1)): allow 5 of them.
    assert np.var(samples, ddof=1) == pytest.approx(0.05, abs=5 * 0.05 * math.sqrt(2 / (n - 1)))
