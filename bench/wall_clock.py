"""Wall-clock mode on this machine: deadline misses and the longest silence of an axis, with and without
SCHED_RR for the plant and servos, alternated run by run.

Runs ``GraphRunner`` (what `cnc run --clock wall` runs) on the circle ``--runs`` times per arm, the arms
alternated so that the machine's drift falls on both; for each run the deadline misses, the longest time
an axis went without a newer command (``tick_period.longest_silence_ms_<axis>``), the contour error's
maximum, and whether the plant's command watchdog (default 100 ms) or the following-error limit
stopped it. Writes ``bench/results/wall_clock.json`` (cited in the README, "Wall-clock mode").

    .venv/bin/python bench/wall_clock.py [--runs 8]
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time
from pathlib import Path

from cnc_bringup.graph import GraphError, GraphRunner
from cnc_core.config import load_config

RESULTS = Path(__file__).resolve().parent / "results"
DOMAIN = 47


def one_run(realtime: bool) -> dict:
    """One wall-clock circle; its figures, or the line that stopped it."""
    GraphRunner.REALTIME_PRIORITY = 10 if realtime else 0
    runner = GraphRunner(
        load_config(), "circle", "zpetc+ppc+dc+ffric", clock_mode="wall", progress=False, domain_id=DOMAIN
    )
    try:
        summary = runner.run().summary
    except GraphError as exc:
        return {"realtime": realtime, "stopped": str(exc).splitlines()[0]}
    finally:
        runner.stop_all()
    period = summary["tick_period"]
    return {
        "realtime": realtime,
        "realtime_scheduling": summary["realtime_scheduling"],
        "deadline_misses": period["deadline_misses"],
        "longest_silence_ms": max(period["longest_silence_ms_x"], period["longest_silence_ms_y"]),
        "max_period_ms": period["max_ms"],
        "contour_error_max_um": summary["contour_error_um"]["max"],
        "fault": summary.get("fault"),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=8, help="runs per arm")
    args = parser.parse_args()
    runs = []
    for i in range(args.runs):
        for realtime in (i % 2 == 0, i % 2 == 1):  # which arm goes first alternates too
            runs.append(one_run(realtime))
            print(json.dumps(runs[-1]), flush=True)
    arms = {}
    for realtime in (True, False):
        mine = [r for r in runs if r["realtime"] is realtime]
        done = [r for r in mine if "stopped" not in r]
        arms["sched_rr" if realtime else "default_policy"] = {
            "runs": len(mine),
            "stopped": [r["stopped"] for r in mine if "stopped" in r],
            "tripped": sum(r["fault"] is not None for r in done),
            "deadline_misses_median": statistics.median(r["deadline_misses"] for r in done) if done else None,
            "deadline_misses_range": [
                min(r["deadline_misses"] for r in done),
                max(r["deadline_misses"] for r in done),
            ]
            if done
            else None,
            "longest_silence_ms_max": max(r["longest_silence_ms"] for r in done) if done else None,
            "longest_silence_ms_median": statistics.median(r["longest_silence_ms"] for r in done)
            if done
            else None,
            "contour_error_max_um_median": statistics.median(r["contour_error_max_um"] for r in done)
            if done
            else None,
        }
    out = {
        "date": time.strftime("%Y-%m-%d"),
        "machine": platform.node(),
        "runs_per_arm": args.runs,
        "arms": arms,
        "each": runs,
    }
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "wall_clock.json").write_text(json.dumps(out, indent=2) + "\n")
    print(json.dumps(arms, indent=2))


if __name__ == "__main__":
    main()
