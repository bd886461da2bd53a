"""Mechanistic milling force (Altintas 2000) for the machining test of Section 5.2 (slotting by default)."""

import math

import numpy as np
import pytest

from drive_plant_sim.cutting import CuttingForceModel, CuttingParameters, immersion_angles_rad
from drive_plant_sim.drive import DrivePlant

KTC, KRC, KTE, KRE = 796.0, 168.0, 27.7, 30.8
N, A = 2, 2.0
C = 170.0 / (14000.0 / 60.0 * 2)  # feed per tooth, mm (0.3643)
# Revolution averages for slotting (Altintas Eq. 2.11, phi_st = 0, phi_ex = pi):
MEAN_FF = -N * A * C * KRC / 4 - N * A * KRE / math.pi  # -100.4 N, along the feed
MEAN_FN = N * A * C * KTC / 4 + N * A * KTE / math.pi  # +325.3 N, normal (left of the feed)


def test_feed_per_tooth_and_tooth_frequency():
    p = CuttingParameters()
    assert p.feed_per_tooth_mm(170.0) == pytest.approx(0.364286, abs=1e-6)
    assert p.tooth_passing_frequency_hz == pytest.approx(466.667, abs=1e-3)
    assert pytest.approx(-100.4, abs=0.1) == MEAN_FF and pytest.approx(325.3, abs=0.1) == MEAN_FN


def test_period_averages_over_whole_revolutions_match_closed_form():
    model = CuttingForceModel()
    # 30 ms = 7 spindle revolutions exactly (one revolution = 30/7 ms).
    for angle in (0.0, math.radians(30.0), math.radians(-135.0)):
        v = (170.0 * math.cos(angle), 170.0 * math.sin(angle))
        forces = np.array([model.axis_forces_n(k * 1e-3, v, 1e-3) for k in range(30)])
        fx, fy = forces.mean(axis=0)
        f = (math.cos(angle), math.sin(angle))
        n = (-f[1], f[0])
        assert fx == pytest.approx(MEAN_FF * f[0] + MEAN_FN * n[0], abs=1e-9 * 400)
        assert fy == pytest.approx(MEAN_FF * f[1] + MEAN_FN * n[1], abs=1e-9 * 400)


def test_period_average_matches_numerical_quadrature():
    model = CuttingForceModel()
    omega = 2 * math.pi * 14000 / 60
    m = 200_000
    for t0 in (0.0, 0.37e-3, 2.9e-3):
        t = t0 + (np.arange(m) + 0.5) / m * 1e-3
        ff = np.zeros(m)
        fn = np.zeros(m)
        for j in range(N):
            phi = np.mod(omega * t + j * math.pi, 2 * math.pi)
            cut = phi <= math.pi
            h = C * np.sin(phi)
            ft = A * (KTC * h + KTE) * cut
            fr = A * (KRC * h + KRE) * cut
            ff += -ft * np.cos(phi) - fr * np.sin(phi)
            fn += ft * np.sin(phi) - fr * np.cos(phi)
        fx, fy = model.axis_forces_n(t0, (170.0, 0.0), 1e-3)
        assert fx == pytest.approx(ff.mean(), abs=0.05)
        assert fy == pytest.approx(fn.mean(), abs=0.05)


def test_magnitudes_and_screw_torque():
    model = CuttingForceModel()
    t = np.linspace(0.0, 60 / 14000, 721)
    inst = np.array([model.axis_forces_n(tt, (170.0, 0.0), None) for tt in t])
    peak = np.max(np.hypot(inst[:, 0], inst[:, 1]))
    assert 300.0 < peak < 1000.0  # hundreds of N (tooth at 90°: Ft = 635 N)
    rg_m = 0.010 / (2 * math.pi)
    assert 0.3 < MEAN_FN * rg_m < 1.0  # 0.52 N·m: order 1 N·m at the screw
    assert model.axis_forces_n(0.0, (0.0, 0.0)) == (0.0, 0.0)


def test_immersion_helper():
    assert immersion_angles_rad(12.7, 25.4, down_milling=True) == pytest.approx((math.pi / 2, math.pi))
    assert immersion_angles_rad(12.7, 25.4, down_milling=False) == pytest.approx((0.0, math.pi / 2))
    assert immersion_angles_rad(25.4, 25.4, down_milling=False) == pytest.approx((0.0, math.pi))


def test_plant_applies_cutting_load_resisting_the_feed(x_axis, y_axis):
    model = CuttingForceModel()
    plant = DrivePlant({"x": x_axis, "y": y_axis}, 1e-3, 0, cutting=model)
    w = 170.0 / x_axis.rg_mm_per_rad  # 106.8 rad/s: feeding at 170 mm/s along +x
    plant["x"].set_position_mm(0.0, velocity_rad_s=w)
    plant.step({"x": 0.0, "y": 0.0})
    fx, fy = model.axis_forces_n(0.0, (170.0, 0.0), 1e-3)
    assert plant.cutting_forces_n == (fx, fy)
    assert plant["x"].load_torque_nm == pytest.approx(-fx * x_axis.rg_m_per_rad)
    assert plant["y"].load_torque_nm == pytest.approx(-fy * y_axis.rg_m_per_rad)
    assert fx < 0.0 and plant["x"].load_torque_nm > 0.0  # resists the +x feed
