"""`cnc run` of the circle from the shell, launch to exit, against issue #11's bound.

Runs ``cnc run --path circle --json`` ``--repeats`` times as a new process and reports, per run and as
medians: the whole command's wall time (launch to exit, as a user sees it), and the run's own
``startup_s``, ``wall_s`` (the ticks), ``shutdown_s`` and ``node_stop_s``. Issue #11 bounds the whole
command by ``2 * wall_s + 3`` s. With ``--base REV`` it also runs REV from a temporary git worktree,
alternating the two sides and swapping the order every round (``bench/startup.py``), so that a slow
spell of this shared machine does not land on one side only. Each run has a ROS domain of its own
(220 + round). ``--compose`` adds a third side, head's ``cnc run --compose`` (every node in one
process). Writes ``bench/results/run_end_to_end.json`` (cited in the README, "Node graph").

    .venv/bin/python bench/run_end_to_end.py [--repeats 7] [--base REV] [--compose]
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

from startup import side_by_side_parser, sides_with_base, sources_env

CNC = Path(sys.executable).parent / "cnc"
FIELDS = ("startup_s", "wall_s", "shutdown_s")


def run_once(root: Path, domain_id: int, options: tuple[str, ...] = ()) -> dict:
    """One `cnc run` of the circle with ``root``'s sources (and ``options``): its JSON's figures and the
    command's time."""
    env = dict(sources_env(root), ROS_DOMAIN_ID=str(domain_id))
    t0 = time.perf_counter()
    done = subprocess.run(
        [str(CNC), "run", "--no-progress", "--path", "circle", "--json", *options],
        cwd=root,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    end_to_end_s = time.perf_counter() - t0
    if done.returncode != 0:
        return {"exit": done.returncode, "end_to_end_s": end_to_end_s, "stderr": done.stderr[-2000:]}
    summary = json.loads(done.stdout)
    row = {"exit": 0, "end_to_end_s": end_to_end_s, **{f: summary[f] for f in FIELDS}}
    row["bound_s"] = 2 * summary["wall_s"] + 3.0
    row["node_stop_s"] = summary.get("node_stop_s")
    return row


def summarize(rows: list[dict]) -> dict:
    good = [r for r in rows if r["exit"] == 0]
    out = {"runs": len(rows), "failed": len(rows) - len(good)}
    for f in ("end_to_end_s", *FIELDS, "bound_s"):
        out[f"{f}_median"] = statistics.median(r[f] for r in good) if good else None
    out["within_bound"] = sum(r["end_to_end_s"] <= r["bound_s"] for r in good)
    return out


def main() -> None:
    parser = side_by_side_parser(__doc__, "run_end_to_end.json")
    parser.add_argument("--compose", action="store_true", help="also head's cnc run --compose")
    args = parser.parse_args()
    with sides_with_base(args.base) as roots:
        sides = {side: (root, ()) for side, root in roots.items()}
        if args.compose:
            sides["head --compose"] = (roots["head"], ("--compose",))
        rows: dict[str, list[dict]] = {side: [] for side in sides}
        for root, options in sides.values():  # warm: the design cache, the OS's file cache, .pyc files
            run_once(root, 220, options)
        order = list(sides)
        for round_ in range(args.repeats):
            for side in order if round_ % 2 == 0 else order[::-1]:
                root, options = sides[side]
                row = run_once(root, 220 + round_ % 10, options)
                rows[side].append(row)
                print(side, json.dumps(row), file=sys.stderr, flush=True)
    result = {
        "benchmark": "run_end_to_end",
        "command": "cnc run --no-progress --path circle --json",
        "repeats": args.repeats,
        "note": "bound_s = 2 * wall_s + 3 (issue #11); end_to_end_s from launch to exit of the command",
        "load_average": os.getloadavg(),
        "sides": {side: {"summary": summarize(r), "runs": r} for side, r in rows.items()},
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps({side: v["summary"] for side, v in result["sides"].items()}, indent=1))


if __name__ == "__main__":
    main()
