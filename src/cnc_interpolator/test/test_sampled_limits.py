"""The reference as the servos receive it, sampled every Ts, respects the tangential limits of Section 5.

The arc length is recovered from the sampled XY positions alone, from the path geometry (the circle's
polar angle; the distance along the diamond's side), not from the interpolator's own ``path_length_mm``.
Its finite differences are then the sampled feed, acceleration and jerk.

Why the finite differences may be held to the limits themselves: the n-th forward difference of a
C^(n-1) function with a piecewise-continuous n-th derivative is the integral of that derivative against
the B-spline of degree n-1 on the stencil, a non-negative kernel of integral Ts^n (the Peano kernel of
the difference). So Δs/Ts, Δ²s/Ts² and Δ³s/Ts³ are weighted means of v, a and j over 1, 2 and 3 periods
and cannot exceed the maxima of |v|, |a|, |j|: a jerk-limited profile (s of class C², jerk piecewise
constant, rest to rest at every corner) passes with no allowance for the sampling. The only slack is
round-off: positions of at most ~200 mm carry ~4e-14 mm of error, and the third difference (weights
1, 3, 3, 1) divided by Ts³ = 1e-9 s³ turns that into ~4e-4 mm/s³, 1e-8 of J; the slack allowed is 1e-6.
Conversely, inside each jerk phase (A/J = 40 ms, longer than the 3-tick stencil) the difference equals
the jerk exactly, so the sampled maxima must reach the limits: a test that the limits are hit, not just
respected, which a wrong arc length or time scale would fail.

A chord |r(k+1) - r(k)| would not do: across a diamond corner it cuts the vertex, an error of ~1e-6 mm
that the third difference turns into ~1e3 mm/s³ (2.4 % of J, measured).
"""

import math

import numpy as np
import pytest

from cnc_interpolator.interpolator import Interpolator
from cnc_interpolator.toolpath import paper_circle, paper_diamond

from .conftest import SETTINGS, TS, A, F, J

SLACK = 1e-6  # relative, for round-off only (module docstring)


def _circle_arc_length(xy: np.ndarray) -> np.ndarray:
    # The paper's circle: radius 35 mm about the origin, from the bottom, counter-clockwise.
    theta = np.unwrap(np.arctan2(xy[:, 1], xy[:, 0]))
    return 35.0 * (theta - theta[0])


def _diamond_arc_length(xy: np.ndarray) -> np.ndarray:
    # The paper's diamond: side 49.497 mm (Section 5), vertices at the bottom, right, top and left, from
    # the bottom counter-clockwise. Each sample lies on its nearest side; s = the sides before it + the
    # distance along it.
    side = 49.497
    h = side / math.sqrt(2.0)
    vertices = np.array([(0.0, -h), (h, 0.0), (0.0, h), (-h, 0.0), (0.0, -h)])
    s = np.empty(len(xy))
    for k, p in enumerate(xy):
        best = None
        for i in range(4):
            a, b = vertices[i], vertices[i + 1]
            t = float(np.dot(p - a, b - a)) / float(np.dot(b - a, b - a))
            t = min(max(t, 0.0), 1.0)
            dist = float(np.hypot(*(p - (a + t * (b - a)))))
            if best is None or dist < best[0]:
                best = (dist, i * side + t * side)
        assert best[0] < 1e-9  # on the path
        s[k] = best[1]
    return s


@pytest.mark.parametrize(
    ("path", "arc_length"), [(paper_circle, _circle_arc_length), (paper_diamond, _diamond_arc_length)]
)
def test_sampled_tangential_feed_acceleration_and_jerk_within_the_limits(path, arc_length):
    ip = Interpolator(path(), None, SETTINGS)
    s = arc_length(ip.position_mm)
    assert s[-1] == pytest.approx(ip.toolpath.length, abs=1e-9)
    v = np.diff(s) / TS
    a = np.diff(s, 2) / TS**2
    j = np.diff(s, 3) / TS**3
    # Never backwards, never above the limits.
    assert v.min() >= -SLACK * F
    assert v.max() <= F * (1 + SLACK)
    assert np.abs(a).max() <= A * (1 + SLACK)
    assert np.abs(j).max() <= J * (1 + SLACK)
    # And the limits are reached (both paths cruise at F: a ramp covers 21.25 mm of a 49.5 mm side).
    assert v.max() == pytest.approx(F, rel=SLACK)
    assert np.abs(a).max() == pytest.approx(A, rel=SLACK)
    assert j.max() == pytest.approx(J, rel=SLACK)
    assert j.min() == pytest.approx(-J, rel=SLACK)
