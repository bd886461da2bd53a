"""`--set key=value` on every command that takes `--config`, through the command line.

An override is the same as editing the file: a run with `--set` equals, key for key, a run from a
configuration file that holds that value, and differs from the default. A bad key or value is refused as
a bad file is: exit code 2 and one line on stderr naming the key.
"""

import contextlib
import io
import json

import pytest
import yaml

from cnc_bringup.cli import main
from cnc_core.config import default_config_path

GOOD = default_config_path().read_text()
# The shipped α of Eq. 33 on x (machine.yaml, read with plain YAML).
ALPHA_X = yaml.safe_load(GOOD)["axes"]["x"]["friction_compensation_alpha"]


def _run(argv: list[str], capsys) -> tuple[int, str, str]:
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def _json(argv: list[str]) -> dict:
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(argv) == 0
    return json.loads(out.getvalue())


def _file_with_alpha_x(tmp_path, alpha: float):
    line = f"friction_compensation_alpha: {ALPHA_X}"
    assert GOOD.count(line) == 1, "the x axis' α is expected once in machine.yaml"
    path = tmp_path / "alpha.yaml"
    path.write_text(GOOD.replace(line, f"friction_compensation_alpha: {alpha}"))
    return path


def test_sim_with_set_equals_the_edited_file_and_differs_from_the_default(tmp_path):
    assert ALPHA_X != 0.5
    # The default strategy has FFRIC on (machine.yaml), so α changes the x command.
    base = ["sim", "--path", "circle", "--json"]
    default = _json(base)
    overridden = _json([*base, "--set", "axes.x.friction_compensation_alpha=0.5"])
    from_file = _json([*base, "--config", str(_file_with_alpha_x(tmp_path, 0.5))])
    assert overridden == from_file
    assert overridden["tracking_error_um"]["x"] != default["tracking_error_um"]["x"]
    # y has its own α: only x's feedforward changed, and the axes do not interact in the plant.
    assert overridden["tracking_error_um"]["y"] == default["tracking_error_um"]["y"]


def test_set_is_repeatable_and_applies_to_the_file_given(tmp_path):
    edited = _file_with_alpha_x(tmp_path, 0.5)
    argv = ["params", "--config", str(edited), "--set", "simulation.initial_offset_mm=0.0"]
    argv += ["--set", "controller.bandwidth_hz=40"]
    machine = yaml.safe_load(_cnc_params_text(argv))["/**"]["ros__parameters"]
    assert machine["axes.x.friction_compensation_alpha"] == 0.5  # from the file
    assert machine["simulation.initial_offset_mm"] == 0.0  # from the first --set
    assert machine["controller.bandwidth_hz"] == 40.0  # from the second, as a float
    plant = yaml.safe_load(_cnc_params_text(argv))["plant"]["ros__parameters"]
    assert plant["initial_positions_m"] == [0.0, -0.035]  # no offset: the circle's start, (0, -35) mm


def _cnc_params_text(argv: list[str]) -> str:
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(argv) == 0
    return out.getvalue()


def test_design_with_set_changes_the_design():
    default = _json(["design", "--axis", "x", "--json"])
    wider = _json(["design", "--axis", "x", "--json", "--set", "controller.bandwidth_hz=40"])
    # Eq. 13: a faster pole placement needs a larger position gain.
    assert wider["feedback_gain"][0][0] > default["feedback_gain"][0][0]


COMMANDS = {
    "design": ["design", "--axis", "x"],
    "sim": ["sim"],
    "compare": ["compare", "--seeds", "1"],
    "run": ["run", "--no-progress"],
    "params": ["params"],
}
BAD = {
    # --set text: (key the message names, fragment it holds)
    "axes.x.table_mass_kg=200": ("axes.x.table_mass_kg", "unknown key"),
    "axes.x.inertia_kg_m2=-0.1": ("axes.x.inertia_kg_m2", "out of range"),
    "axes.y.dac_bits=twelve": ("axes.y.dac_bits", "expected int"),
    "controller.zpetc=1": ("controller.zpetc", "true or false"),
    # Checked with the rest of the machine, as in a file: at or above Nyquist (500 Hz at Ts = 1 ms).
    "controller.bandwidth_hz=600": ("controller.bandwidth_hz", "Nyquist"),
    "axis_names=[x]": ("axis_names", "single value"),
    "bandwidth_hz": ("bandwidth_hz", "key=value"),
}


@pytest.mark.parametrize("command", sorted(COMMANDS))
@pytest.mark.parametrize("override", sorted(BAD))
def test_bad_override_is_one_line_naming_the_key(capsys, command, override):
    key, fragment = BAD[override]
    code, out, err = _run([*COMMANDS[command], "--set", override], capsys)
    assert code == 2, err
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"cnc {command}: configuration error: ")
    assert key in lines[0] and fragment in lines[0]
    assert "Traceback" not in err
