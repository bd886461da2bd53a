"""Real-time factor of the whole node graph against the floor set by the middleware, in one run.

Alternates, ``--repeats`` times: one `cnc run` of the paper's circle (every node its own process,
recorder and monitor included, lockstep) and one run of ``middleware_floor.py`` (the same plant/servo
message pattern with no computation). Reports the medians and their ratio, and writes them to
``bench/results/graph_rtf.json`` (cited in the README). Alternating keeps a slow spell of the machine
from landing on one side only.

    .venv/bin/python bench/graph_rtf.py [--repeats 5]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import middleware_floor  # noqa: E402

from cnc_bringup.graph import GraphRunner  # noqa: E402
from cnc_core.config import load_config  # noqa: E402

STRATEGY = "zpetc+ppc+dc+ffric"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--floor-ticks", type=int, default=3000)
    parser.add_argument("--output", type=Path, default=Path(__file__).parent / "results" / "graph_rtf.json")
    args = parser.parse_args()
    config = load_config()
    graph, floor, cpu = [], [], []
    base = 150 + os.getpid() % 40
    for i in range(args.repeats):
        runner = GraphRunner(config, "circle", STRATEGY, seed=i, progress=False, domain_id=base + 2 * i)
        summary = runner.run().summary
        graph.append(summary["rtf"])
        cpu.append(summary["cpu_us_per_tick"])
        env = dict(os.environ, ROS_DOMAIN_ID=str(base + 2 * i + 1), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
        wall = middleware_floor.one_repeat(args.floor_ticks, env, 20.0)
        floor.append(args.floor_ticks * middleware_floor.PERIOD_NS * 1e-9 / wall)
        print(f"repeat {i}: graph {graph[-1]:.3f}x, floor {floor[-1]:.3f}x", file=sys.stderr)
    report = {
        "benchmark": "graph_rtf",
        "path": "circle",
        "strategy": STRATEGY,
        "repeats": args.repeats,
        "graph_rtf": graph,
        "floor_rtf": floor,
        "graph_rtf_median": statistics.median(graph),
        "floor_rtf_median": statistics.median(floor),
        "ratio_of_medians": statistics.median(graph) / statistics.median(floor),
        "cpu_us_per_tick_median": {node: statistics.median(c[node] for c in cpu) for node in cpu[0]},
        "machine": {"cpus": os.cpu_count()},
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(report, indent=2) + "\n")
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
