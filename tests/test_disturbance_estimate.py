"""The Kalman filter's disturbance estimate d^ converges to the true disturbance (Eqs. 2-5).

d^ is in volts at the amplifier input; the disturbance torque it stands for is d^·Ka·Kt (N·m), and the
plant's true disturbance is its friction (Eq. 32, static + Coulomb; the viscous B w is in the model) plus
any load. Two checks:

1. On the noise-free model plant of Eq. 2 a step of the disturbance is followed by d^ exactly as the
   estimation error dynamics of the paper's printed matrices say: with x^(k) = (I - K C)(A x^(k-1) +
   B u(k-1)) + K y(k) (Eq. 3, filter form) the error obeys e(k) = M e(k-1), M = (I - K C) A, so after a
   step d0 the estimate is d^(k0 + n) = d0 (1 - [M^n]33), which settles with the slowest observer pole
   (|z| = 0.753 on x: a time constant of 3.5 ms, 1e-4 of the step left after 35 ms).
2. In the emulated machine (PPC+DC, the diamond), the estimate agrees with the plant's true disturbance
   at rest before the motion and along each side at constant feed, within what the sensors' noise and
   the encoder's quantisation allow; that allowance is computed from the paper's printed Kalman gain and
   the noise variances (Lyapunov equation), not from the emulation's output.
"""

import numpy as np
import pytest
import scipy.linalg

from axis_servo.controller import AxisController, DacSettings
from cnc_bringup.engine import Engine
from cnc_core.config import load_config
from cnc_core.strategy import ControlStrategy

import paper

AXES = ("x", "y")
TS = 0.001  # s, the paper's servo period
ENCODER_COUNT_MM = 10.0 / 4096  # 2.441 µm: 10 mm pitch over 4096 counts
TACH_VARIANCE = 0.05  # (rad/s)², Rw~ of Eq. 4 and the emulated tachometer's noise
DAC_STEP_V = 20.0 / 2**16  # 16 bits over ±10 V
SEEDS = range(3)


def _paper_error_dynamics(axis):
    """M = (I - K C) A and the white-noise covariance Q driving e(k) = M e(k-1) + w(k), from Eqs. 2 and 5.

    w = (I - K C) B nu - K v: the DAC's rounding nu (variance q²/12) enters as an input noise, the
    encoder's quantisation (taken as uniform white noise of variance q²/12) and the tachometer's noise
    as measurement noise v.
    """
    A = np.array(paper.A[axis], dtype=float)
    B = np.array(paper.B[axis], dtype=float).reshape(3, 1)
    C = np.array(paper.C, dtype=float)
    K = np.array(paper.KALMAN_GAIN[axis], dtype=float)
    IKC = np.eye(3) - K @ C
    R = np.diag([ENCODER_COUNT_MM**2 / 12, TACH_VARIANCE])
    Q = K @ R @ K.T + (IKC @ B) @ (IKC @ B).T * DAC_STEP_V**2 / 12
    return IKC @ A, Q


def _volts_to_torque(config, axis):
    ax = config.axis(axis)
    return ax["amplifier_gain_a_per_v"] * ax["torque_constant_nm_per_a"]


# --- 1. A step on the model plant ---------------------------------------------------------------------


@pytest.mark.parametrize("axis", AXES)
def test_estimate_follows_a_disturbance_step_as_the_printed_observer_predicts(axis):
    config = load_config()
    engine = Engine(config, "circle", "ppc+dc")
    design = engine.designs[axis]
    # An ideal DAC (no rounding, no saturation): the loop is then exactly the linear model of Eq. 2.
    ctl = AxisController(design, ControlStrategy.from_name("ppc+dc"), None, DacSettings(bits=52, range_v=1e6))
    ctl.reset(0.0)
    Ad, Bd = design.model.Ad, design.model.Bd.ravel()
    d0, k0, n = 0.7, 20, 200  # V (about Coulomb friction over Ka Kt), step tick, ticks
    x = np.zeros(2)
    d_hat = []
    for k in range(n):
        out = ctl.update(0.0, float(x[0]), float(x[1]))
        d_hat.append(out.estimated_disturbance_v)
        x = Ad @ x + Bd * (out.command_v - (d0 if k >= k0 else 0.0))
    d_hat = np.array(d_hat)

    M, _ = _paper_error_dynamics(axis)
    expected = np.zeros(n)
    Mn = np.eye(3)
    for k in range(k0, n):
        expected[k] = d0 * (1.0 - Mn[2, 2])
        Mn = M @ Mn
    # The paper prints A to six decimals and K to six: the closed form carries their rounding (relative
    # 1e-5 in K), which moves the transient by well under 0.1 % of the step.
    np.testing.assert_allclose(d_hat, expected, rtol=0, atol=1e-3 * d0)
    assert np.all(d_hat[:k0] == 0.0)
    # Settled: the slowest observer pole |z| = 0.753 (x) / 0.762 (y) leaves 0.76^60 ≈ 7e-8 of it.
    rho = max(abs(np.linalg.eigvals(M)))
    assert rho < 0.77
    assert np.abs(d_hat[k0 + 60 :] - d0).max() < 1e-5 * d0


# --- 2. The emulated machine ----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def diamond_runs():
    config = load_config()
    return config, [Engine(config, "diamond", "ppc+dc", seed=s).run() for s in SEEDS]


def _cruise_windows(reference_mm, axis_index):
    """Tick ranges where the axis' reference moves at a constant non-zero velocity (the diamond's sides)."""
    r = reference_mm[:, axis_index]
    step = np.diff(r)  # mm per tick over [k, k+1)
    constant = np.zeros(len(r), dtype=bool)
    constant[1:-1] = (np.abs(np.diff(step)) < 1e-9) & (np.abs(step[1:]) > 0.05)
    ticks = np.flatnonzero(constant)
    return [w for w in np.split(ticks, np.flatnonzero(np.diff(ticks) > 1) + 1) if len(w) > 100]


def _eq32_coulomb_side(config, axis, velocity_rad_s):
    """Eq. 32 without its viscous term (which the model of Eq. 2 carries), from Section 4's parameters."""
    f = config.axis(axis)["friction"]
    w = velocity_rad_s
    if w > 0:
        return f["static_positive_nm"] * np.exp(-w / f["stribeck_velocity_positive_rad_s"]) + f[
            "coulomb_positive_nm"
        ] * (1 - np.exp(-w / f["coulomb_velocity_positive_rad_s"]))
    return f["static_negative_nm"] * np.exp(-w / f["stribeck_velocity_negative_rad_s"]) + f[
        "coulomb_negative_nm"
    ] * (1 - np.exp(-w / f["coulomb_velocity_negative_rad_s"]))


@pytest.mark.parametrize("axis", AXES)
def test_estimate_converges_to_the_true_disturbance_at_constant_feed(diamond_runs, axis):
    config, runs = diamond_runs
    i = AXES.index(axis)
    kakt = _volts_to_torque(config, axis)
    M, Q = _paper_error_dynamics(axis)
    # Steady-state covariance of the estimation error (Lyapunov: S = M S M' + Q), and its long-run
    # variance (the spectrum at zero frequency, (I - M)^-1 Q (I - M)^-T), which sets the spread of a mean
    # over N correlated samples: sd(mean) = sqrt(long_run / N).
    S = scipy.linalg.solve_discrete_lyapunov(M, Q)
    sigma_nm = np.sqrt(S[2, 2]) * kakt  # 0.26 N·m (x), 0.31 N·m (y): mostly the tachometer's noise
    I_M = np.linalg.inv(np.eye(3) - M)
    long_run_nm = np.sqrt((I_M @ Q @ I_M.T)[2, 2]) * kakt
    rg = config.axis(axis)["screw_pitch_mm"] / (2 * np.pi)
    errors = []
    for run in runs:
        rec = run.record
        windows = _cruise_windows(rec.reference_mm, i)
        assert len(windows) == 4  # one per side of the diamond
        for w in windows:
            true = rec.disturbance_torque_nm[w, i]
            # The true disturbance there is the Coulomb friction of Eq. 32 at the feed's axis velocity
            # (F/√2 = 120 mm/s, 75.5 rad/s): the exponentials are below 1e-6 of it.
            velocity = np.diff(rec.reference_mm[:, i])[w[0]] / TS / rg
            assert np.abs(true - _eq32_coulomb_side(config, axis, velocity)).max() < 1e-3
            error = rec.estimate[w, i, 2] * kakt - true
            # No bias on any side: the window's mean within 5 sd of what the noise leaves (5, not 4: the
            # encoder's error is modelled as white, which it is not at constant feed, see below).
            assert abs(error.mean()) < 5 * long_run_nm / np.sqrt(len(w)), (run.seed, w[0])
            errors.append(error)
    errors = np.concatenate(errors)
    # Nor over all sides and seeds: 4 sd of a mean over ~2000 samples is 0.02 N·m, 1 % of the friction.
    assert abs(errors.mean()) < 4 * long_run_nm / np.sqrt(len(errors))
    rms = np.sqrt(np.mean(errors**2))
    # The tick-by-tick scatter is the one the noise predicts (about 2000 samples, a few hundred
    # independent ones: the sample RMS is good to a few %). The encoder's error is not white at constant
    # feed (it advances 0.15 count per tick), a 15 % share of the variance modelled as white: ±20 %.
    assert 0.8 * sigma_nm < rms < 1.2 * sigma_nm, (rms, sigma_nm)


@pytest.mark.parametrize("axis", AXES)
def test_estimate_matches_the_true_disturbance_at_rest_before_the_motion(diamond_runs, axis):
    # At rest the axis is held by static friction, which balances whatever the servo applies: the true
    # disturbance over [k, k+1) is then Ka Kt u(k), and by Eq. 6 u - d^ = Kc1 (xr - x^) - Kc2 w^. So over
    # a window mean(Ka Kt d^(k) - T(k+1)) = -Ka Kt mean(Kc1 (xr - x^) - Kc2 w^), where the velocity term
    # averages out at rest and x^ estimates the true position x. The encoder reads floor(x), within one
    # count below x, and with DC that reading is within one count of the reference (test_table2_emulation),
    # so |xr - x| < 2 counts and the mean is bounded by Ka Kt Kc1 · 2 · 2.441 µm: 0.73 N·m (x), 0.94 N·m
    # (y). The window: the last 300 ms before the motion; the DC takes up the initial 12 µm in ~20 ms.
    config, runs = diamond_runs
    i = AXES.index(axis)
    kakt = _volts_to_torque(config, axis)
    bound = kakt * paper.FEEDBACK_GAIN[axis][0] * 2 * ENCODER_COUNT_MM
    for run in runs:
        rec = run.record
        start = run.motion_start_tick
        k = np.arange(start - 300, start - 1)
        estimate = rec.estimate[k, i, 2] * kakt
        true = rec.disturbance_torque_nm[k + 1, i]  # the record holds the period that ended at the tick
        assert abs(np.mean(estimate - true)) < bound, run.seed
        # Not a vacuous comparison: the friction that holds the axis moves with what the loop applies
        # (driven by the tachometer's noise through d^), by more than the bound from tick to tick.
        assert np.std(true) > bound, run.seed
