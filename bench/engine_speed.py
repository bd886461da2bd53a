"""Speed of the in-process engine: simulated seconds per wall second for the paper's circle.

Runs the circle with each strategy ``--repeats`` times in one process and reports the median real-time
factor (sim_s / wall_s) and the median cost per tick, so that figures taken on a noisy machine can be
compared side by side. Writes the figures to ``bench/results/engine_speed.json`` (cited in the README).

    .venv/bin/python bench/engine_speed.py [--repeats 7] [--output bench/results/engine_speed.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

from cnc_bringup.engine import Engine
from cnc_core.config import load_config

STRATEGIES = ("ppc", "ppc+dc", "zpetc+ppc+dc", "zpetc+ppc+dc+ffric")


def measure(repeats: int) -> dict:
    config = load_config()
    rows = {}
    for strategy in STRATEGIES:
        rtf, per_tick, motion_rtf = [], [], []
        for seed in range(repeats):
            engine = Engine(config, "circle", strategy, seed=seed)
            t0 = time.perf_counter()
            result = engine.run()
            wall = time.perf_counter() - t0
            sim = result.ticks * result.sample_period_s
            rtf.append(sim / wall)
            per_tick.append(wall / result.ticks * 1e6)
            motion_rtf.append(result.summary()["duration_s"] / wall)
        rows[strategy] = {
            "ticks": result.ticks,
            "rtf_median": statistics.median(rtf),
            "rtf_min": min(rtf),
            "rtf_max": max(rtf),
            "us_per_tick_median": statistics.median(per_tick),
        }
    return {
        "benchmark": "engine_speed",
        "path": "circle",
        "repeats": repeats,
        "note": "rtf = simulated s (whole run, rests included) per wall s of Engine.run(), one core",
        "machine": {
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
            "processor": platform.machine(),
        },
        "strategies": rows,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument(
        "--output", type=Path, default=Path(__file__).parent / "results" / "engine_speed.json"
    )
    args = parser.parse_args()
    report = measure(args.repeats)
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(report, indent=2) + "\n")
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
