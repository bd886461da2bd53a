"""Bad command-line arguments, environment variables and G-code files (issue #9): each is refused with
exit code 2 and one line on stderr naming what is wrong, never a traceback, and for `cnc run` before any
node starts (no `cnc-run-*` working directory, where the runner keeps the nodes' logs, is created)."""

import os
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from cnc_bringup import cli
from cnc_bringup.cli import main
from cnc_bringup.preflight import MAX_DOMAIN_ID, check_seed, installed_rmw_implementations
from cnc_core.config import default_config_path
from cnc_core.parameters import RUN_PARAMETERS

SEED = RUN_PARAMETERS["plant"]["seed"]
CNC = Path(sys.executable).parent / "cnc"


@pytest.fixture
def run_dir(tmp_path, monkeypatch):
    """A private temporary directory: `cnc run` would make its `cnc-run-*` directory here."""
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))
    monkeypatch.chdir(tmp_path)
    return scratch


def _one_line(capsys, argv: list[str]) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].strip(), err
    assert "Traceback" not in err
    return lines[0]


def _files(tmp_path: Path) -> dict[str, Path]:
    files = {
        "binary": bytes(range(256)) * 4,  # byte 0x80 at offset 128, on line 2 (0x0a is at offset 10)
        "latin-1": "G21 G90 (caf\xe9)\nG1 X1 F600\n".encode("latin-1"),
        "long number": f"G21 G90\nG1 X{'1' * 5000} F600\n".encode(),
    }
    for name, data in files.items():
        (tmp_path / f"{name.replace(' ', '_')}.ngc").write_bytes(data)
    return {name: tmp_path / f"{name.replace(' ', '_')}.ngc" for name in files}


# name -> (line, column) the message must point at
GCODE_CASES = {"binary": (2, 118), "latin-1": (1, 13), "long number": (2, 5)}


@pytest.mark.parametrize("command", ["sim", "run", "params"])
@pytest.mark.parametrize("case", sorted(GCODE_CASES))
def test_unreadable_gcode_is_one_line(capsys, tmp_path, run_dir, command, case):
    path = _files(tmp_path)[case]
    line, column = GCODE_CASES[case]
    message = _one_line(capsys, [command, "--path", str(path)])
    assert f"{path}:{line}:{column}:" in message
    assert not list(run_dir.iterdir())


def test_long_number_message_is_short(capsys, tmp_path):
    message = _one_line(capsys, ["sim", "--path", str(_files(tmp_path)["long number"])])
    assert "out of range" in message and "5000 characters" in message
    assert len(message) < 300


@pytest.mark.parametrize("command", ["sim", "run", "params"])
@pytest.mark.parametrize("seed", [-1, SEED.high + 1])
def test_seed_outside_the_plants_range(capsys, run_dir, command, seed):
    message = _one_line(capsys, [command, "--seed", str(seed)])
    assert "--seed" in message and str(seed) in message
    assert not list(run_dir.iterdir())


def test_the_largest_seed_is_accepted(capsys, tmp_path):
    # `cnc params` writes what `cnc run` hands the plant; both check the seed the same way as `cnc sim`.
    out = tmp_path / "nodes.yaml"
    assert main(["params", "--seed", str(SEED.high), "--output", str(out)]) == 0
    assert f'"seed": {SEED.high}\n' in out.read_text()
    assert check_seed(SEED.high) == SEED.high
    assert SEED.low == 0


@pytest.mark.parametrize("argv", [["sim"], ["run"], ["design", "--axis", "y"]])
def test_axes_x_and_z(capsys, tmp_path, run_dir, argv):
    text = default_config_path().read_text()
    assert "\n  y:\n" in text
    config = tmp_path / "xz.yaml"
    config.write_text(text.replace("\n  y:\n", "\n  z:\n"))
    message = _one_line(capsys, [*argv, "--config", str(config)])
    assert "axes" in message and "'y'" in message and str(config) in message
    assert not list(run_dir.iterdir())


@pytest.mark.parametrize("value", ["abc", "-1", str(MAX_DOMAIN_ID + 1), "1000"])
def test_bad_domain_id(capsys, run_dir, monkeypatch, value):
    monkeypatch.setenv("ROS_DOMAIN_ID", value)
    message = _one_line(capsys, ["run"])
    assert f"ROS_DOMAIN_ID='{value}'" in message and f"[0, {MAX_DOMAIN_ID}]" in message
    assert not list(run_dir.iterdir())


def test_rmw_installed_is_fastrtps():
    assert installed_rmw_implementations() == ["rmw_fastrtps_cpp"]


def test_unknown_rmw(capsys, run_dir, monkeypatch):
    monkeypatch.setenv("RMW_IMPLEMENTATION", "rmw_cyclonedds_cpp")
    message = _one_line(capsys, ["run"])
    assert "RMW_IMPLEMENTATION='rmw_cyclonedds_cpp'" in message and "rmw_fastrtps_cpp" in message
    assert not list(run_dir.iterdir())


def test_record_into_missing_directory(capsys, tmp_path, run_dir):
    target = tmp_path / "missing" / "run.mcap"
    message = _one_line(capsys, ["run", "--record", str(target)])
    assert "--record" in message and f"{target.parent} does not exist" in message
    assert not list(run_dir.iterdir())


def test_record_under_a_file(capsys, tmp_path, run_dir):
    (tmp_path / "plain").write_text("")
    target = tmp_path / "plain" / "run.mcap"
    message = _one_line(capsys, ["run", "--record", str(target)])
    assert "--record" in message and "not a directory" in message
    assert not list(run_dir.iterdir())


def test_record_over_an_existing_file(capsys, tmp_path, run_dir):
    target = tmp_path / "run.mcap"
    target.write_bytes(b"")
    message = _one_line(capsys, ["run", "--record", str(target)])
    assert "exists" in message
    assert not list(run_dir.iterdir())


def test_c_level_output_goes_to_stderr(capfd):
    # What DDS prints from C++ lands on file descriptor 1; during a run it must not reach stdout.
    with cli._stdout_to_stderr():
        os.write(1, b"port number is too high\n")
    print("report")
    out, err = capfd.readouterr()
    assert out == "report\n" and err == "port number is too high\n"


@pytest.mark.parametrize(
    "env",
    [{"ROS_DOMAIN_ID": "233"}, {"ROS_DOMAIN_ID": "abc"}, {"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"}],
)
def test_installed_command_refuses_environment(tmp_path, env):
    # A fresh process: rcl exits with 102 on an unknown RMW as soon as rclpy is loaded, so the check
    # must come before that, which only a process that has not loaded rclpy yet can show.
    result = subprocess.run(
        [str(CNC), "run", "--json"],
        env={**os.environ, **env, "TMPDIR": str(tmp_path)},
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2, result.stderr
    assert result.stdout == ""
    (name,) = env
    assert len(result.stderr.splitlines()) == 1 and f"{name}='{env[name]}'" in result.stderr
    assert not list(tmp_path.iterdir())
