"""Steady-state Kalman filter of Eqs. 3-5 (current / filter form).

The gain is the fixed point of the covariance iteration of Eq. 4::

    P(k|k-1) = A P(k-1|k-1) Aᵀ + W Rw Wᵀ
    Kobs(k)  = P(k|k-1) Cᵀ [Rv + C P(k|k-1) Cᵀ]⁻¹
    P(k|k)   = [I - Kobs(k) C] P(k|k-1)

started from a large P(0|0) = a²·I. This is the *filter-form* gain: the estimate at tick k uses the
measurement of tick k (Eq. 3). Library routines such as ``control.dlqe`` or a DARE solution give the
predictor-form gain, which is a different matrix (A times this one); the tests check Eq. 5 directly.
"""

from __future__ import annotations

import cmath
import math
from dataclasses import dataclass

import numpy as np

from .axis_model import AugmentedAxisModel


class KalmanConvergenceError(RuntimeError):
    """The Eq. 4 iteration did not settle within the allowed number of steps."""


@dataclass(frozen=True)
class KalmanDesign:
    """Result of the Eq. 4 iteration.

    Attributes
    ----------
    kalman_gain
        Kobs (3×2), filter form.
    iterations
        Steps the iteration took to converge.
    observer_poles
        eig[(I - Kobs C) A], the estimator's closed-loop poles.
    """

    kalman_gain: np.ndarray
    iterations: int
    observer_poles: np.ndarray


def steady_state_kalman_gain(
    model: AugmentedAxisModel,
    process_noise_covariance: np.ndarray,
    measurement_noise_covariance: np.ndarray,
    *,
    initial_covariance_scale: float = 1.0e6,
    relative_tolerance: float = 1.0e-12,
    max_iterations: int = 100_000,
) -> KalmanDesign:
    """Iterate Eq. 4 until Kobs stops changing.

    Parameters
    ----------
    model
        The augmented axis model (A, C, W of Eq. 2).
    process_noise_covariance
        Rw = diag(Rũ, Rwd) (V², V²).
    measurement_noise_covariance
        Rv = diag(Rx̃, Rw̃) (mm², (rad/s)²).
    initial_covariance_scale
        a² in P(0|0) = a²·I.
    relative_tolerance
        Converged when max|ΔKobs| ≤ tolerance·max|Kobs|.
    max_iterations
        Raises :class:`KalmanConvergenceError` beyond this.
    """
    A, C, W = model.A, model.C, model.W
    Rw = np.atleast_2d(np.asarray(process_noise_covariance, dtype=float))
    Rv = np.atleast_2d(np.asarray(measurement_noise_covariance, dtype=float))
    n = A.shape[0]
    identity = np.eye(n)
    Q = W @ Rw @ W.T
    P = initial_covariance_scale * identity
    gain = np.zeros((n, C.shape[0]))
    for k in range(1, max_iterations + 1):
        prior = A @ P @ A.T + Q
        new_gain = prior @ C.T @ np.linalg.inv(Rv + C @ prior @ C.T)
        # Joseph form keeps P symmetric positive definite over many iterations.
        IKC = identity - new_gain @ C
        P = IKC @ prior @ IKC.T + new_gain @ Rv @ new_gain.T
        change = np.max(np.abs(new_gain - gain))
        gain = new_gain
        if change <= relative_tolerance * np.max(np.abs(gain)):
            poles = np.linalg.eigvals((identity - gain @ C) @ A)
            return KalmanDesign(
                kalman_gain=gain,
                iterations=k,
                observer_poles=sort_poles(poles),
            )
    raise KalmanConvergenceError(f"Eq. 4 iteration did not converge in {max_iterations} steps")


def sort_poles(poles: np.ndarray) -> np.ndarray:
    """Order poles as the paper prints them: real first, then by modulus, positive imaginary first."""
    return np.array(
        sorted(np.asarray(poles, dtype=complex), key=lambda p: (abs(p.imag) > 1e-12, abs(p), -p.imag))
    )


def pole_natural_frequency_damping(pole: complex, sample_period_s: float) -> tuple[float, float]:
    """Equivalent continuous natural frequency (Hz) and damping ratio of a discrete pole.

    Uses s = ln(z)/Ts. A real positive pole maps to damping 1.
    """
    s = cmath.log(complex(pole)) / sample_period_s
    wn = abs(s)
    if wn == 0.0:
        return 0.0, 1.0
    return wn / (2.0 * math.pi), -s.real / wn
