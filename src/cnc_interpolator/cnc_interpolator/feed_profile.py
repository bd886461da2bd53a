"""Jerk-limited feed profile along the path arc length (Part I of Erkorkmaz & Altintas, 2001).

The tangential motion ``s(t)`` along a path of length ``L`` (mm) is planned rest-to-rest with the
classic seven-phase profile: the tangential acceleration is trapezoidal, so the jerk is piecewise
constant and takes the values ``+J, 0, -J, 0, -J, 0, +J``:

====  ===========================  =========
phase  what happens                 jerk
====  ===========================  =========
1      acceleration ramps up        ``+J``
2      constant acceleration        ``0``
3      acceleration ramps down      ``-J``
4      constant feed (cruise)       ``0``
5      deceleration ramps up        ``-J``
6      constant deceleration        ``0``
7      deceleration ramps down      ``+J``
====  ===========================  =========

The limits are the feed ``F`` (mm/s), the tangential acceleration ``A`` (mm/s^2) and the jerk ``J``
(mm/s^3); Section 5 of the paper uses 170 mm/s, 2000 mm/s^2 and 50 000 mm/s^3. When ``L`` is too short
to reach ``F`` (no cruise phase) and possibly also too short to reach ``A`` (no constant-acceleration
phases) the reduced time-optimal profile is used. Its peak feed is found in closed form:

* peak feed ``V`` with ``A`` reached (``V >= A^2/J``): the distance to accelerate to ``V`` and stop again
  is ``V (V/A + A/J)``, so ``V`` solves the quadratic ``V^2/A + V A/J - L = 0``;
* peak feed ``V`` with ``A`` not reached (``V < A^2/J``): the peak acceleration is ``sqrt(V J)``, the
  distance is ``2 V sqrt(V/J)``, so ``V = (L^2 J / 4)^(1/3)``.

The profile is symmetric in time: the second half is the first half mirrored, which makes
``s(T) = L`` hold exactly.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["FeedProfile"]


class FeedProfile:
    """Rest-to-rest, jerk-limited (seven-phase) feed profile over a path length.

    Parameters
    ----------
    length_mm
        Distance to travel along the path, ``L`` (mm), ``>= 0``.
    feed_mm_s
        Feed limit ``F`` (mm/s), ``> 0``.
    acceleration_mm_s2
        Tangential acceleration limit ``A`` (mm/s^2), ``> 0``.
    jerk_mm_s3
        Tangential jerk limit ``J`` (mm/s^3), ``> 0``.

    Attributes
    ----------
    peak_feed_mm_s : float
        Highest feed reached, ``<= F`` (smaller when ``L`` is too short to reach ``F``).
    peak_acceleration_mm_s2 : float
        Highest tangential acceleration reached, ``<= A``.
    phase_durations_s : tuple of float
        Durations ``T1 .. T7`` of the seven phases (s); ``T1 = T3 = T5 = T7`` (jerk phases),
        ``T2 = T6`` (constant acceleration), ``T4`` (cruise).
    phase_times_s : numpy.ndarray
        The eight phase boundaries ``0 = t0 <= t1 <= ... <= t7 = T`` (s).
    duration_s : float
        Total duration ``T`` (s).

    Raises
    ------
    ValueError
        If ``length_mm`` is negative or a limit is not positive and finite.
    """

    def __init__(
        self, length_mm: float, feed_mm_s: float, acceleration_mm_s2: float, jerk_mm_s3: float
    ) -> None:
        if not (math.isfinite(length_mm) and length_mm >= 0.0):
            raise ValueError(f"length_mm must be finite and >= 0, got {length_mm}")
        for name, value in (
            ("feed_mm_s", feed_mm_s),
            ("acceleration_mm_s2", acceleration_mm_s2),
            ("jerk_mm_s3", jerk_mm_s3),
        ):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {value}")
        self.length_mm = float(length_mm)
        self.feed_mm_s = float(feed_mm_s)
        self.acceleration_mm_s2 = float(acceleration_mm_s2)
        self.jerk_mm_s3 = float(jerk_mm_s3)

        L, F, A, J = self.length_mm, self.feed_mm_s, self.acceleration_mm_s2, self.jerk_mm_s3
        V = min(F, self._peak_feed_for_length(L, A, J))
        if V >= A * A / J:
            tj = A / J
            ta = V / A - A / J
            a_peak = A
        else:
            tj = math.sqrt(V / J)
            ta = 0.0
            a_peak = J * tj
        # accelerating (and decelerating) covers V * (2 tj + ta); the rest is cruise at V.
        t_ramp = 2.0 * tj + ta
        tv = max(0.0, (L - V * t_ramp) / V) if V > 0.0 else 0.0
        self.peak_feed_mm_s = V
        self.peak_acceleration_mm_s2 = a_peak
        self.phase_durations_s = (tj, ta, tj, tv, tj, ta, tj)
        self.phase_times_s = np.concatenate(([0.0], np.cumsum(self.phase_durations_s)))
        self.duration_s = 2.0 * t_ramp + tv
        self.phase_times_s[-1] = self.duration_s
        self._half_s = 0.5 * self.duration_s
        # States at the start of phases 1..3 and of the cruise (exact integration of constant jerk).
        jerks = (J, 0.0, -J)
        states = [(0.0, 0.0, 0.0)]
        for dur, jk in zip(self.phase_durations_s[:3], jerks, strict=True):
            s, v, a = states[-1]
            states.append(
                (
                    s + v * dur + a * dur**2 / 2.0 + jk * dur**3 / 6.0,
                    v + a * dur + jk * dur**2 / 2.0,
                    a + jk * dur,
                )
            )
        self._half_starts = np.array(self.phase_times_s[:4])
        self._half_states = np.array(states)  # rows: phases 1, 2, 3, cruise; columns s, v, a
        self._half_jerks = np.array([J, 0.0, -J, 0.0])

    @staticmethod
    def _peak_feed_for_length(L: float, A: float, J: float) -> float:
        """Peak feed (mm/s) of the time-optimal rest-to-rest profile over ``L`` with no feed limit."""
        if L <= 0.0:
            return 0.0
        if L >= 2.0 * A**3 / J**2:  # long enough to reach A: root of V^2/A + V A/J - L = 0
            b = A / J
            return 2.0 * L / (b + math.sqrt(b * b + 4.0 * L / A))
        return (L * L * J / 4.0) ** (1.0 / 3.0)  # A not reached: 2 V sqrt(V/J) = L

    def _first_half(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        idx = np.searchsorted(self._half_starts, tau, side="right") - 1
        idx = np.clip(idx, 0, 3)
        dt = tau - self._half_starts[idx]
        s0, v0, a0 = self._half_states[idx, 0], self._half_states[idx, 1], self._half_states[idx, 2]
        jk = self._half_jerks[idx]
        s = s0 + v0 * dt + a0 * dt**2 / 2.0 + jk * dt**3 / 6.0
        v = v0 + a0 * dt + jk * dt**2 / 2.0
        a = a0 + jk * dt
        return s, v, a, jk

    def evaluate(self, t_s):
        """Tangential state at time(s) ``t_s`` (s) from the start of the profile.

        Parameters
        ----------
        t_s
            Time or array of times (s). Before 0 the state is at rest at ``s = 0``; after
            :attr:`duration_s` it is at rest at ``s = L``.

        Returns
        -------
        s, v, a, j
            Arc length (mm), feed ``ds/dt`` (mm/s), tangential acceleration (mm/s^2) and jerk
            (mm/s^3), each shaped like ``t_s`` (floats for a scalar ``t_s``).
        """
        t = np.asarray(t_s, dtype=float)
        scalar = t.ndim == 0
        t = np.atleast_1d(t)
        T = self.duration_s
        s = np.zeros_like(t)
        v = np.zeros_like(t)
        a = np.zeros_like(t)
        j = np.zeros_like(t)
        if T > 0.0:
            first = (t >= 0.0) & (t <= self._half_s)
            second = (t > self._half_s) & (t < T)
            if np.any(first):
                s[first], v[first], a[first], j[first] = self._first_half(t[first])
            if np.any(second):
                # Mirror: s(t) = L - s1(T - t), v(t) = v1(T - t), a(t) = -a1(T - t), j(t) = j1(T - t).
                s1, v1, a1, j1 = self._first_half(T - t[second])
                s[second], v[second], a[second], j[second] = self.length_mm - s1, v1, -a1, j1
        s[t >= T] = self.length_mm
        if scalar:
            return float(s[0]), float(v[0]), float(a[0]), float(j[0])
        return s, v, a, j

    def __repr__(self) -> str:
        return (
            f"FeedProfile(length_mm={self.length_mm!r}, feed_mm_s={self.feed_mm_s!r}, "
            f"acceleration_mm_s2={self.acceleration_mm_s2!r}, jerk_mm_s3={self.jerk_mm_s3!r})"
        )
