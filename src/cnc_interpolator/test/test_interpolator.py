"""Interpolator: the paper's circle and diamond, corner stops, tangent joins, timing and the tick API."""

import dataclasses
import math

import numpy as np
import pytest

from cnc_interpolator.gcode import parse_gcode
from cnc_interpolator.interpolator import Interpolator
from cnc_interpolator.toolpath import Line, Toolpath, paper_circle, paper_diamond

from .conftest import SETTINGS, TS, A, F, J

# Accelerating from rest to F and back to rest takes F/A + A/J = 0.125 s and covers F (F/A + A/J) = 21.25 mm,
# so a rest-to-rest move of L >= 21.25 mm lasts L/F + F/A + A/J.
RAMP_S = F / A + A / J


def full_profile_duration(L):
    assert L >= F * RAMP_S
    return L / F + RAMP_S


def test_circle_duration_closed_form_and_timing():
    ip = Interpolator(paper_circle(), None, SETTINGS)
    T = 2 * math.pi * 35 / F + RAMP_S  # 1.41859697... s
    assert ip.duration_s == pytest.approx(T, abs=1e-12)
    assert len(ip.blocks) == 1
    n_before, n_after = 50, 100  # dwell_before_s = 0.05, dwell_after_s = 0.1 at Ts = 1 ms
    assert ip.motion_start_s == pytest.approx(0.05)
    assert ip.num_samples == n_before + math.ceil(T / TS) + 1 + n_after
    assert np.allclose(ip.time_s, np.arange(ip.num_samples) * TS, rtol=0, atol=1e-15)
    assert ip.total_duration_s == pytest.approx(ip.time_s[-1])
    for arr, shape in [
        (ip.position_mm, (ip.num_samples, 2)),
        (ip.velocity_mm_s, (ip.num_samples, 2)),
        (ip.path_length_mm, (ip.num_samples,)),
    ]:
        assert arr.shape == shape


def test_circle_geometry_start_and_direction():
    ip = Interpolator(paper_circle(), None, SETTINGS)
    p, v = ip.position_mm, ip.velocity_mm_s
    assert np.max(np.abs(np.hypot(p[:, 0], p[:, 1]) - 35.0)) < 1e-9
    # Rest at the bottom (0, -35) during the dwell before and after (a closed path ends where it starts).
    assert np.allclose(p[:51], [0.0, -35.0], atol=1e-12) and np.all(v[:51] == 0.0)
    assert np.allclose(p[-100:], [0.0, -35.0], atol=1e-9) and np.all(v[-100:] == 0.0)
    # Counter-clockwise: angular momentum x vy - y vx > 0 while moving; one full turn.
    moving = ip.feed_mm_s > 1e-6
    assert np.all(p[moving, 0] * v[moving, 1] - p[moving, 1] * v[moving, 0] > 0.0)
    angle = np.unwrap(np.arctan2(p[:, 1], p[:, 0]))
    assert np.all(np.diff(angle) >= -1e-12)
    assert angle[-1] - angle[0] == pytest.approx(2 * math.pi, abs=1e-9)
    assert ip.path_length_mm[-1] == pytest.approx(2 * math.pi * 35, rel=1e-12)
    # First move from the bottom goes in +x.
    k = np.argmax(moving)
    assert v[k, 0] > 0 and abs(v[k, 1]) < v[k, 0]


def test_velocity_is_feed_times_tangent_and_consistent_with_position():
    ip = Interpolator(paper_circle(), None, SETTINGS)
    p, v = ip.position_mm, ip.velocity_mm_s
    speed = np.hypot(v[:, 0], v[:, 1])
    assert np.allclose(speed, ip.feed_mm_s, atol=1e-9)
    assert np.max(np.abs(np.sum(p * v, axis=1))) < 1e-8 * 35 * F  # tangent is perpendicular to the radius
    # Central differences of the sampled position match the sampled velocity (O(Ts^2) error).
    central = (p[2:] - p[:-2]) / (2 * TS)
    assert np.max(np.abs(central - v[1:-1])) < 0.05  # mm/s: O(Ts^2) terms (v^3 Ts^2 / (6 R^2), J Ts^2 / 6)
    assert ip.feed_mm_s.max() == pytest.approx(F) and ip.feed_mm_s.min() >= 0.0
    assert np.max(np.abs(ip.tangential_acceleration_mm_s2)) <= A * (1 + 1e-9)


def test_diamond_stops_at_every_corner():
    ip = Interpolator(paper_diamond(), None, SETTINGS)
    side = 49.497
    assert len(ip.blocks) == 4
    block_T = full_profile_duration(side)
    assert ip.duration_s == pytest.approx(4 * block_T, abs=1e-12)
    vertices = np.array([(0, -35), (35, 0), (0, 35), (-35, 0), (0, -35)]) * (side / math.sqrt(2) / 35)
    for k in range(5):
        t_corner = ip.motion_start_s + k * block_T
        state = ip.state_at(t_corner)
        assert state.feed_mm_s == pytest.approx(0.0, abs=1e-9)
        assert np.allclose(state.velocity_mm_s, 0.0, atol=1e-9)
        assert np.allclose(state.position_mm, vertices[k], atol=1e-9)
        # The tick nearest the corner is within 0.5 ms of rest: feed <= J (0.5 ms)^2 / 2 = 0.00625 mm/s.
        nearest = round(t_corner / TS)
        assert ip.feed_mm_s[nearest] < 0.007
    # Between corners it cruises at F.
    mid = ip.state_at(ip.motion_start_s + 0.5 * block_T)
    assert mid.feed_mm_s == pytest.approx(F)


def test_tangent_join_does_not_stop():
    # A line along +x into a tangent CCW quarter arc (centre (20, 10)), then a line along +y.
    prog = parse_gcode("G1 X20 Y0 F10200\nG3 X30 Y10 I0 J10\nG1 Y30\nM30\n")
    ip = Interpolator.from_program(prog, SETTINGS)
    L = 20 + 10 * math.pi / 2 + 20
    assert len(ip.blocks) == 1
    assert ip.duration_s == pytest.approx(full_profile_duration(L), abs=1e-12)
    s = ip.path_length_mm
    interior = (s > 1.0) & (s < L - 1.0)
    assert np.all(ip.feed_mm_s[interior] > 10.0)
    # At both joins the feed is the full 170 mm/s (the cruise covers them).
    for s_join in (20.0, 20 + 5 * math.pi):
        k = np.argmin(np.abs(s - s_join))
        assert ip.feed_mm_s[k] == pytest.approx(F)


@pytest.mark.parametrize(("turn_deg", "blocks"), [(4.0, 1), (6.0, 2)])
def test_corner_stop_angle_threshold(turn_deg, blocks):
    a = math.radians(turn_deg)
    path = Toolpath((Line((0, 0), (30, 0)), Line((30, 0), (30 + 30 * math.cos(a), 30 * math.sin(a)))))
    ip = Interpolator(path, None, SETTINGS)
    assert len(ip.blocks) == blocks


def test_feed_changes_and_cap():
    prog = parse_gcode("G1 X30 F600\nG1 X60 F1200\nG1 X90 F60000\n")  # 10, 20, 1000 mm/s, collinear
    ip = Interpolator.from_program(prog, SETTINGS)
    assert [b.feed_mm_s for b in ip.blocks] == pytest.approx([10.0, 20.0, F])  # capped at feed_mm_s
    merged = Interpolator.from_program(prog, dataclasses.replace(SETTINGS, split_at_feed_change=False))
    assert len(merged.blocks) == 1 and merged.blocks[0].feed_mm_s == pytest.approx(10.0)
    assert merged.feed_mm_s.max() == pytest.approx(10.0)


def test_sample_api_and_holding():
    settings = dataclasses.replace(SETTINGS, dwell_before_s=0.01, dwell_after_s=0.02)
    ip = Interpolator(paper_diamond(), None, settings)
    for k in (0, 5, 10, 11, 500, ip.num_samples - 1):
        pos, vel = ip.sample(k)
        assert np.array_equal(pos, ip.position_mm[k]) and np.array_equal(vel, ip.velocity_mm_s[k])
    pos, vel = ip.sample(-3)
    assert np.allclose(pos, [0, -35], atol=1e-3) and np.all(vel == 0)
    end_pos, end_vel = ip.sample(ip.num_samples + 1000)
    assert np.allclose(end_pos, ip.toolpath.end) and np.all(end_vel == 0)
    assert ip.sample(10)[1].tolist() == [0.0, 0.0]  # tick 10 = motion start, still at rest
    assert np.hypot(*ip.sample(11)[1]) > 0.0


def test_no_dwell_starts_at_tick_zero():
    ip = Interpolator(
        paper_circle(), None, dataclasses.replace(SETTINGS, dwell_before_s=0.0, dwell_after_s=0.0)
    )
    assert ip.motion_start_s == 0.0
    assert ip.num_samples == math.ceil(ip.duration_s / TS) + 1
    assert ip.feed_mm_s[-1] == 0.0 and ip.feed_mm_s[1] > 0.0


def test_invalid_inputs():
    with pytest.raises(ValueError):
        Interpolator(paper_diamond(), [100.0, 100.0], SETTINGS)
    with pytest.raises(ValueError):
        Interpolator(paper_diamond(), [100.0, 0.0, 100.0, 100.0], SETTINGS)
    for bad in [{"sample_period_s": 0.0}, {"jerk_mm_s3": -1.0}, {"dwell_after_s": -0.1}]:
        with pytest.raises(ValueError):
            dataclasses.replace(SETTINGS, **bad)


def test_core_modules_do_not_import_rclpy():
    import subprocess
    import sys

    code = (
        "import sys, cnc_interpolator.gcode, cnc_interpolator.feed_profile, cnc_interpolator.interpolator\n"
        "import cnc_interpolator.build, cnc_interpolator.lookahead\n"
        "sys.exit(1 if 'rclpy' in sys.modules else 0)"
    )
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0


def test_vectorised_points_match_scalar_toolpath():
    prog = parse_gcode("G1 X20 Y0 F600\nG3 X30 Y10 I0 J10\nG2 X40 Y20 R-10\nG1 X0 Y0\n")
    path = prog.toolpath
    s = np.linspace(-1.0, path.length + 1.0, 301)
    points, tangents = path.points_and_tangents_at(s)
    for si, p, t in zip(s, points, tangents, strict=True):
        assert np.allclose(p, path.point_at(si), atol=1e-12)
        assert np.allclose(t, path.tangent_at(si), atol=1e-12)


def test_motion_window_on_the_tick_clock():
    # Circle: 50 ticks of rest, then 1.418597 s of motion (2π·35/F + F/A + A/J), nearest tick 1419.
    circle = Interpolator(paper_circle(), None, SETTINGS)
    assert (circle.motion_start_tick, circle.motion_end_tick) == (50, 50 + 1419)
    # Diamond: four sides of 49.497 mm, each L/F + F/A + A/J = 0.416159 s: 1.664635 s, nearest tick 1665.
    diamond = Interpolator(paper_diamond(), None, SETTINGS)
    assert 4 * full_profile_duration(49.497) == pytest.approx(1.664635, abs=1e-6)
    assert (diamond.motion_start_tick, diamond.motion_end_tick) == (50, 50 + 1665)
