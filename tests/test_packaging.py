"""Both installs of the five packages: the editable .venv (the README's set-up) and `colcon build`."""

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from repository import PACKAGES, REPO


def readme_executables() -> list[tuple[str, str]]:
    """(package, executable) pairs from the README's table of executables."""
    text = (REPO / "README.md").read_text()
    section = text.split("## Executables", 1)[1].split("\n## ", 1)[0]
    pairs = re.findall(r"^\|\s*`([a-z_]+)`\s*\|\s*`([a-z_]+)`\s*\|", section, flags=re.M)
    assert pairs, "README has no executables table"
    return pairs


def test_every_package_is_an_ament_python_package():
    for name in PACKAGES:
        root = REPO / "src" / name
        xml = (root / "package.xml").read_text()
        assert '<package format="3">' in xml
        assert f"<name>{name}</name>" in xml
        assert "<build_type>ament_python</build_type>" in xml
        assert (root / "resource" / name).is_file()
        assert f"$base/lib/{name}" in (root / "setup.cfg").read_text()
        assert (root / name / "__init__.py").is_file()
    assert (REPO / "ros_ws" / "src").resolve() == (REPO / "src").resolve()


def test_readme_executables_are_on_the_venv_path():
    bindir = Path(sys.executable).parent
    for _, exe in readme_executables():
        assert (bindir / exe).is_file(), f"{exe} not in {bindir}"


@pytest.mark.slow
def test_colcon_build_installs_every_executable_where_ros2_run_looks(tmp_path):
    colcon = shutil.which("colcon", path=str(Path(sys.executable).parent)) or shutil.which("colcon")
    assert colcon, "colcon is not installed (requirements.txt has colcon-common-extensions)"
    ws = tmp_path / "ros_ws"
    ws.mkdir()
    shutil.copytree(REPO / "src", ws / "src", ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
    r = subprocess.run(
        [colcon, "build", "--event-handlers", "console_direct-"],
        cwd=ws,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    for package, exe in readme_executables():
        path = ws / "install" / package / "lib" / package / exe
        assert path.is_file() and os.access(path, os.X_OK), path
    share = ws / "install" / "cnc_bringup" / "share" / "cnc_bringup"
    assert (share / "config" / "machine.yaml").is_file()
    assert (share / "package.xml").is_file()

    # The installed `cnc` runs from the install space alone (as `ros2 run cnc_bringup cnc` would),
    # finding its configuration through the ament index.
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "AMENT_PREFIX_PATH")}
    site = [str(p) for p in (ws / "install").glob("*/lib/python3*/site-packages")]
    env["PYTHONPATH"] = os.pathsep.join(site)
    env["AMENT_PREFIX_PATH"] = os.pathsep.join(str(p) for p in (ws / "install").iterdir() if p.is_dir())
    cnc = ws / "install" / "cnc_bringup" / "lib" / "cnc_bringup" / "cnc"
    r = subprocess.run(
        [sys.executable, str(cnc), "design", "--axis", "x", "--json"],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    assert '"kalman_gain"' in r.stdout


def test_every_node_executable_ends_through_exit_at_once():
    """Each node's console script skips the interpreter's finalization (``cnc_ros.process.node_main``):
    the runner stops its nodes one after another, and a node without it took 150 ms more to exit."""
    from importlib.metadata import entry_points

    from cnc_bringup.graph import EXECUTABLES
    from cnc_ros.process import node_main

    wrapper_code = node_main(lambda args=None: 0).__code__
    scripts = {ep.name: ep for ep in entry_points(group="console_scripts")}
    for package, exe in EXECUTABLES.values():
        main = scripts[exe].load()
        assert scripts[exe].module.split(".")[0] == package
        assert main.__code__ is wrapper_code, f"{package}'s {exe} main is not decorated with @node_main"
