"""Checks of the command line and the environment made before any node starts.

A bad seed, ``ROS_DOMAIN_ID``, ``RMW_IMPLEMENTATION`` or recording path would otherwise surface seconds
later as a node's traceback, or as FastDDS's own message on stdout; each is refused here with one line.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Mapping
from pathlib import Path

from cnc_core.parameters import RUN_PARAMETERS

# FastDDS's ports are 7400 + 250 * domain + offsets: from domain 233 on they pass 65535.
MAX_DOMAIN_ID = 232


class InputError(ValueError):
    """An argument or environment variable that cannot be used; ``str()`` is the one-line reason."""


def check_seed(seed: int) -> int:
    """``seed`` if the plant accepts it (its ``seed`` parameter's range), else :class:`InputError`."""
    problem = RUN_PARAMETERS["plant"]["seed"].check(seed)
    if problem:
        raise InputError(f"--seed: {problem}")
    return seed


def domain_id(environ: Mapping[str, str] = os.environ) -> int | None:
    """``ROS_DOMAIN_ID`` as an integer in [0, 232], None when unset or empty, else :class:`InputError`."""
    text = environ.get("ROS_DOMAIN_ID", "").strip()
    if not text:
        return None
    if not text.isascii() or not text.isdigit() or int(text) > MAX_DOMAIN_ID:
        raise InputError(
            f"ROS_DOMAIN_ID={text!r}: expected an integer in [0, {MAX_DOMAIN_ID}] (FastDDS's ports end there)"
        )
    return int(text)


def installed_rmw_implementations() -> list[str]:
    """The RMW implementations in the ament index of this Python's prefix and of ``AMENT_PREFIX_PATH``."""
    prefixes = [sys.prefix, *os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)]
    names: set[str] = set()
    for prefix in filter(None, prefixes):
        index = Path(prefix) / "share" / "ament_index" / "resource_index" / "rmw_typesupport"
        if index.is_dir():
            names.update(p.name for p in index.iterdir() if p.name.startswith("rmw_"))
    names.discard("rmw_implementation")  # the dispatcher, not an implementation
    return sorted(names)


def check_rmw(environ: Mapping[str, str] = os.environ) -> None:
    """:class:`InputError` when ``RMW_IMPLEMENTATION`` names an implementation that is not installed."""
    name = environ.get("RMW_IMPLEMENTATION", "").strip()
    installed = installed_rmw_implementations()
    if name and name not in installed:
        raise InputError(
            f"RMW_IMPLEMENTATION={name!r} is not installed (installed: {', '.join(installed) or 'none'})"
        )


def check_record_path(record: Path | None) -> None:
    """:class:`InputError` unless ``record`` is a new file in an existing, writable directory."""
    if record is None:
        return
    if record.exists():
        raise InputError(f"--record {record}: exists; refusing to overwrite a recording")
    parent = record.parent
    if not parent.exists():
        raise InputError(f"--record {record}: directory {parent} does not exist")
    if not parent.is_dir():
        raise InputError(f"--record {record}: {parent} is not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(f"--record {record}: directory {parent} is not writable")


def check_run_environment(record: Path | None, environ: Mapping[str, str] = os.environ) -> None:
    """Everything ``cnc run`` needs from the environment and the file system, before a node starts."""
    domain_id(environ)
    check_rmw(environ)
    check_record_path(record)


#: What :meth:`cnc_bringup.engine.Engine.run` can step the ticks with (``--kernels``). Here, not in the
#: engine, so that the CLI's parsers name them without importing NumPy.
KERNELS = ("python", "compiled", "auto")

#: From this many ticks ``"auto"`` loads the compiled kernels in a process that has not: numba's import
#: and the cache's load (0.8 s here) cost what the Python loop takes for about 25 000.
AUTO_COMPILED_MIN_TICKS = 20_000


def compiled_kernels_pay(ticks: int) -> bool:
    """Whether ``"auto"`` takes the compiled kernels for ``ticks`` ticks of work: in a process that has
    loaded them already, or from :data:`AUTO_COMPILED_MIN_TICKS` on (the engine's run, `cnc run`'s
    metrics of its recording)."""
    return "cnc_bringup.compiled_engine" in sys.modules or ticks >= AUTO_COMPILED_MIN_TICKS


#: Why a run with the cutting-force model cannot be compiled (:meth:`Engine.compiled_unsupported`).
CUTTING_NOT_COMPILED = "the cutting-force model (Section 5.2) is not compiled"


def add_kernels_argument(parser, default: str) -> None:
    """``--kernels {python,compiled,auto}`` on ``parser`` (argparse)."""
    ticks = f"{AUTO_COMPILED_MIN_TICKS:_}".replace("_", " ")
    parser.add_argument(
        "--kernels",
        choices=KERNELS,
        default=default,
        help="python: the nodes' own code (the reference); compiled: the same ticks through numba, equal "
        "to the last bit (its import and cache load cost about 0.8 s); auto: compiled where it applies "
        f"(not with --cutting) and pays (kernels already loaded, or a run of {ticks} ticks or more) "
        f"(default {default})",
    )


def check_kernels(kernels: str, cutting: bool) -> None:
    """:class:`InputError` for ``--kernels compiled`` with ``--cutting``, before any run."""
    if kernels == "compiled" and cutting:
        raise InputError(
            f"--kernels compiled: {CUTTING_NOT_COMPILED}; "
            "use --kernels auto (which runs it in Python) or python"
        )
