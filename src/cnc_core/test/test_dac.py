"""DAC: 16-bit grid over ±10 V (q = 20/2**16 V) and saturation."""

import numpy as np
import pytest

from cnc_core.dac import dac_step_v, quantise_dac

Q = 20.0 / 65536.0  # 0.30518 mV


def test_step_is_20_volts_over_2_to_16():
    assert dac_step_v(16, 10.0) == Q
    assert pytest.approx(7.7610e-9, rel=1e-4) == Q**2 / 12.0  # Ru~ of Eq. 4


def test_values_on_grid_are_exact_and_others_round_to_nearest():
    assert quantise_dac(1.25, 16, 10.0) == 1.25  # 4096 q
    assert quantise_dac(0.0, 16, 10.0) == 0.0
    assert quantise_dac(0.49 * Q, 16, 10.0) == 0.0
    assert quantise_dac(0.51 * Q, 16, 10.0) == Q
    assert quantise_dac(-0.51 * Q, 16, 10.0) == -Q
    assert quantise_dac(0.5 * Q, 16, 10.0) == Q  # ties upwards
    u = np.random.default_rng(0).uniform(-9.9, 9.9, 2000)
    out = np.array([quantise_dac(v, 16, 10.0) for v in u])
    codes = out / Q
    assert np.all(codes == np.round(codes))
    assert np.max(np.abs(out - u)) <= Q / 2 + 1e-15


def test_saturation_two_complement_rails():
    assert quantise_dac(12.0, 16, 10.0) == 10.0 - Q
    assert quantise_dac(10.0, 16, 10.0) == 10.0 - Q
    assert quantise_dac(float("inf"), 16, 10.0) == 10.0 - Q
    assert quantise_dac(-10.0, 16, 10.0) == -10.0
    assert quantise_dac(-1e9, 16, 10.0) == -10.0
    with pytest.raises(ValueError):
        quantise_dac(float("nan"), 16, 10.0)
