"""Table 2 emulated through the in-process engine: the trends and magnitudes the paper measured.

Each figure is the median over five seeds, in Table 2's window (the motion with the rests around it;
see the README for the evidence that the paper's RMS values include those rests). Expected values are
the paper's (cnc_bringup.table2, spot-checked against tests/paper.py).
"""

import json

import numpy as np
import pytest

from cnc_bringup.cli import main
from cnc_bringup.engine import Engine
from cnc_bringup.table2 import TABLE2
from cnc_core.config import load_config

import paper

SEEDS = range(5)
STRATEGIES = ("ppc", "ppc+dc", "zpetc+ppc+dc", "zpetc+ppc+dc+ffric")
ENCODER_COUNT_UM = 10.0 / 4096 * 1e3


@pytest.fixture(scope="module")
def runs():
    config = load_config()
    rows = {}
    for path in ("circle", "diamond"):
        for strategy in STRATEGIES:
            for cutting in (False, True) if strategy == STRATEGIES[-1] else (False,):
                rows[path, strategy, cutting] = [
                    Engine(config, path, strategy, seed=s, cutting=cutting).run().summary() for s in SEEDS
                ]
    return rows


def median(summaries, *keys, window="table2_error_um"):
    def pick(s):
        v = s[window] if window else s
        for k in keys:
            v = v[k]
        return v

    return float(np.median([pick(s) for s in summaries]))


def test_table2_transcription_spot_checks():
    for (path, strategy, cutting, column), value in paper.TABLE2_SPOT_CHECKS.items():
        assert getattr(TABLE2[path, strategy, cutting], column) == value


@pytest.mark.parametrize("path", ["circle", "diamond"])
def test_rms_contour_error_falls_with_each_component(runs, path):
    rms = [median(runs[path, s, False], "contour_error_um", "rms") for s in STRATEGIES[:3]]
    assert rms[0] > rms[1] > rms[2], rms


def test_circle_max_contour_error_falls_with_each_component(runs):
    peak = [median(runs["circle", s, False], "contour_error_um", "max") for s in STRATEGIES[:3]]
    assert peak[0] > peak[1] > peak[2], peak


@pytest.mark.parametrize(("path", "factor"), [("circle", 3.0), ("diamond", 2.0)])
def test_zpetc_cuts_the_maximum_contour_error(runs, path, factor):
    dc = median(runs[path, "ppc+dc", False], "contour_error_um", "max")
    zpetc = median(runs[path, "zpetc+ppc+dc", False], "contour_error_um", "max")
    assert dc / zpetc >= factor, (dc, zpetc)


@pytest.mark.parametrize(("strategy", "rel"), [("ppc", 0.11), ("ppc+dc", 0.05)])
def test_circle_feedback_rows_max_contour_error_near_table2(runs, strategy, rel):
    # README: within 11 % (PPC) and 5 % (PPC+DC) of the paper's maxima.
    emulated = median(runs["circle", strategy, False], "contour_error_um", "max")
    assert emulated == pytest.approx(TABLE2["circle", strategy, False].contour[0], rel=rel)


@pytest.mark.parametrize("path", ["circle", "diamond"])
@pytest.mark.parametrize("axis", ["x", "y"])
def test_ppc_dc_tracking_rms_within_7_percent_of_table2(runs, path, axis):
    # README ("Table 2's window"): the PPC+DC tracking RMS rows match the paper's within 7 % there.
    emulated = median(runs[path, "ppc+dc", False], "tracking_error_um", axis, "rms")
    printed = getattr(TABLE2[path, "ppc+dc", False], f"tracking_{axis}")[1]
    assert emulated == pytest.approx(printed, rel=0.07)


@pytest.mark.parametrize("path", ["circle", "diamond"])
@pytest.mark.parametrize("window", ["table2_error_um", None])
def test_friction_feedforward_lowers_the_contour_error(runs, path, window):
    # Table 2: adding FFRIC to ZPETC+PPC+DC lowers both the maximum and the RMS contour error on both
    # paths (circle 10.78 -> 10.77 and 2.18 -> 1.99 µm; diamond 10.31 -> 9.75 and 2.63 -> 2.50 µm). Here in
    # Table 2's window and over the motion alone (window None: contour_error_um of the summary).
    for stat in ("max", "rms"):
        without = median(runs[path, "zpetc+ppc+dc", False], "contour_error_um", stat, window=window)
        with_ffric = median(runs[path, "zpetc+ppc+dc+ffric", False], "contour_error_um", stat, window=window)
        assert with_ffric < without, (stat, without, with_ffric)


def test_ppc_leaves_a_static_friction_error_at_rest_and_dc_removes_it(runs):
    # Measured with the encoder, as the paper measured (Fig. 3).
    config = load_config()
    offset_um = config.simulation["initial_offset_mm"] * 1e3  # Fig. 3a: 12 µm
    bound_um = {}
    for a in ("x", "y"):
        ax = config.axis(a)
        kakt = ax["amplifier_gain_a_per_v"] * ax["torque_constant_nm_per_a"]
        t_stat = max(ax["friction"]["static_positive_nm"], -ax["friction"]["static_negative_nm"])
        kc1 = paper.FEEDBACK_GAIN[a][0]  # V/mm, Eq. 13
        # PPC pushes with Kc1·e·Ka·Kt for an error e: 12 µm gives 1.8 N·m (x) and 2.3 N·m (y), below the
        # static friction (2.7-3.7 N·m), so the axis never breaks away before the motion and the error
        # stays the starting offset. After the motion it can stop anywhere PPC cannot push it out of:
        # |e| <= T_stat / (Ka Kt Kc1), 24.3 µm (x) and 19.0 µm (y), plus the encoder's count.
        assert kc1 * offset_um * 1e-3 * kakt < t_stat
        bound_um[a] = t_stat / (kakt * kc1) * 1e3 + ENCODER_COUNT_UM
    for path in ("circle", "diamond"):
        for s in runs[path, "ppc", False]:
            rest = s["rest_error_um"]
            for a in ("x", "y"):
                assert rest["before"][a] == pytest.approx(offset_um, abs=ENCODER_COUNT_UM), (path, a)
                assert abs(rest["after"][a]) < bound_um[a], (path, a)
        # With DC (every strategy that has it, in air and cutting) at most one count on the encoder.
        for (p, strategy, _), summaries in runs.items():
            if p != path or "dc" not in strategy.split("+"):
                continue
            for s in summaries:
                for when in ("before", "after"):
                    rest = s["rest_error_um"][when]
                    assert all(abs(v) <= ENCODER_COUNT_UM * (1 + 1e-9) for v in rest.values()), (p, strategy)
                    # The true position lies within the count the encoder reads (floor quantisation), so
                    # its error can approach one count even when the reading is exact; hunting adds a
                    # little.
                    true = s["rest_error_true_um"][when]
                    assert all(abs(v) < 1.5 * ENCODER_COUNT_UM for v in true.values()), (p, strategy)


@pytest.mark.parametrize("path", ["circle", "diamond"])
def test_cutting_rows_within_30_percent_of_air(runs, path):
    for stat in ("max", "rms"):
        air = median(runs[path, STRATEGIES[-1], False], "contour_error_um", stat)
        cut = median(runs[path, STRATEGIES[-1], True], "contour_error_um", stat)
        assert cut == pytest.approx(air, rel=0.30), (stat, air, cut)


def test_cutting_actually_loads_the_axes():
    config = load_config()
    air = Engine(config, "circle", "zpetc+ppc+dc+ffric", seed=0).run().record
    cut = Engine(config, "circle", "zpetc+ppc+dc+ffric", seed=0, cutting=True).run().record
    extra = np.abs(cut.disturbance_torque_nm - air.disturbance_torque_nm).max(axis=0)
    assert np.all(extra > 0.2)  # N·m: the milling force is felt on both axes


def _sim_json(capsys, *args):
    assert main(["sim", "--json", *args]) == 0
    return capsys.readouterr().out


def test_same_seed_same_json_bit_for_bit(capsys):
    a = _sim_json(capsys, "--path", "diamond", "--strategy", "zpetc+ppc+dc", "--seed", "7")
    b = _sim_json(capsys, "--path", "diamond", "--strategy", "zpetc+ppc+dc", "--seed", "7")
    assert a == b


def test_a_different_seed_changes_only_the_noise_driven_digits(capsys):
    a = json.loads(_sim_json(capsys, "--path", "circle", "--strategy", "ppc+dc", "--seed", "1"))
    b = json.loads(_sim_json(capsys, "--path", "circle", "--strategy", "ppc+dc", "--seed", "2"))
    for key in ("path", "strategy", "ticks", "duration_s", "delay_steps", "sample_period_s"):
        assert a[key] == b[key]
    assert a["seed"] != b["seed"]
    assert a["contour_error_um"] != b["contour_error_um"]
    # The noise moves the figures by a few encoder counts at most, not their magnitude.
    assert a["contour_error_um"]["max"] == pytest.approx(
        b["contour_error_um"]["max"], abs=3 * ENCODER_COUNT_UM
    )
    assert a["contour_error_um"]["rms"] == pytest.approx(b["contour_error_um"]["rms"], rel=0.05)


def test_sim_json_has_the_documented_keys(capsys):
    s = json.loads(_sim_json(capsys, "--path", "circle", "--strategy", "ppc"))
    assert {
        "path",
        "strategy",
        "seed",
        "ticks",
        "duration_s",
        "contour_error_um",
        "tracking_error_um",
    } <= set(s)
    assert set(s["contour_error_um"]) == {"max", "rms"}
    assert set(s["tracking_error_um"]) == {"x", "y"}
    assert all(set(v) == {"max", "rms"} for v in s["tracking_error_um"].values())
    # Circle duration in closed form: 2πR/F plus the ramps F/A + A/J (Section 5 limits).
    assert s["duration_s"] == pytest.approx(2 * np.pi * 35 / 170 + 170 / 2000 + 2000 / 50000, abs=1.5e-3)


def test_plots_are_written(tmp_path, capsys):
    assert main(["sim", "--path", "diamond", "--strategy", "ppc+dc", "--plot", str(tmp_path)]) == 0
    names = sorted(p.name for p in tmp_path.glob("*.png"))
    assert names == [
        "ballbar_diamond_ppc_dc.png",
        "contour_error_diamond_ppc_dc.png",
        "corners_diamond_ppc_dc.png",
        "tracking_error_diamond_ppc_dc.png",
    ]
    assert all((tmp_path / n).stat().st_size > 10_000 for n in names)


def test_bad_gcode_file_is_a_one_line_error(tmp_path, capsys):
    program = tmp_path / "bad.ngc"
    program.write_text("G21 G90 F600\nG1 X10 Y0\nG2 X20 Y0 I3 J0\n")
    assert main(["sim", "--path", str(program), "--strategy", "ppc"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{program}:3" in err[0]
