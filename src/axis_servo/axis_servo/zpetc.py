"""Zero phase error tracking controller (Tomizuka 1987) of Eqs. 28-31.

G11 = B(z)/A(z) = B+(z) B-(z) / A(z). The ZPETC

    Gzpetc(z) = A(z) B-(z⁻¹) / ([B-(1)]² B+(z))                                   (Eq. 29)

makes G11·Gzpetc zero-phase with unit gain at DC. It is noncausal: its numerator is ``preview_steps``
degrees higher than its denominator, so it needs that many future reference samples. Implemented
causally as z^-d·Gzpetc(z) with d = preview_steps, the filtered reference lags the interpolator by d
samples on every axis alike.

Splitting the zeros (documented rule): a zero of the minimal G11 goes to B- (uncancellable) when it lies
on or outside the unit circle, or when its equivalent continuous damping ζ = -ln|z| / |ln z| is below
``damping_threshold`` (poorly damped: for the paper's axes the zero near z = -1 has ζ ≈ 5e-4).
All other zeros, which are stable and well damped, go to B+ and are cancelled.
"""

from __future__ import annotations

import cmath
from dataclasses import dataclass

import numpy as np

from .closed_loop import ZeroPoleGain


@dataclass(frozen=True)
class ZpetcDesign:
    """A ZPETC prefilter for one axis.

    Attributes
    ----------
    gain
        Leading coefficient of the numerator over that of the denominator (1.8205 for the paper's x).
    numerator, denominator
        Polynomial coefficients in z, highest power first, of the noncausal Gzpetc(z); the denominator is
        monic.
    preview_steps
        deg(numerator) - deg(denominator): future samples needed (and delay of the causal form).
    cancelled_zeros, uncancelled_zeros
        The zeros of G11 in B+ and in B-.
    """

    gain: float
    numerator: np.ndarray
    denominator: np.ndarray
    preview_steps: int
    cancelled_zeros: np.ndarray
    uncancelled_zeros: np.ndarray

    def causal_coefficients(self) -> tuple[np.ndarray, np.ndarray]:
        """(b, a) of z^-d·Gzpetc(z) in powers of z⁻¹, for a direct-form difference equation.

        y(k) = Σ b[i] x(k-i) - Σ_{i≥1} a[i] y(k-i); x is the interpolator's reference, y lags it by d.
        """
        b = np.asarray(self.numerator, dtype=float)
        a = np.concatenate([np.asarray(self.denominator, dtype=float), np.zeros(self.preview_steps)])
        return b, a

    def frequency_response(self, frequencies_hz: np.ndarray, sample_period_s: float) -> np.ndarray:
        """Complex response of the noncausal Gzpetc on the unit circle."""
        z = np.exp(2j * np.pi * np.asarray(frequencies_hz) * sample_period_s)
        return np.polyval(self.numerator, z) / np.polyval(self.denominator, z)


def zero_damping_ratio(zero: complex) -> float:
    """Equivalent continuous damping of a discrete zero, -ln|z|/|ln z| (1 for positive real zeros)."""
    s = cmath.log(complex(zero))
    return 1.0 if abs(s) == 0.0 else -s.real / abs(s)


def split_zeros(zeros: np.ndarray, damping_threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """(B+ zeros, B- zeros) by the rule in the module docstring."""
    plus, minus = [], []
    for z in np.asarray(zeros, dtype=complex):
        if abs(z) >= 1.0 or zero_damping_ratio(z) < damping_threshold:
            minus.append(z)
        else:
            plus.append(z)
    return np.array(plus, dtype=complex), np.array(minus, dtype=complex)


def design_zpetc(g11_minimal: ZeroPoleGain, damping_threshold: float = 0.5) -> ZpetcDesign:
    """Eqs. 29-30 for a minimal G11 = k·Π(z - zi)/Π(z - pi).

    A(z) = Π(z - pi), B+(z) = Π over B+ zeros (monic), B-(z) = k·Π over B- zeros.
    B-(z⁻¹) = k·Π(z⁻¹ - zi) = k·Π(1 - zi z) / z^m, so Gzpetc = A(z)·k·Π(1 - zi z) / (z^m [B-(1)]² B+(z)).
    The z^m in the denominator cancels against poles at z = 0 in A(z) where there are any.
    """
    plus, minus = split_zeros(g11_minimal.zeros, damping_threshold)
    k = g11_minimal.gain
    A = np.real_if_close(np.poly(g11_minimal.poles)).real if len(g11_minimal.poles) else np.array([1.0])
    b_plus = np.real_if_close(np.poly(plus)).real if len(plus) else np.array([1.0])
    b_minus_at_1 = k * np.prod(1.0 - minus).real if len(minus) else k
    reflected = np.array([1.0])
    for zi in minus:
        reflected = np.polymul(reflected, np.array([-zi, 1.0]))  # (1 - zi z) in descending powers
    reflected = np.real_if_close(reflected).real
    numerator = k * np.polymul(A, reflected) / b_minus_at_1**2
    # Divide out z^m: take roots at the origin from the numerator first, else put them in the denominator.
    m = len(minus)
    denominator = b_plus.copy()
    while m and abs(numerator[-1]) < 1e-12 * np.max(np.abs(numerator)):
        numerator = numerator[:-1]
        m -= 1
    if m:
        denominator = np.polymul(denominator, np.concatenate([[1.0], np.zeros(m)]))
    lead = denominator[0]
    numerator, denominator = numerator / lead, denominator / lead
    preview = (len(numerator) - 1) - (len(denominator) - 1)
    return ZpetcDesign(
        gain=float(numerator[0]),
        numerator=numerator,
        denominator=denominator,
        preview_steps=max(preview, 0),
        cancelled_zeros=plus,
        uncancelled_zeros=minus,
    )
