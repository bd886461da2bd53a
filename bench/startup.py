"""Start-up of the `cnc` command from the shell: `cnc --help` and `cnc sim` of the circle.

Runs each command ``--repeats`` times as a new process (the servo designs' cache warm: one untimed run
first) and reports the median wall time and the median CPU time (user + system) of each. With ``--base
REV`` it also checks REV out into a temporary git worktree and alternates the two sides, the order
swapped every round, each side with its own sources first on PYTHONPATH (as bench/compare_revisions.py
does), so that a slow spell of this shared machine does not land on one side only. Writes
``bench/results/startup.json`` (cited in the README, "Sweeps").

    .venv/bin/python bench/startup.py [--repeats 7] [--base REV]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
CNC = Path(sys.executable).parent / "cnc"
COMMANDS = {
    "cnc --help": ["--help"],
    "cnc sim --path circle": ["sim", "--path", "circle"],
    "cnc sim --json --path diamond --cutting": ["sim", "--json", "--path", "diamond", "--cutting"],
}


def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def time_once(root: Path, argv: list[str]) -> tuple[float, float]:
    """(wall s, CPU s) of one ``cnc`` process running ``root``'s sources."""
    env = sources_env(root)
    cpu0, t0 = _children_cpu_s(), time.perf_counter()
    subprocess.run([str(CNC), *argv], cwd=root, env=env, check=True, stdout=subprocess.DEVNULL, timeout=300)
    return time.perf_counter() - t0, _children_cpu_s() - cpu0


def measure(sides: dict[str, Path], repeats: int) -> dict:
    samples = {side: {name: [] for name in COMMANDS} for side in sides}
    for root in sides.values():  # warm: the design cache, the OS's file cache, .pyc files
        for argv in COMMANDS.values():
            time_once(root, argv)
    order = list(sides)
    for round_ in range(repeats):
        for side in order if round_ % 2 == 0 else order[::-1]:
            for name, argv in COMMANDS.items():
                samples[side][name].append(time_once(sides[side], argv))
    return {
        side: {
            name: {
                "wall_s_median": statistics.median(w for w, _ in runs),
                "wall_s_min": min(w for w, _ in runs),
                "cpu_s_median": statistics.median(c for _, c in runs),
            }
            for name, runs in per.items()
        }
        for side, per in samples.items()
    }


@contextlib.contextmanager
def sides_with_base(base_rev: str | None) -> Iterator[dict[str, Path]]:
    """``{"head": REPO}``, and ``{"base REV": worktree}`` beside it for ``base_rev`` (a temporary git
    worktree, removed on exit)."""
    with tempfile.TemporaryDirectory() as tmp:
        sides = {"head": REPO}
        if base_rev is None:
            yield sides
            return
        base = Path(tmp) / "base"
        add = ["git", "worktree", "add", "--detach", "--quiet", str(base), base_rev]
        subprocess.run(add, cwd=REPO, check=True)
        sides[f"base {base_rev}"] = base
        try:
            yield sides
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(base)], cwd=REPO, check=True)


def sources_env(root: Path) -> dict[str, str]:
    """The environment that runs ``root``'s sources (its packages first on PYTHONPATH)."""
    return dict(os.environ, PYTHONPATH=os.pathsep.join(str(p) for p in sorted((root / "src").iterdir())))


def side_by_side_parser(doc: str, result_name: str) -> argparse.ArgumentParser:
    """The options of a benchmark that alternates head with ``--base REV``: ``--repeats``, ``--base``
    and ``--output`` (default ``bench/results/<result_name>``)."""
    parser = argparse.ArgumentParser(description=doc.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--base", default=None, help="also measure this revision, alternately")
    parser.add_argument("--output", type=Path, default=REPO / "bench" / "results" / result_name)
    return parser


def main() -> None:
    args = side_by_side_parser(__doc__, "startup.json").parse_args()
    with sides_with_base(args.base) as sides:
        figures = measure(sides, args.repeats)
    result = {
        "benchmark": "startup",
        "repeats": args.repeats,
        "note": "each command a new process from the shell, the design cache warm; CPU = user + system",
        "load_average": os.getloadavg(),
        "sides": figures,
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
