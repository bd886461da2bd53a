"""Long programs: wall time and peak memory of ``cnc sim`` against program length (issue #11, point 4).

Writes a pocket of concentric full circles (G2, I-words) joined by short G1 steps, cut at a feed that
makes the program last about 1, 2, 5 and 10 minutes of machine time, and runs ``cnc sim --json`` on each
as a new process, ``--repeats`` times in turn (the lengths alternate, so that the machine's drift over
the run touches every length alike). From each run: the wall time of the whole command and the peak
resident memory (``ru_maxrss`` of the child). Prints and writes the medians, and their ratios to the
1-minute program's, to ``results/long_programs.json``.

``--graph`` runs ``cnc run --record FILE --json`` instead (``--compose`` with ``--graph``: composed), and
takes from each run's report the peak resident memory of every node (``peak_rss_mb``: the recorder's
shows whether the bag is streamed to disk), the ticks' wall time and the whole command's; it writes
``results/long_programs_graph.json`` (``long_programs_composed.json``).

    .venv/bin/python bench/long_programs.py [--minutes 1 2 5 10] [--repeats 3] [--graph [--compose]]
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
    run, summary = _measured([str(CNC), "sim", "--path", str(path), "--json"])
    return {
        "wall_s": run["wall_s"],
        "peak_rss_mb": run["peak_kb"] / 1024.0,
        "sim_s": summary["ticks"] * summary["sample_period_s"],
    }


def one_graph_run(path: Path, compose: bool) -> dict:
    """``cnc run --path PATH --record FILE --json``: the command's wall time (s), the ticks' (``wall_s``),
    each node's peak resident memory (MB), simulated time (s). The recording is deleted afterwards."""
    record = path.with_suffix(".mcap")
    command = [str(CNC), "run", "--path", str(path), "--record", str(record), "--json", "--no-progress"]
    run, summary = _measured(command + ["--compose"] * compose)
    bag_mb = record.stat().st_size / 2**20
    record.unlink()
    return {
        "wall_s": run["wall_s"],
        "ticks_wall_s": summary["wall_s"],
        "peak_rss_mb": summary["peak_rss_mb"],
        "largest_process_peak_rss_mb": run["peak_kb"] / 1024.0,  # the runner's analysis, in practice
        "recording_mb": bag_mb,
        "sim_s": summary["sim_s"],
    }


def _measured(command: list[str]) -> tuple[dict, dict]:
    measured = subprocess.run(
        [sys.executable, "-c", _MEASURE, *command], capture_output=True, text=True, check=True
    )
    run = json.loads(measured.stdout)
    if run["code"] != 0:
        raise SystemExit(f"{' '.join(command)} exited {run['code']}: {run['stderr'].strip()}")
    return run, json.loads(run["stdout"])


def _alternated_runs(minutes: list[float], repeats: int, run) -> dict[float, list[dict]]:
    """``run(path)`` of each length's pocket program, the lengths in turn, ``repeats`` times."""
    runs: dict[float, list[dict]] = {m: [] for m in minutes}
    with tempfile.TemporaryDirectory() as tmp:
        files = {m: Path(tmp) / f"pocket_{m:g}min.ngc" for m in minutes}
        for m, path in files.items():
            path.write_text(pocket_program(m))
        for _ in range(repeats):
            for m in minutes:
                runs[m].append(run(files[m]))
                print(f"{m:g} min: {json.dumps(runs[m][-1])}", file=sys.stderr, flush=True)
    return runs


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--minutes", type=float, nargs="+", default=[1.0, 2.0, 5.0, 10.0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--graph", action="store_true", help="cnc run --record, not cnc sim")
    parser.add_argument("--compose", action="store_true", help="with --graph: cnc run --compose")
    parser.add_argument("--output", type=Path, default=None)
    args = parser.parse_args()
    if args.graph:
        return graph_main(args)
    output = args.output or REPO / "bench" / "results" / "long_programs.json"
    runs = _alternated_runs(args.minutes, args.repeats, one_run)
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
    output.write_text(json.dumps(report, indent=1))
    print(json.dumps(report))
    return 0


def graph_main(args: argparse.Namespace) -> int:
    """``--graph``: each length through ``cnc run --record``, medians per node and their ratios."""
    runs = _alternated_runs(args.minutes, args.repeats, lambda path: one_graph_run(path, args.compose))
    median = statistics.median
    rows = {}
    for m in args.minutes:
        nodes = runs[m][0]["peak_rss_mb"]
        rows[f"{m:g}"] = {
            "sim_s": runs[m][0]["sim_s"],
            "wall_s_median": median(r["wall_s"] for r in runs[m]),
            "ticks_wall_s_median": median(r["ticks_wall_s"] for r in runs[m]),
            "recording_mb_median": median(r["recording_mb"] for r in runs[m]),
            "largest_process_peak_rss_mb_median": median(r["largest_process_peak_rss_mb"] for r in runs[m]),
            "peak_rss_mb_median": {n: median(r["peak_rss_mb"][n] for r in runs[m]) for n in nodes},
        }
    first = rows[f"{args.minutes[0]:g}"]
    for row in rows.values():
        row["wall_ratio"] = row["wall_s_median"] / first["wall_s_median"]
        row["memory_ratio"] = {
            n: mb / first["peak_rss_mb_median"][n] for n, mb in row["peak_rss_mb_median"].items()
        }
    name = "long_programs_composed.json" if args.compose else "long_programs_graph.json"
    report = {
        "benchmark": "long_programs",
        "command": "cnc run --path POCKET.ngc --record FILE --json" + " --compose" * args.compose,
        "feed_mm_min": FEED_MM_MIN,
        "repeats": args.repeats,
        "load_average": os.getloadavg(),
        "programs": rows,
    }
    (args.output or REPO / "bench" / "results" / name).write_text(json.dumps(report, indent=1))
    print(json.dumps(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
