"""The compiled kernels (numba) against the Python code they compile, to the last bit (issue #11, point 1).

The Python cores are the reference: the nodes run them, and the node graph equals the Python engine
bit for bit (tests/test_graph*.py). Here the compiled plant step, servo update, tick loop and metrics
are held to them: per step on random command sequences that stick, break away and reverse; per run on
every path and strategy, on G-code programs whose contour lookups go through the grid's verification,
on the three-axis machine, and through a following-error trip. No figure here comes from the compiled
code's own last output: every expected value is the Python reference's.
"""

import json
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest

from axis_servo.build import axis_controller, design_for_axis
from axis_servo.kernels import servo_arrays, servo_update
from cnc_bringup.cli import main
from cnc_bringup.engine import Engine, RunRecord
from cnc_core.config import load_config
from cnc_core.strategy import STRATEGY_NAMES, ControlStrategy
from contour_monitor.analysis import errors_and_metrics
from contour_monitor.kernels import compiled_errors_and_metrics
from drive_plant_sim.build import drive_plant
from drive_plant_sim.kernels import drive_constants, drive_state, drive_step

PROGRAMS = Path(__file__).parent / "programs"
XYZ = Path(__file__).parents[1] / "src" / "cnc_bringup" / "config" / "machine_xyz.yaml"
SIGNALS = [f.name for f in fields(RunRecord) if f.name != "published_m"]


def assert_same_run(python, compiled):
    """Every per-tick signal and the whole report equal, NaN where NaN (the tracking error's first d)."""
    for name in SIGNALS:
        a, b = getattr(python.record, name), getattr(compiled.record, name)
        assert a.shape == b.shape and np.array_equal(a, b, equal_nan=True), name
    for name in ("feedback", "true"):
        assert np.array_equal(python.record.published_m[name], compiled.record.published_m[name]), name
    # json.dumps writes every float with repr: equal texts are equal bits (NaN included).
    assert json.dumps(python.summary()) == json.dumps(compiled.summary())


@pytest.mark.parametrize("path", ["circle", "diamond"])
@pytest.mark.parametrize("strategy", STRATEGY_NAMES)
def test_compiled_engine_equals_the_python_engine(path, strategy):
    config = load_config()
    python = Engine(config, path, strategy, seed=5).run()
    compiled = Engine(config, path, strategy, seed=5).run("compiled")
    assert_same_run(python, compiled)


@pytest.mark.parametrize("name", ["pocket_rapids.ngc", "profile_inch.ngc"])
def test_compiled_engine_equals_the_python_engine_on_programs(name):
    """Many segments, rapids crossing cuts and passes run twice: the contour search's window, grid
    verification and full searches all run."""
    config = load_config()
    path = str(PROGRAMS / name)
    python = Engine(config, path, "zpetc+ppc+dc+ffric", seed=1).run()
    compiled = Engine(config, path, "zpetc+ppc+dc+ffric", seed=1).run("compiled")
    assert_same_run(python, compiled)


def test_compiled_loop_on_three_axes_with_the_python_3d_contour():
    config = load_config(XYZ)
    path = str(PROGRAMS / "engraved_text.ngc")
    python = Engine(config, path, "zpetc+ppc+dc", seed=2).run()
    compiled = Engine(config, path, "zpetc+ppc+dc", seed=2).run("compiled")
    assert python.axes == ("x", "y", "z")
    assert_same_run(python, compiled)


def test_compiled_engine_trips_as_the_python_engine():
    """Frozen feedback mid-circle: the same trip (axis, tick, error, limit, speed) and the same coasting."""
    config = load_config()
    runs = []
    for kernels in ("python", "compiled"):
        engine = Engine(config, "circle", "zpetc+ppc+dc+ffric", seed=0)
        engine.plant.feedback_frozen_from_tick = 1500
        runs.append(engine.run(kernels))
    assert runs[0].fault is not None and runs[0].fault["tick"] > 1500
    assert runs[1].fault == runs[0].fault
    assert_same_run(*runs)


def test_cutting_runs_in_python_under_auto_and_is_refused_as_compiled():
    config = load_config()
    python = Engine(config, "circle", "zpetc+ppc+dc+ffric", cutting=True).run()
    auto = Engine(config, "circle", "zpetc+ppc+dc+ffric", cutting=True).run("auto")
    assert_same_run(python, auto)
    with pytest.raises(ValueError, match="cutting-force model"):
        Engine(config, "circle", "zpetc+ppc+dc+ffric", cutting=True).run("compiled")


def test_cnc_sim_kernels_option(capsys):
    assert main(["sim", "--path", "diamond", "--json"]) == 0
    python = capsys.readouterr().out
    assert main(["sim", "--path", "diamond", "--json", "--kernels", "compiled"]) == 0
    assert capsys.readouterr().out == python
    assert main(["sim", "--cutting", "--kernels", "compiled"]) == 2
    err = capsys.readouterr().err
    assert "--kernels compiled" in err and "cutting" in err and "Traceback" not in err


def test_plant_step_equals_the_python_step():
    """Random commands (V) around the breakaway voltage and far beyond it, one axis of each kind,
    amplifiers disabled for a while: stuck, breaking away, reversing, coasting and fast periods."""
    config = load_config()
    plant = drive_plant(config, ("x", "y"), seed=11, cutting=False)
    rng = np.random.default_rng(3)
    for name in ("x", "y"):
        axis = plant[name]
        c, s = drive_constants(axis), drive_state(axis)
        commands = np.concatenate(
            [rng.normal(0.0, 0.8, 3000), rng.normal(0.0, 6.0, 1000), np.repeat(rng.normal(0, 3, 40), 50)]
        )
        for k, u in enumerate(commands.tolist()):
            if k == 3500:
                axis.amplifier_enabled = False
                s[5] = 0.0
            if k == 3700:
                axis.amplifier_enabled = True
                s[5] = 1.0
            before = plant.rng.bit_generator.state
            axis.step(u, 0.01 * np.sin(k))
            plant.rng.bit_generator.state = before  # replay the same draw for the kernel
            drive_step(c, s, u, 0.01 * np.sin(k), plant.rng.standard_normal())
            assert (s[0], s[1], s[2], s[3], s[4]) == (
                axis.true_position_mm,
                axis.true_velocity_rad_s,
                axis._friction,
                axis.load_torque_nm,
                axis._tach_noise,
            ), k


def test_servo_update_equals_the_python_update():
    """A reference sweeping back and forth with noisy feedback, every strategy, a trip and the disabled
    amplifiers after it."""
    config = load_config()
    rng = np.random.default_rng(8)
    out = np.zeros(4)
    for name in STRATEGY_NAMES:
        strategy = ControlStrategy.from_name(name)
        ctl = axis_controller(config, "x", strategy, design_for_axis(config, "x"))
        ctl.reset(1.0)
        arrays = servo_arrays(ctl)
        ref = 1.0 + 2.0 * np.sin(np.arange(3000) * 0.004)
        fb = ref + rng.normal(0.0, 0.003, ref.size)
        fb[2500:] = fb[2500]  # frozen encoder: the guard trips
        for k in range(ref.size):
            if k == 2800:
                ctl.set_amplifiers_enabled(False)
                arrays.state[5] = 0.0
            w = float(rng.normal(0.0, 30.0))
            py = ctl.update(float(ref[k]), float(fb[k]), w)
            assert servo_update(
                arrays.constants,
                arrays.zpetc_b,
                arrays.zpetc_a,
                arrays.state,
                arrays.zpetc_input,
                arrays.zpetc_output,
                arrays.guard_references,
                float(ref[k]),
                float(fb[k]),
                w,
                out,
            )
            expected = (
                py.command_v,
                py.estimated_position_mm,
                py.estimated_velocity_rad_s,
                py.estimated_disturbance_v,
            )
            assert tuple(out.tolist()) == expected, (name, k)
        assert ctl.following_error_trip is not None and arrays.state[9] == 1.0


@pytest.mark.parametrize("name", ["pocket_rapids.ngc", "profile_inch.ngc"])
def test_compiled_metrics_equal_the_python_metrics_on_random_walks(name):
    """Points wandering up to 2 mm off a many-segment path (rapids over cuts, passes run twice): the
    search leaves its window, and the grid's cells and the whole path's search decide some samples."""
    from cnc_interpolator.build import build_interpolator

    toolpath = build_interpolator(str(PROGRAMS / name), load_config()).toolpath
    rng = np.random.default_rng(4)
    nodes = np.array([toolpath.point_at(s)[:2] for s in np.linspace(0.0, toolpath.length, 4000)])
    walk = np.cumsum(rng.normal(0.0, 0.05, nodes.shape), axis=0)
    fb = nodes + np.clip(walk, -2.0, 2.0)
    tr = nodes + rng.normal(0.0, 0.002, nodes.shape)
    args = (toolpath, nodes, fb, tr, 2, 100, 3500, 300)
    python = errors_and_metrics(*args)
    compiled = compiled_errors_and_metrics(*args)
    assert json.dumps(python[0]) == json.dumps(compiled[0])
    for a, b in zip(python[1:], compiled[1:], strict=True):
        assert np.array_equal(a, b, equal_nan=True)
