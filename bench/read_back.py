"""Reading a recording back: wall time and peak memory of ``read_recording`` against program length.

What ``cnc run`` does after the last tick, to report (issue #11: the runner's read-back was 0.98 GB
for the 1-minute pocket of ``bench/long_programs.py`` and 9.2 GB for the 10-minute one). Records each
pocket once with ``cnc sim --path POCKET.ngc --record FILE.mcap`` (the topics ``cnc run`` records),
then reads each file ``--repeats`` times, each in a fresh interpreter, the lengths in turn: the wall
time of ``contour_monitor.analysis.read_recording`` alone, and the process's peak resident memory
(``ru_maxrss``) above what it held before the call. With ``--base REV`` the same files are read by
that revision's ``read_recording`` too (a temporary git worktree, its sources first on PYTHONPATH),
alternated with this checkout's in every round, the order swapped each round. Prints and writes the
medians, their ratios to the 1-minute program's and, with a base, head / base, to
``results/read_back.json``.

    .venv/bin/python bench/read_back.py [--minutes 1 2 5 10] [--repeats 3] [--base REV [--base-minutes 1 2]]

``--reader replay`` measures `cnc replay`'s reading instead (``cnc_bringup.replay.read_bag``, then every
message of every topic in its play order, as the player takes them, without publishing), written to
``results/read_back_replay.json``; a base revision that kept every message in memory is read the same
way (its ``Bag.messages`` list).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from long_programs import pocket_program  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
CNC = Path(sys.executable).parent / "cnc"

#: One read in a fresh interpreter: the imports first, so that the peak counts the read alone.
_READ = (
    "import json, resource, sys, time\n"
    "from contour_monitor.analysis import read_recording\n"
    "before_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss\n"
    "start = time.perf_counter()\n"
    "rec = read_recording(sys.argv[1])\n"
    "wall_s = time.perf_counter() - start\n"
    "peak_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss\n"
    "print(json.dumps({'wall_s': wall_s, 'read_mb': (peak_kb - before_kb) / 1024, 'ticks': rec.ticks,"
    " 'messages': sum(rec.message_counts.values())}))\n"
)


#: The same for `cnc replay`: the bag read, then its messages in play order (a base revision that kept
#: them all in ``Bag.messages`` hands that list over).
_REPLAY = (
    "import json, resource, sys, time\n"
    "from cnc_bringup.replay import read_bag\n"
    "before_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss\n"
    "start = time.perf_counter()\n"
    "bag = read_bag(sys.argv[1])\n"
    "if callable(bag.messages):\n"
    "    played = sum(1 for _ in bag.messages(bag.topics))\n"
    "else:\n"
    "    played = sum(1 for _ in bag.messages)\n"
    "wall_s = time.perf_counter() - start\n"
    "peak_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss\n"
    "print(json.dumps({'wall_s': wall_s, 'read_mb': (peak_kb - before_kb) / 1024, 'ticks': None,"
    " 'messages': played}))\n"
)
READERS = {"recording": _READ, "replay": _REPLAY}


def _sources_path(root: Path) -> str:
    return os.pathsep.join(str(p) for p in sorted((root / "src").iterdir()) if p.is_dir())


def one_read(root: Path, recording: Path, reader: str = "recording") -> dict:
    """``read_recording(recording)`` (or the replay's reading) with ``root``'s sources: wall (s), peak
    above imports (MB)."""
    env = dict(os.environ, PYTHONPATH=_sources_path(root))
    out = subprocess.run(
        [sys.executable, "-c", READERS[reader], str(recording)],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(out.stdout)


def record(program: Path, recording: Path) -> None:
    subprocess.run(
        [str(CNC), "sim", "--path", str(program), "--record", str(recording)],
        check=True,
        stdout=subprocess.DEVNULL,
        timeout=3600,
    )


def _rows(runs: dict[str, list[dict]], minutes: list[float]) -> dict:
    median = statistics.median
    rows = {
        f"{m:g}": {
            "messages": runs[f"{m:g}"][0]["messages"],
            "ticks": runs[f"{m:g}"][0]["ticks"],
            "wall_s_median": median(r["wall_s"] for r in runs[f"{m:g}"]),
            "read_mb_median": median(r["read_mb"] for r in runs[f"{m:g}"]),
        }
        for m in minutes
    }
    first = rows[f"{minutes[0]:g}"]
    for row in rows.values():
        row["wall_ratio"] = row["wall_s_median"] / first["wall_s_median"]
        row["memory_ratio"] = row["read_mb_median"] / first["read_mb_median"]
        row["bytes_per_message"] = row["read_mb_median"] * 2**20 / row["messages"]
    return rows


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--minutes", type=float, nargs="+", default=[1.0, 2.0, 5.0, 10.0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--base", default=None, help="a revision to read the same files beside")
    parser.add_argument(
        "--base-minutes", type=float, nargs="+", default=None, help="the lengths the base reads (all)"
    )
    parser.add_argument("--reader", choices=sorted(READERS), default="recording")
    parser.add_argument("--output", type=Path, default=None, help="default: results/read_back[_replay].json")
    args = parser.parse_args()
    if args.output is None:
        suffix = "" if args.reader == "recording" else f"_{args.reader}"
        args.output = REPO / "bench" / "results" / f"read_back{suffix}.json"
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        sides = {"head": REPO}
        if args.base:
            base_root = tmp / "base"
            subprocess.run(
                ["git", "-C", str(REPO), "worktree", "add", "-q", "--detach", str(base_root), args.base],
                check=True,
            )
            sides["base"] = base_root
        try:
            recordings = {}
            for m in args.minutes:
                program = tmp / f"pocket_{m:g}min.ngc"
                program.write_text(pocket_program(m))
                recordings[m] = tmp / f"pocket_{m:g}min.mcap"
                record(program, recordings[m])
                print(f"recorded {m:g} min: {recordings[m].stat().st_size / 2**20:.0f} MB", file=sys.stderr)
            base_minutes = args.base_minutes or args.minutes
            runs = {side: {f"{m:g}": [] for m in args.minutes} for side in sides}
            for round_ in range(args.repeats):
                order = list(sides) if round_ % 2 == 0 else list(sides)[::-1]
                for m in args.minutes:
                    for side in order:
                        if side == "base" and m not in base_minutes:
                            continue
                        runs[side][f"{m:g}"].append(one_read(sides[side], recordings[m], args.reader))
                        print(
                            f"{side} {m:g} min: {json.dumps(runs[side][f'{m:g}'][-1])}",
                            file=sys.stderr,
                            flush=True,
                        )
            sizes = {f"{m:g}": recordings[m].stat().st_size / 2**20 for m in args.minutes}
        finally:
            if args.base:
                subprocess.run(
                    ["git", "-C", str(REPO), "worktree", "remove", "--force", str(base_root)], check=True
                )
    report = {
        "benchmark": "read_back",
        "command": {
            "recording": "read_recording(FILE)",
            "replay": "cnc_bringup.replay.read_bag(FILE), then every message in play order",
        }[args.reader]
        + " of cnc sim --path POCKET.ngc --record FILE",
        "base": args.base,
        "repeats": args.repeats,
        "load_average": os.getloadavg(),
        "recording_mb": sizes,
        "sides": {
            side: _rows(runs[side], base_minutes if side == "base" else args.minutes) for side in sides
        },
    }
    if args.base:
        report["head_over_base"] = {
            m: {
                "wall": report["sides"]["head"][m]["wall_s_median"]
                / report["sides"]["base"][m]["wall_s_median"],
                "memory": report["sides"]["head"][m]["read_mb_median"]
                / report["sides"]["base"][m]["read_mb_median"],
            }
            for m in report["sides"]["base"]
        }
    args.output.write_text(json.dumps(report, indent=1))
    print(json.dumps(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
