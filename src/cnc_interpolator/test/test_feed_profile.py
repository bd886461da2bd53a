"""Jerk-limited feed profile: compared with ruckig (an independent time-optimal planner) and closed form."""

import math

import numpy as np
import pytest
import ruckig

from cnc_interpolator.feed_profile import FeedProfile

PAPER = (170.0, 2000.0, 50000.0)  # F (mm/s), A (mm/s^2), J (mm/s^3), Section 5
# 2 A^3 / J^2 = 6.4 mm: shorter moves cannot reach A; F (A/J + F/A) = 21.25 mm: shorter ones cannot reach F.
PAPER_LENGTHS = [1e-6, 1e-3, 0.05, 1.0, 3.0, 6.4, 6.5, 10.0, 21.0, 21.25, 21.5, 49.497, 219.9114857512855]
# F = 50 < A^2/J = 80: A is never reached, whatever the length.
LOW_FEED = (50.0, 2000.0, 50000.0)
LOW_FEED_LENGTHS = [0.01, 1.0, 5.0, 10.0, 100.0]
CASES = [(L, *PAPER) for L in PAPER_LENGTHS] + [(L, *LOW_FEED) for L in LOW_FEED_LENGTHS]


def ruckig_trajectory(L, F, A, J):
    otg = ruckig.Ruckig(1, 0.001)
    inp = ruckig.InputParameter(1)
    inp.current_position = [0.0]
    inp.current_velocity = [0.0]
    inp.current_acceleration = [0.0]
    inp.target_position = [L]
    inp.target_velocity = [0.0]
    inp.target_acceleration = [0.0]
    inp.max_velocity = [F]
    inp.max_acceleration = [A]
    inp.max_jerk = [J]
    traj = ruckig.Trajectory(1)
    result = otg.calculate(inp, traj)
    assert result in (ruckig.Result.Working, ruckig.Result.Finished)
    return traj


@pytest.mark.parametrize(("L", "F", "A", "J"), CASES)
def test_duration_matches_ruckig(L, F, A, J):
    traj = ruckig_trajectory(L, F, A, J)
    p = FeedProfile(L, F, A, J)
    assert abs(p.duration_s - traj.duration) < 1e-3  # one sample, as required
    assert p.duration_s == pytest.approx(traj.duration, rel=1e-9, abs=1e-12)  # in fact exact


@pytest.mark.parametrize(("L", "F", "A", "J"), CASES)
def test_position_and_feed_match_ruckig(L, F, A, J):
    traj = ruckig_trajectory(L, F, A, J)
    p = FeedProfile(L, F, A, J)
    t = np.linspace(0.0, p.duration_s, 101)
    s, v, _, _ = p.evaluate(t)
    ref = [traj.at_time(float(x)) for x in t]
    s_ref = np.array([r[0][0] for r in ref])
    v_ref = np.array([r[1][0] for r in ref])
    assert np.max(np.abs(s - s_ref)) < 1e-9 * max(L, 1.0)
    assert np.max(np.abs(v - v_ref)) < 1e-9 * F


@pytest.mark.parametrize(("L", "F", "A", "J"), CASES)
def test_limits_boundaries_and_continuity(L, F, A, J):
    p = FeedProfile(L, F, A, J)
    T = p.duration_s
    dt = T / 20000
    t = np.linspace(-0.01, T + 0.01, 20001 + 2 * round(0.01 / dt))
    s, v, a, j = p.evaluate(t)
    rel = 1e-9
    assert np.all(v <= F * (1 + rel)) and np.all(v >= -F * rel)
    assert np.all(np.abs(a) <= A * (1 + rel))
    assert np.all(np.abs(j) <= J * (1 + rel))
    assert np.all(np.diff(s) >= -1e-12 * max(L, 1.0))  # never moves backwards
    # Rest at both ends, s(T) = L exactly.
    assert p.evaluate(0.0) == (0.0, 0.0, 0.0, pytest.approx(J))
    s_end, v_end, a_end, _ = p.evaluate(T)
    assert s_end == pytest.approx(L, rel=1e-12, abs=1e-15)
    assert abs(v_end) < 1e-9 * F and abs(a_end) < 1e-9 * A
    assert p.evaluate(T + 1.0) == (L, 0.0, 0.0, 0.0)
    assert p.evaluate(-1.0) == (0.0, 0.0, 0.0, 0.0)
    # Continuity of s, v, a across every phase boundary (evaluate just before and just after).
    eps = 1e-10
    tb = np.clip(p.phase_times_s, 0.0, T)
    before = p.evaluate(tb - eps)
    after = p.evaluate(tb + eps)
    assert np.max(np.abs(before[0] - after[0])) < 2 * eps * F + 1e-12
    assert np.max(np.abs(before[1] - after[1])) < 2 * eps * A + 1e-12
    assert np.max(np.abs(before[2] - after[2])) < 2 * eps * J + 1e-9
    # Integrating the sampled feed gives the length (trapezoid rule, fine grid).
    tt = np.linspace(0.0, T, 200001)
    assert np.trapezoid(p.evaluate(tt)[1], tt) == pytest.approx(L, rel=1e-6)


def test_closed_form_phases_full_profile():
    # L = 100 mm at the paper limits: Tj = A/J = 0.04 s, Ta = F/A - A/J = 0.045 s,
    # Tv = L/F - (F/A + A/J) = 100/170 - 0.125 s.
    p = FeedProfile(100.0, *PAPER)
    tj, ta, tv = 0.04, 0.045, 100.0 / 170.0 - 0.125
    assert p.phase_durations_s == pytest.approx((tj, ta, tj, tv, tj, ta, tj), abs=1e-15)
    assert p.duration_s == pytest.approx(100.0 / 170.0 + 0.125, abs=1e-15)
    assert p.peak_feed_mm_s == 170.0
    assert p.peak_acceleration_mm_s2 == pytest.approx(2000.0)


def test_closed_form_reduced_profiles():
    F, A, J = PAPER
    # A reached, F not: V^2/A + V A/J = L.
    L = 10.0
    V = (-(A / J) + math.sqrt((A / J) ** 2 + 4 * L / A)) * A / 2
    p = FeedProfile(L, F, A, J)
    assert p.peak_feed_mm_s == pytest.approx(V, rel=1e-14)
    assert p.duration_s == pytest.approx(2 * (V / A + A / J), rel=1e-14)
    assert p.phase_durations_s[3] == pytest.approx(0.0, abs=1e-14)
    # Neither A nor F reached: L = 2 V sqrt(V/J), T = 4 sqrt(V/J) = 4 (L / (2 J))^(1/3).
    L = 1.0
    p = FeedProfile(L, F, A, J)
    assert p.duration_s == pytest.approx(4 * (L / (2 * J)) ** (1 / 3), rel=1e-14)
    assert p.peak_acceleration_mm_s2 == pytest.approx((L * J * J / 2) ** (1 / 3), rel=1e-14)
    assert p.peak_acceleration_mm_s2 < A


def test_zero_length_and_invalid():
    p = FeedProfile(0.0, *PAPER)
    assert p.duration_s == 0.0
    assert p.evaluate(0.0) == (0.0, 0.0, 0.0, 0.0)
    for bad in [
        (-1.0, *PAPER),
        (1.0, 0.0, 2000.0, 50000.0),
        (1.0, 170.0, -1.0, 50000.0),
        (1.0, 170, 2000, math.inf),
    ]:
        with pytest.raises(ValueError):
            FeedProfile(*bad)


def test_vectorised_shapes():
    p = FeedProfile(50.0, *PAPER)
    t = np.linspace(0, p.duration_s, 12).reshape(3, 4)
    out = p.evaluate(t)
    assert all(o.shape == (3, 4) for o in out)
