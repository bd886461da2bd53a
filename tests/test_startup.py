"""What `cnc` imports (issue #11, point 5): `--help` no numerics library beyond numpy, and `cnc sim` with
the servo designs on disk (axis_servo.design_cache) neither python-control nor scipy nor matplotlib,
printing the same bytes as a run that designs the servos itself. No timing here: bench/startup.py."""

import json
import os
import subprocess
import sys

HEAVY = ("control", "scipy", "matplotlib", "distributed", "pyarrow", "numba")
PROBE = (
    "import json, sys\n"
    "from cnc_bringup.cli import main\n"
    "try:\n"
    "    code = main(sys.argv[1:])\n"
    "except SystemExit as exc:  # --help\n"
    "    code = exc.code\n"
    f"print(json.dumps(sorted(m for m in {HEAVY} if m in sys.modules)), file=sys.stderr)\n"
    "sys.exit(code)\n"
)


def _cnc(argv, cache):
    env = dict(os.environ, CNC_CACHE_DIR=str(cache))
    done = subprocess.run([sys.executable, "-c", PROBE, *argv], env=env, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return done.stdout, json.loads(done.stderr.strip().splitlines()[-1])


def test_help_imports_no_heavy_library(tmp_path):
    out, imported = _cnc(["sim", "--help"], tmp_path)
    assert "--path" in out and imported == []


def test_the_top_level_help_imports_not_even_numpy():
    # The G-code parser (and with it numpy) is imported only when a command needs it, or a refusal
    # comes: `cnc --help` took 0.31-0.36 s with it here, 0.19-0.21 s without.
    probe = "import sys\nfrom cnc_bringup.cli import build_parser\nbuild_parser()\n"
    probe += "print('numpy' in sys.modules)\n"
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "False"


def test_a_warm_sim_imports_neither_python_control_nor_scipy_and_prints_the_same(tmp_path):
    argv = ["sim", "--json", "--path", "circle"]
    cold, cold_imported = _cnc(argv, tmp_path)
    assert "control" in cold_imported  # the first run designs the servos
    warm, warm_imported = _cnc(argv, tmp_path)
    assert warm == cold and warm_imported == []
    uncached, _ = _cnc(argv, "")  # CNC_CACHE_DIR="" keeps nothing on disk
    assert uncached == cold


def test_sim_loads_the_compiled_kernels_only_for_a_long_run_and_prints_the_same(tmp_path):
    """`--kernels auto` (the default): the circle (3 200 ticks) in Python, without importing numba; a
    program of 20 000 ticks or more compiled; either choice the same bytes as the other kernels'."""
    program = tmp_path / "long.ngc"
    # Ten slow full circles: about 38 s of machine time at F300.
    program.write_text("G21 G90 G17\nG1 X10 Y0 F300\n" + "G2 X10 Y0 I-10 J0\n" * 10 + "M2\n")
    _cnc(["sim", "--path", "circle"], tmp_path)  # the servo designs on disk: no python-control below
    # numba imports scipy itself (its LAPACK bindings): the long run's imports are numba's, no more.
    for path, loaded in (("circle", []), (str(program), ["numba", "scipy"])):
        auto, imported = _cnc(["sim", "--json", "--path", path], tmp_path)
        assert imported == loaded, path
        assert json.loads(auto)["ticks"] >= 20_000 if loaded else json.loads(auto)["ticks"] < 20_000
        other = "python" if loaded else "compiled"
        same, _ = _cnc(["sim", "--json", "--path", path, "--kernels", other], tmp_path)
        assert same == auto, path
