"""The architecture kept by tools (issue #8, point 6), in the test run.

* the layer contracts of pyproject.toml ``[tool.importlinter]``, checked by import-linter's
  ``lint-imports``: cnc_core < domain cores < node modules < cnc_bringup, cnc_core < cnc_ros < node
  modules, no rclpy or ROS message in a core, the servo and the plant independent;
* the dead-code check: vulture over the repository (``[tool.vulture]``), with
  ``tests/vulture_whitelist.py`` naming what only outside code reads;
* every package's ``package.xml`` declares, as ``<exec_depend>``, exactly what its modules import.
"""

from __future__ import annotations

import ast
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from repository import PACKAGES, REPO

BIN = Path(sys.executable).parent
PACKAGE_DIRS = sorted(p.parent for p in (REPO / "src").glob("*/package.xml"))

#: rosdep keys of the Python modules that are not ROS packages (a ROS package's module is its name).
ROSDEP_KEYS = {
    "numpy": "python3-numpy",
    "scipy": "python3-scipy",
    "control": "python3-control",
    "yaml": "python3-yaml",
    "matplotlib": "python3-matplotlib",
    "mcap": "python3-mcap",
    "mcap_ros2": "python3-mcap-ros2-support",
    "distributed": "python3-distributed",
    "pyarrow": "python3-pyarrow",
    "numba": "python3-numba",
}

_IMPORT_ERRORS = {"ImportError", "ModuleNotFoundError"}


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _catches_import_error(handler: ast.ExceptHandler) -> bool:
    kinds = handler.type.elts if isinstance(handler.type, ast.Tuple) else [handler.type]
    return any(isinstance(k, ast.Name) and k.id in _IMPORT_ERRORS for k in kinds)


def required_imports(source: str) -> set[str]:
    """Top-level names of the modules ``source`` needs at run time, wherever it imports them.

    Relative imports are the module's own package; imports under ``if TYPE_CHECKING:`` and in a
    ``try`` that catches ImportError are not needed to run (the latter are optional extras).
    """
    found: set[str] = set()

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            for child in node.orelse:
                visit(child)
            return
        if isinstance(node, ast.Try) and any(_catches_import_error(h) for h in node.handlers):
            for child in node.handlers + node.orelse + node.finalbody:
                visit(child)
            return
        if isinstance(node, ast.Import):
            found.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.add(node.module.split(".")[0])
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(ast.parse(source))
    return found


def package_modules(package_dir: Path) -> list[Path]:
    """The package's own Python files (its module and launch files), not its tests nor setup.py."""
    return [
        path
        for path in sorted(package_dir.rglob("*.py"))
        if "test" not in path.relative_to(package_dir).parts[:-1]
        and not path.name.startswith("test_")
        and path.name not in ("conftest.py", "setup.py")
    ]


def declared_run_dependencies(package_dir: Path) -> set[str]:
    path = package_dir / "package.xml"
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:  # rosdep and colcon's parser reject it too
        pytest.fail(f"{path.relative_to(REPO)} is not well-formed XML: {exc}")
    return {e.text.strip() for tag in ("depend", "exec_depend") for e in root.iter(tag) if e.text}


def needed_run_dependencies(package_dir: Path) -> dict[str, set[str]]:
    """rosdep key -> the files (relative to src/) whose imports need it."""
    needed: dict[str, set[str]] = {}
    for path in package_modules(package_dir):
        for name in required_imports(path.read_text(encoding="utf-8")):
            if name in sys.stdlib_module_names or name == package_dir.name:
                continue
            key = ROSDEP_KEYS.get(name, name)
            needed.setdefault(key, set()).add(str(path.relative_to(package_dir.parent)))
    return needed


def test_the_import_collector_sees_every_required_import_and_only_those():
    source = (
        "from __future__ import annotations\n"
        "import os, numpy.linalg as la\n"
        "from rclpy.node import Node\n"
        "from . import sibling\n"
        "from typing import TYPE_CHECKING\n"
        "if TYPE_CHECKING:\n"
        "    import scipy\n"
        "def f():\n"
        "    from sensor_msgs.msg import JointState\n"
        "    try:\n"
        "        import zstandard\n"
        "    except (ValueError, ImportError):\n"
        "        import yaml\n"
    )
    assert required_imports(source) == {"__future__", "os", "numpy", "rclpy", "typing", "sensor_msgs", "yaml"}


def test_every_package_under_src_is_checked():
    assert {p.name for p in PACKAGE_DIRS} == set(PACKAGES)


@pytest.mark.parametrize("package_dir", PACKAGE_DIRS, ids=lambda p: p.name)
def test_package_xml_declares_every_import(package_dir):
    declared = declared_run_dependencies(package_dir)
    needed = needed_run_dependencies(package_dir)
    missing = {key: sorted(files) for key, files in needed.items() if key not in declared}
    assert not missing, f"{package_dir.name}/package.xml lacks <exec_depend> (key: files): {missing}"


@pytest.mark.parametrize("package_dir", PACKAGE_DIRS, ids=lambda p: p.name)
def test_package_xml_declares_nothing_its_modules_do_not_import(package_dir):
    stale = sorted(declared_run_dependencies(package_dir) - set(needed_run_dependencies(package_dir)))
    assert not stale, f"{package_dir.name}/package.xml declares <exec_depend> no module imports: {stale}"


def _run(tool: str, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(BIN / tool), *args], cwd=REPO, capture_output=True, text=True, timeout=300)


def test_layer_contracts_are_kept():
    result = _run("lint-imports", "--no-cache")
    assert result.returncode == 0, result.stdout + result.stderr


def test_no_dead_code():
    result = _run("vulture")
    assert result.returncode == 0 and not result.stdout, result.stdout + result.stderr


# ----------------------------------------------------------------------------------------- sizes
#: Longest function allowed outside a per-tick hot path that says so in its docstring (issue #8).
MAX_FUNCTION_LINES = 60
#: Longest node module: a node declares from the schema, wires the contract and calls its core.
MAX_NODE_MODULE_LINES = 250


def _package_modules() -> list[Path]:
    return sorted(p for d in PACKAGE_DIRS for p in (d / d.name).rglob("*.py"))


def test_node_modules_are_adapters():
    nodes = [p for p in _package_modules() if p.name.endswith("_node.py")]
    assert len(nodes) == 5, nodes
    long = {
        str(p.relative_to(REPO)): n
        for p in nodes
        if (n := len(p.read_text().splitlines())) > MAX_NODE_MODULE_LINES
    }
    assert not long, f"node modules over {MAX_NODE_MODULE_LINES} lines: {long}"


def test_no_long_function_outside_a_justified_hot_path():
    long = []
    for path in _package_modules():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                lines = node.end_lineno - node.lineno + 1
                doc = (ast.get_docstring(node) or "").lower()
                if lines > MAX_FUNCTION_LINES and "per-tick hot path" not in doc:
                    long.append(f"{path.relative_to(REPO)}:{node.lineno} {node.name} ({lines} lines)")
    assert not long, "functions over 60 lines without a per-tick hot-path justification:\n" + "\n".join(long)
