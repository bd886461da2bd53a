"""The design core against closed forms and against an independent route to the same matrices."""

import math

import control
import numpy as np
import pytest
import scipy.linalg

from axis_servo.axis_model import AxisModelParameters, augmented_axis_model
from axis_servo.closed_loop import closed_loop_system, minimal_tracking_transfer_function, zero_pole_gain
from axis_servo.design import ServoDesignSettings, design_servo
from axis_servo.kalman import pole_natural_frequency_damping, steady_state_kalman_gain
from axis_servo.pole_placement import desired_discrete_poles, feedback_gain
from axis_servo.zpetc import design_zpetc, split_zeros, zero_damping_ratio

# The paper's x axis (Section 4 and Eq. 2).
X_AXIS = AxisModelParameters(6.4898, 0.4769, 0.007650, 0.0321, 10.0)
TS = 1e-3


def test_zoh_discretisation_matches_closed_form():
    J, B, K = X_AXIS.inertia_kg_m2, X_AXIS.viscous_friction_nm_s_per_rad, X_AXIS.volts_to_torque_nm_per_v
    rg = X_AXIS.transmission_mm_per_rad
    a = B / J
    m = augmented_axis_model(X_AXIS, TS)
    e = math.exp(-a * TS)
    np.testing.assert_allclose(m.Ad, [[1, rg * (1 - e) / a], [0, e]], rtol=1e-12)
    np.testing.assert_allclose(
        m.Bd.ravel(), [rg * K / (J * a) * (TS - (1 - e) / a), K / (J * a) * (1 - e)], rtol=1e-9
    )


def test_kalman_gain_is_the_filter_form_of_the_riccati_solution():
    # Independent route: solve the DARE for the prior covariance P, then Kobs = P Cᵀ (C P Cᵀ + Rv)⁻¹.
    m = augmented_axis_model(X_AXIS, TS)
    s = ServoDesignSettings()
    Q = m.W @ s.process_noise_covariance @ m.W.T
    P = scipy.linalg.solve_discrete_are(m.A.T, m.C.T, Q, s.measurement_noise_covariance)
    expected = P @ m.C.T @ np.linalg.inv(m.C @ P @ m.C.T + s.measurement_noise_covariance)
    k = steady_state_kalman_gain(m, s.process_noise_covariance, s.measurement_noise_covariance)
    np.testing.assert_allclose(k.kalman_gain, expected, rtol=1e-7)
    # The predictor-form gain of control.dlqe is A·Kobs: a different matrix, as design.md warns.
    predictor, _, _ = control.dlqe(m.A, np.eye(3), m.C, Q, s.measurement_noise_covariance)
    np.testing.assert_allclose(predictor, m.A @ expected, rtol=1e-6)


def test_pole_placement_places_the_poles():
    m = augmented_axis_model(X_AXIS, TS)
    poles = desired_discrete_poles(30.0, 0.7, TS)
    Kc = feedback_gain(m.Ad, m.Bd, poles)
    got = np.sort_complex(np.linalg.eigvals(m.Ad - m.Bd @ Kc))
    np.testing.assert_allclose(got, np.sort_complex(poles), atol=1e-12)
    fn, zeta = pole_natural_frequency_damping(poles[0], TS)
    assert fn == pytest.approx(30.0, rel=1e-12) and zeta == pytest.approx(0.7, rel=1e-12)


def test_uncontrollable_axis_is_refused():
    with pytest.raises(ValueError, match="not controllable"):
        feedback_gain(np.eye(2), np.zeros((2, 1)), desired_discrete_poles(30.0, 0.7, TS))


def test_closed_loop_is_the_separation_of_control_and_observer_poles():
    d = design_servo(X_AXIS, ServoDesignSettings())
    poles = np.linalg.eigvals(d.closed_loop_ppc_dc.A)
    expected = np.concatenate([d.control_poles, d.kalman.observer_poles, [0.0]])
    # Separation principle: eig = eig(Ad - Bd Kc) ∪ eig((I - Kobs C) A) ∪ {0} (reference generator).
    for p in expected:
        assert np.min(np.abs(poles - p)) < 1e-6


def test_tracking_has_unit_dc_gain_and_dc_cancels_constant_disturbances():
    d = design_servo(X_AXIS, ServoDesignSettings())
    for loop in (d.closed_loop_ppc, d.closed_loop_ppc_dc):
        assert control.dcgain(loop[0, 0]) == pytest.approx(1.0, abs=1e-9)
    assert control.dcgain(d.closed_loop_ppc_dc[0, 1]) == pytest.approx(0.0, abs=1e-9)
    # PPC: at rest u = d and u = -Kc1 x, so x/d = -1/Kc1 (mm/V).
    assert control.dcgain(d.closed_loop_ppc[0, 1]) == pytest.approx(-1.0 / d.feedback_gain[0, 0], rel=1e-9)


def test_zpetc_cascade_has_zero_phase_and_near_unity_gain():
    d = design_servo(X_AXIS, ServoDesignSettings())
    f = np.array([0.5, 5.0, 20.0, 50.0, 100.0])
    g = d.tracking_response(f, with_zpetc=True)
    np.testing.assert_allclose(np.angle(g), 0.0, atol=1e-9)
    # |G11 Gzpetc| = |e^{jθ} - z1|² / (1 - z1)² in closed form.
    z1 = d.zpetc.uncancelled_zeros[0].real
    theta = 2 * np.pi * f * TS
    np.testing.assert_allclose(np.abs(g), (1 + z1**2 - 2 * z1 * np.cos(theta)) / (1 - z1) ** 2, rtol=1e-9)
    assert abs(g[0]) == pytest.approx(1.0, abs=1e-5)
    assert abs(g[2]) > 0.96


def test_zero_split_rule():
    assert zero_damping_ratio(0.8865) == pytest.approx(1.0)
    assert zero_damping_ratio(-0.9986) < 1e-3
    # 0.5 ± 0.2j: ζ = 0.619 / |ln z| = 0.85 (kept in B+); 0.5 ± 0.5j: ζ = 0.347 / 0.859 = 0.40 (B-).
    plus, minus = split_zeros(np.array([-0.9986, 0.8865, 1.2, 0.5 + 0.2j, 0.5 + 0.5j]), 0.5)
    assert list(plus) == [0.8865, 0.5 + 0.2j]
    assert list(minus) == [-0.9986, 1.2, 0.5 + 0.5j]


def test_zpetc_of_a_known_transfer_function():
    # G11 = 0.2 (z + 0.9)(z - 0.5) / (z (z - 0.3)(z - 0.4)); ζ(-0.9) ≈ 0.03 < 0.5, so B- = 0.2 (z + 0.9).
    # Gzpetc = A(z) (1 + 0.9 z) / (z · 0.2 · 1.9² · (z - 0.5))
    #        = (z - 0.3)(z - 0.4)(1 + 0.9 z) / (0.722 (z - 0.5)).
    from axis_servo.closed_loop import ZeroPoleGain

    g = ZeroPoleGain(zeros=np.array([-0.9, 0.5]), poles=np.array([0.0, 0.3, 0.4]), gain=0.2)
    zp = design_zpetc(g)
    expected = np.polymul(np.polymul([1, -0.3], [1, -0.4]), [0.9, 1.0]) / (0.2 * 1.9**2)
    np.testing.assert_allclose(zp.numerator, expected, rtol=1e-12)
    np.testing.assert_allclose(zp.denominator, [1.0, -0.5], rtol=1e-12)
    assert zp.preview_steps == 2


def test_minimal_realisation_cancels_only_coincident_pairs():
    m = augmented_axis_model(X_AXIS, TS)
    d = design_servo(X_AXIS, ServoDesignSettings())
    loop = closed_loop_system(
        m, d.kalman_gain, d.feedback_gain, X_AXIS.transmission_mm_per_rad, disturbance_cancellation=True
    )
    full = zero_pole_gain(loop[0, 0])
    minimal = minimal_tracking_transfer_function(full)
    assert len(full.poles) == 6 and len(full.zeros) == 5
    assert len(minimal.poles) == 3 and len(minimal.zeros) == 2
