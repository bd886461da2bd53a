"""Stiction: exact rest below T±stat, breakaway above, closed-form stopping point, sticking at reversal."""

import dataclasses
import math

import numpy as np
import pytest

from cnc_core.friction import FrictionParameters
from drive_plant_sim.drive import AxisDrive

KAKT_X = 6.4898 * 0.4769  # N·m per V


def _axis(params, **kw):
    return AxisDrive(params, 1e-3, np.random.default_rng(0), **kw)


def test_below_static_friction_stays_exactly_at_rest(x_axis):
    axis = _axis(x_axis, initial_position_mm=1.0)
    u = 0.99 * 3.647 / KAKT_X  # 1 % below T+stat
    for _ in range(1000):
        axis.step(u)
        assert axis.true_velocity_rad_s == 0.0
        assert axis.true_position_mm == 1.0
    assert axis.disturbance_torque_nm == pytest.approx(axis.motor_torque_nm, rel=1e-12)  # friction balances
    # Pushing negative: T-stat = -2.702 holds up to 2.70 N·m, also with a load torque adding to it.
    for _ in range(100):
        axis.step(-2.0 / KAKT_X, load_torque_nm=0.69)  # applied = -2.69 N·m
        assert axis.true_velocity_rad_s == 0.0


def test_just_above_static_friction_breaks_away(x_axis):
    axis = _axis(x_axis)
    u = 1.01 * 3.647 / KAKT_X
    axis.step(u)
    # Initial acceleration (T - T+stat)/J; friction then decays (Stribeck), so w(Ts) is at least that.
    excess = axis.motor_torque_nm - 3.647
    assert excess > 0
    assert axis.true_velocity_rad_s >= 0.99 * excess / x_axis.inertia_kg_m2 * 1e-3
    axis_neg = _axis(x_axis)
    axis_neg.step(-1.01 * 2.702 / KAKT_X)
    assert axis_neg.true_velocity_rad_s < 0.0


def test_coasting_stops_at_closed_form_point_and_stays_without_chatter(x_axis):
    # T+stat = T+coul = Tc: Eq. 32 is then a constant Tc on each side, and with u = 0
    #   w(t) = (w0 + Tc/B) e^{-Bt/J} - Tc/B,  t_stop = (J/B) ln(1 + B w0 / Tc),
    #   distance = rg [ (w0 + Tc/B)(J/B)(1 - e^{-B t_stop/J}) - (Tc/B) t_stop ].
    tc = 2.0
    fr = FrictionParameters(tc, -tc, 2.0, -2.0, tc, -tc, 2.0, -2.0)
    p = dataclasses.replace(x_axis, friction=fr)
    j, b, rg = p.inertia_kg_m2, p.viscous_friction_nm_s_per_rad, p.rg_mm_per_rad
    w0 = 30.0
    axis = _axis(p)
    axis.set_position_mm(5.0, velocity_rad_s=w0)
    t_stop = (j / b) * math.log1p(b * w0 / tc)
    dist = rg * ((w0 + tc / b) * (j / b) * (1.0 - math.exp(-b * t_stop / j)) - (tc / b) * t_stop)
    n_moving = math.ceil(t_stop / 1e-3)
    for _ in range(n_moving - 1):
        axis.step(0.0)
        assert axis.true_velocity_rad_s > 0.0
    axis.step(0.0)
    assert axis.true_velocity_rad_s == 0.0
    assert axis.true_position_mm - 5.0 == pytest.approx(dist, rel=1e-9)
    x_stop = axis.true_position_mm
    for _ in range(500):  # no chatter: exactly at rest afterwards, velocity never changes sign
        axis.step(0.0)
        assert axis.true_velocity_rad_s == 0.0 and axis.true_position_mm == x_stop


def test_reversal_sticks_until_negative_static_friction_is_exceeded(x_axis):
    # Open-loop torque T = A sin(2π f t), A = 4 N·m, f = 5 Hz, held per period (ZOH).
    # The axis breaks away forward at the first tick with T > T+stat = 3.647, then decelerates to rest and
    # must stay stuck until the first tick with T < T-stat = -2.702:
    #   t_b = (π + asin(2.702/4)) / (2π f) = 123.6 ms.
    a, f, ts = 4.0, 5.0, 1e-3
    axis = _axis(x_axis)
    om = 2 * math.pi * f
    xs, ws = [axis.true_position_mm], [axis.true_velocity_rad_s]
    for k in range(200):
        axis.step(a * math.sin(om * k * ts) / KAKT_X)
        xs.append(axis.true_position_mm)
        ws.append(axis.true_velocity_rad_s)
    ws = np.array(ws)
    k_fwd = math.ceil(math.asin(3.647 / a) / om / ts)  # first tick with T > T+stat (36.6 ms -> 37)
    k_rev = math.ceil((math.pi + math.asin(2.702 / a)) / om / ts)  # first tick with T < T-stat (124)
    assert np.all(ws[: k_fwd + 1] == 0.0) and ws[k_fwd + 1] > 0.0
    assert ws[k_rev] == 0.0 and ws[k_rev + 1] < 0.0
    # The stuck interval before the reversal: from the stop to k_rev, the position is frozen.
    k_stop = k_fwd + 1 + int(np.argmax(ws[k_fwd + 1 :] == 0.0))
    assert np.all(ws[k_stop : k_rev + 1] == 0.0)
    assert len(set(xs[k_stop : k_rev + 1])) == 1
    stuck_ms = (k_rev - k_stop) * ts * 1e3
    # Plausible: the axis stops some time after the torque has fallen below the forward friction and is held
    # for a visible fraction of the 100 ms half period (well over one servo period).
    assert 5.0 < stuck_ms < 100.0
    assert k_stop > round(0.25 / f / ts)  # it stops only after the torque has peaked (t > 50 ms)
    assert np.all(ws[k_fwd + 1 : k_stop] > 0.0)  # forward motion never chattered through zero
