"""The servo design of Sections 2-3 from the shipped configuration, against the paper's printed numbers.

Tolerances are those of the acceptance criteria of the foundation issue. Where the emulation and a
printed value differ beyond the printed digits, the test says why and checks an independent closed form.
"""

import cmath
import math

import numpy as np
import pytest

from axis_servo.build import design_for_axis
from axis_servo.kalman import pole_natural_frequency_damping
from cnc_bringup.design_report import design_summary
from cnc_core.config import load_config

import paper

AXES = ("x", "y")


@pytest.fixture(scope="module")
def designs():
    config = load_config()
    return {a: design_for_axis(config, a) for a in AXES}


def _printed(value, decimals=6):
    return np.round(np.asarray(value, dtype=float), decimals)


@pytest.mark.parametrize("axis", AXES)
def test_augmented_model_matches_printed_digits(designs, axis):
    m = designs[axis].model
    np.testing.assert_array_equal(_printed(m.A), paper.A[axis])
    np.testing.assert_array_equal(_printed(m.B.ravel()), paper.B[axis])
    np.testing.assert_array_equal(_printed(m.W), paper.W[axis])
    np.testing.assert_array_equal(m.C, paper.C)
    np.testing.assert_array_equal(m.V, paper.V)


@pytest.mark.parametrize("axis", AXES)
def test_kalman_gain_within_0_002_percent_of_eq5(designs, axis):
    # README: within 0.002 % of Eq. 5. Eq. 5 prints six decimals, so an entry as small as 0.000639 (y,
    # row 1, column 2) carries only three significant digits: there the printing itself rounds by up to
    # half a unit of the sixth decimal (5e-7, 0.08 % of it), and that is all the test can ask.
    gain = designs[axis].kalman_gain
    np.testing.assert_allclose(gain, paper.KALMAN_GAIN[axis], rtol=2e-5, atol=5e-7)


@pytest.mark.parametrize("axis", AXES)
def test_observer_poles_within_0_001_of_eq5(designs, axis):
    poles = designs[axis].kalman.observer_poles
    for printed in paper.OBSERVER_POLES[axis]:
        assert min(abs(p - printed) for p in poles) < 1e-3


@pytest.mark.parametrize("axis", AXES)
def test_observer_natural_frequency_and_damping(designs, axis):
    Ts = designs[axis].settings.sample_period_s
    got = sorted(
        {
            tuple(np.round(pole_natural_frequency_damping(p, Ts), 2))
            for p in designs[axis].kalman.observer_poles
        }
    )
    for (fn, zeta), (fn_p, zeta_p) in zip(got, paper.OBSERVER_FREQUENCY_DAMPING[axis], strict=True):
        assert fn == pytest.approx(fn_p, abs=0.02)
        assert zeta == pytest.approx(zeta_p, abs=0.01)


def test_desired_poles_and_characteristic_polynomial_eqs_7_to_9(designs):
    Ts = designs["x"].settings.sample_period_s
    p = designs["x"].control_poles
    assert max(p, key=lambda z: z.imag) == pytest.approx(paper.DISCRETE_CONTROL_POLE, abs=5e-7)
    s = cmath.log(max(p, key=lambda z: z.imag)) / Ts
    assert s == pytest.approx(paper.CONTINUOUS_CONTROL_POLE, abs=0.005)
    from axis_servo.pole_placement import characteristic_polynomial

    np.testing.assert_allclose(characteristic_polynomial(p), paper.CHARACTERISTIC_POLYNOMIAL, atol=5e-7)


def test_kalman_measurement_variances_are_one_quantisation_step(designs):
    """Section 4: Rx~ and Ru~ of Eq. 4 are q²/12 of one encoder count and one DAC step."""
    config = load_config()
    x = config.axis("x")
    encoder_step_mm = x["screw_pitch_mm"] / x["encoder_counts_per_rev"]
    dac_step_v = 2 * x["dac_range_v"] / 2 ** x["dac_bits"]
    assert encoder_step_mm * 1e3 == pytest.approx(paper.ENCODER_COUNT_UM, abs=5e-4)
    assert encoder_step_mm**2 / 12 == pytest.approx(paper.ENCODER_VARIANCE_MM2, rel=1e-4)
    assert dac_step_v**2 / 12 == pytest.approx(paper.DAC_VARIANCE_V2, rel=1e-4)
    kalman = config.controller["kalman"]
    assert kalman["encoder_noise_variance_mm2"] == paper.ENCODER_VARIANCE_MM2
    assert kalman["dac_noise_variance_v2"] == paper.DAC_VARIANCE_V2


@pytest.mark.parametrize("axis", AXES)
def test_controllability_matrix_eq_11(designs, axis):
    from axis_servo.pole_placement import controllability_matrix

    m = designs[axis].model
    np.testing.assert_array_equal(_printed(controllability_matrix(m.Ad, m.Bd)), paper.CONTROLLABILITY[axis])


@pytest.mark.parametrize("axis", AXES)
def test_feedback_gain_eq13_to_the_printed_digits(designs, axis):
    gain = designs[axis].feedback_gain.ravel()
    if axis == "x":
        np.testing.assert_array_equal(np.round(gain, 4), paper.FEEDBACK_GAIN["x"])
    else:
        # y: Kc2 to the printed digits; Kc1 = 53.08370 rounds to 53.0837, one unit of the fourth decimal
        # below the printed 53.0838 (README says so), inside the acceptance tolerance of 0.1 %.
        assert round(gain[1], 4) == paper.FEEDBACK_GAIN["y"][1]
        assert gain[0] == pytest.approx(paper.FEEDBACK_GAIN["y"][0], rel=1e-3)


@pytest.mark.parametrize("axis", AXES)
def test_table1_zeros_poles_gain(designs, axis):
    g11 = designs[axis].g11
    for printed, computed in ((paper.G11_ZEROS[axis], g11.zeros), (paper.G11_POLES[axis], g11.poles)):
        assert len(computed) == len(printed)
        remaining = list(computed)
        for value in printed:
            i = int(np.argmin([abs(c - value) for c in remaining]))
            assert abs(remaining.pop(i) - value) < 1e-3, (value, computed)
    assert g11.gain == pytest.approx(paper.G11_GAIN[axis], rel=5e-3)


@pytest.mark.parametrize("axis", AXES)
def test_zpetc_eq31(designs, axis):
    zp = designs[axis].zpetc
    assert round(zp.gain, 4) == paper.ZPETC_GAIN[axis]  # README: the gain to the printed digits
    assert zp.preview_steps == 2
    roots = np.roots(zp.numerator)
    real_root = roots[np.argmin(np.abs(roots.imag))].real
    assert round(real_root, 3) == paper.ZPETC_NUMERATOR_ROOT
    quadratic = np.poly(roots[np.abs(roots.imag) > 1e-9]).real
    rounded = [round(quadratic[0], 0), round(quadratic[1], 3), round(quadratic[2], 4)]
    np.testing.assert_array_equal(rounded, paper.ZPETC_QUADRATIC)
    np.testing.assert_array_equal(np.round(np.roots(zp.denominator), 4), [paper.ZPETC_DENOMINATOR_ROOT[axis]])


def test_tracking_bandwidth_and_resonance_section_3_3(designs):
    f = designs["x"].frequency
    assert f.tracking_bandwidth_ppc_hz == pytest.approx(paper.TRACKING_BANDWIDTH_PPC_HZ, rel=0.02)
    assert f.tracking_resonance.frequency_hz == pytest.approx(paper.TRACKING_RESONANCE_HZ, abs=0.5)
    # ZPETC bandwidth: G11·Gzpetc = (z - z1)(1 - z1 z) / (z (1 - z1)²), whose magnitude on the unit circle
    # is |e^{jθ} - z1|² / (1 - z1)² = (1 + z1² - 2 z1 cos θ) / (1 - z1)². Setting that to 10^(-3/20)
    # gives θ in closed form: 181.7 Hz for z1 = -0.9986. The paper prints 184.5 Hz (1.5 % higher,
    # inside the 2 % acceptance band), most likely read off Fig. 2(a); our figure equals the closed form.
    z1 = designs["x"].zpetc.uncancelled_zeros[0].real
    level = 10 ** (-3 / 20)
    theta = math.acos((1 + z1**2 - level * (1 - z1) ** 2) / (2 * z1))
    closed_form_hz = theta / (2 * math.pi * designs["x"].settings.sample_period_s)
    assert f.tracking_bandwidth_zpetc_hz == pytest.approx(closed_form_hz, abs=0.05)
    assert f.tracking_bandwidth_zpetc_hz == pytest.approx(paper.TRACKING_BANDWIDTH_ZPETC_HZ, rel=0.02)


def test_disturbance_response_section_3_3(designs):
    d = designs["x"]
    f = d.frequency
    # PPC at DC: at rest u = d and u = -Kc1·x (the estimator is unbiased at DC), so x/T = 1/(Kc1 Ka Kt):
    # 6.67 µm/N·m. The paper prints 6.5 (read from Fig. 2(b); its own 1.8 N·m -> 11.7 µm uses 6.5).
    kakt = d.parameters.volts_to_torque_nm_per_v
    closed_form = 1000.0 / (d.feedback_gain[0, 0] * kakt)
    assert f.disturbance_dc_ppc_um_per_nm == pytest.approx(closed_form, rel=1e-9)
    assert f.disturbance_dc_ppc_um_per_nm == pytest.approx(paper.DISTURBANCE_PPC_DC_UM_PER_NM, abs=0.2)
    assert f.disturbance_peak_ppc.value == pytest.approx(paper.DISTURBANCE_PPC_PEAK_UM_PER_NM, abs=0.2)
    assert f.disturbance_dc_ppc_dc_um_per_nm == pytest.approx(0.0, abs=1e-6)
    assert f.disturbance_peak_ppc_dc.value == pytest.approx(paper.DISTURBANCE_PPC_DC_PEAK_UM_PER_NM, abs=0.2)
    assert f.disturbance_peak_ppc_dc.frequency_hz == pytest.approx(paper.DISTURBANCE_PPC_DC_PEAK_HZ, abs=1.5)


def test_kalman_covariances_are_the_quantisation_variances():
    # q²/12 for one encoder count (10 mm / 4096) and one 16-bit DAC step over ±10 V.
    c = load_config()
    k = c.controller["kalman"]
    q_mm = c.axis("x")["screw_pitch_mm"] / c.axis("x")["encoder_counts_per_rev"]
    assert q_mm * 1000 == pytest.approx(paper.ENCODER_COUNT_UM, abs=5e-4)
    assert k["encoder_noise_variance_mm2"] == pytest.approx(q_mm**2 / 12, rel=1e-3)
    q_v = 2 * c.axis("x")["dac_range_v"] / 2 ** c.axis("x")["dac_bits"]
    assert k["dac_noise_variance_v2"] == pytest.approx(q_v**2 / 12, rel=1e-3)


def test_summary_has_the_documented_json_keys(designs):
    s = design_summary(designs["x"], "x")
    assert np.shape(s["kalman_gain"]) == (3, 2)
    assert np.shape(s["feedback_gain"]) == (1, 2)
    assert all(len(p) == 2 for p in s["observer_poles"])
    assert set(s["g11"]) >= {"zeros", "poles", "gain"}
    assert set(s["zpetc"]) >= {"gain", "numerator", "denominator", "preview_steps"}
    assert set(s["tracking_bandwidth_hz"]) == {"ppc", "zpetc"}
    assert isinstance(s["tracking_resonance_hz"], float)
    for key in ("ppc", "ppc_dc"):
        assert set(s["disturbance_um_per_nm"][key]) == {"dc", "peak", "peak_hz"}


def test_cnc_design_json_and_bode_plots(tmp_path, capsys):
    import json

    from cnc_bringup.cli import main

    assert main(["design", "--axis", "y", "--json", "--plot", str(tmp_path)]) == 0
    summary = json.loads(capsys.readouterr().out)
    np.testing.assert_allclose(summary["feedback_gain"][0], paper.FEEDBACK_GAIN["y"], rtol=1e-3)
    for name in ("fig2a_tracking_y.png", "fig2b_disturbance_y.png"):
        assert (tmp_path / name).stat().st_size > 10_000
    assert main(["design", "--axis", "x"]) == 0
    report = capsys.readouterr().out
    assert "Kc = [48.4581 0.6027]" in report and "gain 1.8205" in report
