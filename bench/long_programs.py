"""Long programs: wall time and peak memory of ``cnc sim`` against program length (issue #11, point 4).

Writes a pocket of concentric full circles (G2, I-words) joined by short G1 steps, cut at a feed that
makes the program last about 1, 2, 5 and 10 minutes of machine time, and runs ``cnc sim --json`` on each
as a new process, ``--repeats`` times in turn (the lengths alternate, so that the machine's drift over
the run touches every length alike). From each run: the wall time of the whole command and the peak
resident memory (``ru_maxrss`` of the child). Prints and writes the medians, and their ratios to the
1-minute program's, to ``results/long_programs.json``.

    .venv/bin/python bench/long_programs.py [--minutes 1 2 5 10] [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
CNC = Path(sys.executable).parent / "cnc"
FEED_MM_MIN = 3000.0  #: 50 mm/s, well inside the machine's feed and acceleration limits
RADII_MM = (2.0, 4.0, 6.0, 8.0, 10.0)


def pocket_program(minutes: float) -> str:
    """A pocket of concentric circles, repeated until the cutting path lasts about ``minutes``."""
    one_pass_mm = sum(2.0 * math.pi * r for r in RADII_MM) + (RADII_MM[-1] - RADII_MM[0])
    passes = max(1, round(minutes * 60.0 * FEED_MM_MIN / 60.0 / one_pass_mm))
    lines = [
        "%",
        "(long pocket for bench/long_programs.py)",
        "G21 G90 G17",
        f"G1 X{RADII_MM[0]:.3f} Y0 F{FEED_MM_MIN:g}",
    ]
    for _ in range(passes):
        for i, r in enumerate(RADII_MM):
            if i:
                lines.append(f"G1 X{r:.3f} Y0")
            lines.append(f"G2 X{r:.3f} Y0 I{-r:.3f} J0")
        lines.append(f"G1 X{RADII_MM[0]:.3f} Y0")
    lines += ["M2", "%"]
    return "\n".join(lines) + "\n"


#: Run in a fresh interpreter per run: the command's wall time and its peak resident memory alone
#: (``ru_maxrss`` of RUSAGE_CHILDREN is the largest child of a process's whole life).
_MEASURE = (
    "import json, resource, subprocess, sys, time\n"
    "start = time.monotonic()\n"
    "out = subprocess.run(sys.argv[1:], capture_output=True, text=True)\n"
    "wall_s = time.monotonic() - start\n"
    "peak_kb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss\n"
    "print(json.dumps({'code': out.returncode, 'wall_s': wall_s, 'peak_kb': peak_kb, 'stdout': out.stdout,"
    " 'stderr': out.stderr}))\n"
)


def one_run(path: Path) -> dict:
    """``cnc sim --path PATH --json``: wall time (s), peak resident memory (MB), simulated time (s)."""
    measured = subprocess.run(
        [sys.executable, "-c", _MEASURE, str(CNC), "sim", "--path", str(path), "--json"],
        capture_output=True,
        text=True,
        check=True,
    )
    run = json.loads(measured.stdout)
    if run["code"] != 0:
        raise SystemExit(f"cnc sim {path} exited {run['code']}: {run['stderr'].strip()}")
    summary = json.loads(run["stdout"])
    return {
        "wall_s": run["wall_s"],
        "peak_rss_mb": run["peak_kb"] / 1024.0,
        "sim_s": summary["ticks"] * summary["sample_period_s"],
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--minutes", type=float, nargs="+", default=[1.0, 2.0, 5.0, 10.0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--output", type=Path, default=REPO / "bench" / "results" / "long_programs.json")
    args = parser.parse_args()
    runs: dict[float, list[dict]] = {m: [] for m in args.minutes}
    with tempfile.TemporaryDirectory() as tmp:
        files = {m: Path(tmp) / f"pocket_{m:g}min.ngc" for m in args.minutes}
        for m, path in files.items():
            path.write_text(pocket_program(m))
        for _ in range(args.repeats):
            for m in args.minutes:
                runs[m].append(one_run(files[m]))
    rows = {
        f"{m:g}": {
            "sim_s": runs[m][0]["sim_s"],
            "wall_s_median": statistics.median(r["wall_s"] for r in runs[m]),
            "peak_rss_mb_median": statistics.median(r["peak_rss_mb"] for r in runs[m]),
        }
        for m in args.minutes
    }
    first = rows[f"{args.minutes[0]:g}"]
    for row in rows.values():
        row["wall_ratio"] = row["wall_s_median"] / first["wall_s_median"]
        row["memory_ratio"] = row["peak_rss_mb_median"] / first["peak_rss_mb_median"]
    report = {
        "benchmark": "long_programs",
        "command": "cnc sim --path POCKET.ngc --json",
        "feed_mm_min": FEED_MM_MIN,
        "repeats": args.repeats,
        "load_average": os.getloadavg(),
        "programs": rows,
    }
    args.output.write_text(json.dumps(report, indent=1))
    print(json.dumps(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
