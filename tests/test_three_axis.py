"""The three-axis machine (issue #12, point 2): machine_xyz.yaml, Z moves, helices, the 3-D contour error.

The helical bore of tests/programs (tool-centre radius 12 mm, 2 mm pitch, 3 turns from Z0 to Z-6, a
full circle at Z-6) is checked against the helix in closed form: the distance from each actual point
to the bore's path is computed here independently, by minimising the squared distance to the
parametric helix ``(12 cos t, 12 sin t, -t / π)`` (and to the circle and lines around it) over a dense
grid refined by a bounded scalar minimisation, and compared with the engine's 3-D contour error.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from cnc_bringup.cli import main
from cnc_bringup.engine import Engine
from cnc_core.config import load_config
from cnc_interpolator.build import load_program
from cnc_interpolator.toolpath import Helix, Toolpath
from contour_monitor.contour3d import ContourErrorEstimator3D, helix_distance

ROOT = Path(__file__).resolve().parents[1]
XYZ_MACHINE = ROOT / "src/cnc_bringup/config/machine_xyz.yaml"
PROGRAMS = ROOT / "tests/programs"
BORE_RADIUS_MM = 12.0  # from the program's comment and its I-12 words
BORE_PITCH_MM = 2.0  # Z-2 per full turn
ROUNDING_MM = 1e-9


@pytest.fixture(scope="module")
def xyz():
    return load_config(XYZ_MACHINE)


@pytest.fixture(scope="module")
def bore_run(xyz):
    return Engine(xyz, str(PROGRAMS / "helical_bore.ngc"), "zpetc+ppc+dc+ffric").run()


def _distance_to_curve(p: np.ndarray, curve, t_lo: float, t_hi: float) -> float:
    """min over t in [t_lo, t_hi] of |p - curve(t)|: a dense grid, then a bounded 1-D minimisation."""
    t = np.linspace(t_lo, t_hi, 721)
    d2 = np.sum((curve(t) - p[:, None]) ** 2, axis=0)
    i = int(np.argmin(d2))
    ti = t[i]
    lo, hi = t[max(i - 1, 0)] - ti, t[min(i + 1, len(t) - 1)] - ti
    # Minimised over the offset from the grid point: Brent's tolerance is relative to |x|, small here.
    res = minimize_scalar(
        lambda u: float(np.sum((curve(np.array([ti + u]))[:, 0] - p) ** 2)),
        bounds=(lo, hi),
        method="bounded",
        options={"xatol": 1e-13},
    )
    return math.sqrt(min(float(res.fun), float(d2[i])))


def _bore_distance(p: np.ndarray) -> float:
    """Distance (mm) to the bore's path in closed form: rapid/plunge at (12, 0), helix, circle, exit."""
    r, c = BORE_RADIUS_MM, BORE_PITCH_MM / (2 * math.pi)

    def helix(t):
        return np.array([r * np.cos(t), r * np.sin(t), -c * t])

    def circle(t):
        return np.array([r * np.cos(t), r * np.sin(t), np.full_like(t, -6.0)])

    def segment(a, b):
        a, b = np.array(a, float), np.array(b, float)
        u = np.clip(np.dot(p - a, b - a) / np.dot(b - a, b - a), 0.0, 1.0)
        return float(np.linalg.norm(p - (a + u * (b - a))))

    return min(
        _distance_to_curve(p, helix, 0.0, 6 * math.pi),
        _distance_to_curve(p, circle, 0.0, 2 * math.pi),
        segment((0, 0, 0), (0, 0, 2)),  # from the start to the first rapid's end
        segment((0, 0, 2), (12, 0, 2)),
        segment((12, 0, 2), (12, 0, 0)),
        segment((12, 0, -6), (0, 0, -6)),
        segment((0, 0, -6), (0, 0, 5)),
    )


def test_the_bore_path_is_the_helix_of_the_program(xyz):
    program = load_program(str(PROGRAMS / "helical_bore.ngc"), xyz)
    helices = [s for s in program.toolpath.segments if isinstance(s, Helix)]
    assert program.toolpath.dimension == 3 and len(helices) == 4
    for turn, seg in enumerate(helices[:3]):
        assert seg.rise_mm == pytest.approx(-BORE_PITCH_MM)
        # one full turn of radius 12 with 2 mm of descent: sqrt((2π 12)^2 + 2^2)
        assert seg.length == pytest.approx(math.hypot(2 * math.pi * BORE_RADIUS_MM, BORE_PITCH_MM))
        mid = seg.point_at(seg.length / 4)  # a quarter turn counter-clockwise from (12, 0)
        np.testing.assert_allclose(mid, [0.0, 12.0, -2.0 * turn - 0.5], atol=1e-12)


def test_the_bore_contour_error_is_the_distance_to_the_helix_in_closed_form(bore_run):
    rec = bore_run.record
    ticks = np.arange(0, bore_run.ticks, 97)  # every 97th tick: all phases of the motion
    for k in ticks:
        for actual, contour in (
            (rec.feedback_position_mm[k], rec.contour_error_mm[k]),
            (rec.true_position_mm[k], rec.contour_error_true_mm[k]),
        ):
            assert contour == pytest.approx(_bore_distance(actual), abs=1e-9)


def _assert_within_bound(rec, d: int) -> None:
    """``|contour(k)| <= |r(k - d) - y(k)|`` (3-D) on every tick from ``d`` on, encoder and true position."""
    for position, contour in (
        (rec.feedback_position_mm, rec.contour_error_mm),
        (rec.true_position_mm, rec.contour_error_true_mm),
    ):
        tracking = np.linalg.norm(rec.reference_mm[:-d] - position[d:], axis=1)
        assert np.all(np.abs(contour[d:]) <= tracking + ROUNDING_MM)


def test_the_3d_contour_error_never_exceeds_the_tracking_vector(bore_run):
    rec, d = bore_run.record, bore_run.delay_steps
    _assert_within_bound(rec, d)
    assert bore_run.metrics["tracking_error_um"].keys() == {"x", "y", "z"}


@pytest.mark.parametrize("name", ["engraved_text.ngc", "hole_pattern.ngc"])
def test_programs_with_z_run_on_the_xyz_machine_within_the_bound(xyz, name):
    run = Engine(xyz, str(PROGRAMS / name), "zpetc+ppc+dc+ffric").run()
    rec, d = run.record, run.delay_steps
    z = rec.reference_mm[:, 2]
    assert z.max() - z.min() > 1.0  # the plunges are followed
    _assert_within_bound(rec, d)


def test_helix_distance_of_points_off_a_steep_helix():
    """Points around a steep helix (pitch 30 mm on radius 2 mm) and on its axis, against the grid."""
    seg = Helix((2.0, 0.0, 0.0), (2.0, 0.0, -30.0), (0.0, 0.0, 0.0), ccw=False)
    path = Toolpath((seg,))
    est = ContourErrorEstimator3D(path)
    c = 30.0 / (2 * math.pi)
    rng = np.random.default_rng(4)

    def curve(t):  # clockwise from (2, 0)
        return np.array([2 * np.cos(-t), 2 * np.sin(-t), -c * t])

    for p in rng.uniform([-4, -4, -40], [4, 4, 10], size=(60, 3)):
        expected = _distance_to_curve(p, curve, 0.0, 2 * math.pi)
        assert helix_distance(seg, p) == pytest.approx(expected, abs=1e-9)
        assert est.update(p) == pytest.approx(expected, abs=1e-9)


def test_an_arc_in_g18_and_g19_is_a_segment_of_the_path(tmp_path, xyz):
    prog = tmp_path / "planes.ngc"
    prog.write_text("G21 G90 F600\nG1 X10 Y0 Z0\nG18 G2 X0 Z10 I-10 K0\nG19 G2 Y10 Z0 J0 K-10\nM30\n")
    path = load_program(str(prog), xyz).toolpath
    zx, yz = path.segments[1], path.segments[2]
    # quarter circles of radius 10: in ZX about the origin from (10, 0, 0) to (0, 0, 10)
    assert zx.length == pytest.approx(5 * math.pi) and yz.length == pytest.approx(5 * math.pi)
    np.testing.assert_allclose(
        zx.point_at(zx.length / 2), [10 / math.sqrt(2), 0, 10 / math.sqrt(2)], atol=1e-12
    )
    np.testing.assert_allclose(yz.point_at(yz.length), [0, 10, 0], atol=1e-12)


@pytest.mark.parametrize("name", ["hole_pattern.ngc", "engraved_text.ngc", "helical_bore.ngc"])
def test_the_xyz_machine_runs_each_program_with_z_through_cnc_sim(capsys, name):
    code = main(["sim", "--config", str(XYZ_MACHINE), "--json", "--path", str(PROGRAMS / name)])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out["tracking_error_um"]) == {"x", "y", "z"}
    # The 3-D contour error is a distance to the path: at most the largest tracking vector's length.
    tracking_max = math.sqrt(sum(out["tracking_error_um"][a]["max"] ** 2 for a in "xyz"))
    assert 0 < out["contour_error_um"]["max"] <= tracking_max
