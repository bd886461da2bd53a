"""Speed of the in-process engine: simulated seconds per wall second, Python and compiled kernels.

Runs the circle (and the diamond) with each strategy ``--repeats`` times in one process, alternating
the Python tick loop (the nodes' code, the reference) and the compiled one (numba: the same bits,
``tests/test_kernels.py``), and reports the median real-time factor (sim_s / wall_s of
``Engine.run()``, the metrics included) of each side and their ratio, so that figures taken on a noisy
machine compare side by side. It also measures, in new processes on an empty numba cache, what the
first compiled run costs: compiling (cold), then loading the cache (warm). Writes
``bench/results/engine_speed.json`` (cited in the README).

    .venv/bin/python bench/engine_speed.py [--repeats 7] [--output bench/results/engine_speed.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from cnc_bringup.engine import Engine
from cnc_core.config import load_config

STRATEGIES = ("ppc", "ppc+dc", "zpetc+ppc+dc", "zpetc+ppc+dc+ffric")
KERNELS = ("python", "compiled")

#: A new process's first compiled run of the circle: import, then the run (compiling or loading).
_FIRST_RUN = """
import json, time
t0 = time.perf_counter()
from cnc_bringup.engine import Engine
from cnc_core.config import load_config
import cnc_bringup.compiled_engine, contour_monitor.kernels
engine = Engine(load_config(), "circle", "zpetc+ppc+dc+ffric")
t1 = time.perf_counter()
engine.run("compiled")
t2 = time.perf_counter()
print(json.dumps({"import_s": t1 - t0, "first_run_s": t2 - t1}))
"""


def first_runs() -> dict:
    """The first compiled run of a new process on an empty numba cache (it compiles), then of a second
    process on the cache the first wrote (it loads)."""
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        runs = [
            json.loads(
                subprocess.run(
                    [sys.executable, "-c", _FIRST_RUN], env=env, capture_output=True, text=True, check=True
                ).stdout
            )
            for _ in range(2)
        ]
    return {"cold_cache": runs[0], "warm_cache": runs[1]}


def measure(repeats: int, paths: tuple[str, ...]) -> dict:
    config = load_config()
    Engine(config, "diamond", "ppc").run("compiled")  # load (or compile) the kernels before the clock
    rows = {}
    for path in paths:
        for strategy in STRATEGIES:
            rtf: dict[str, list[float]] = {k: [] for k in KERNELS}
            for seed in range(repeats):
                for kernels in KERNELS:
                    engine = Engine(config, path, strategy, seed=seed)
                    t0 = time.perf_counter()
                    result = engine.run(kernels)
                    wall = time.perf_counter() - t0
                    rtf[kernels].append(result.ticks * result.sample_period_s / wall)
            medians = {k: statistics.median(v) for k, v in rtf.items()}
            rows[f"{path} {strategy}"] = {
                "ticks": result.ticks,
                **{f"{k}_rtf_median": medians[k] for k in KERNELS},
                **{f"{k}_rtf_range": [min(v), max(v)] for k, v in rtf.items()},
                "compiled_over_python": medians["compiled"] / medians["python"],
                "compiled_us_per_tick": 1e6 / (medians["compiled"] * 1e3),
            }
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--path", action="append", default=None, help="circle, diamond (default both)")
    parser.add_argument(
        "--output", type=Path, default=Path(__file__).parent / "results" / "engine_speed.json"
    )
    parser.add_argument("--no-first-run", action="store_true", help="skip the first-run measurement")
    args = parser.parse_args()
    report = {
        "benchmark": "engine_speed",
        "repeats": args.repeats,
        "note": "rtf = simulated s (whole run, rests and metrics included) per wall s of Engine.run(), "
        "one core; python and compiled alternated run by run",
        "machine": {
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
            "processor": platform.machine(),
            "load": list(os.getloadavg()),
        },
        "runs": measure(args.repeats, tuple(args.path or ("circle", "diamond"))),
    }
    if not args.no_first_run:
        report["first_compiled_run"] = first_runs()
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(report, indent=2) + "\n")
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
