"""Real-time factor of the whole node graph against the floor set by the middleware, in one run.

Alternates, ``--repeats`` times: one `cnc run` of the paper's circle (every node its own process,
recorder and monitor included, lockstep), one `cnc run --compose` of the same (every node in one
process, on one thread) and one run of ``middleware_floor.py`` (the same plant/servo message pattern
with no computation). Reports the medians and their ratios, with each mode's start-up and shut-down, and
writes them to ``bench/results/graph_rtf.json`` (cited in the README). Alternating keeps a slow spell of
the machine from landing on one side only.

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
    graph, composed, floor, cpu, composed_cpu = [], [], [], [], []
    stages: dict[str, list[tuple[float, float]]] = {"process_per_node": [], "composed": []}
    base = 110 + os.getpid() % 30
    for i in range(args.repeats):
        modes = (("process_per_node", graph, cpu, 0), ("composed", composed, composed_cpu, 1))
        for mode, rtfs, cpus, offset in modes:
            options = {"seed": i, "progress": False, "domain_id": base + 3 * i + offset}
            runner = GraphRunner(config, "circle", STRATEGY, compose=mode == "composed", **options)
            summary = runner.run().summary
            rtfs.append(summary["rtf"])
            cpus.append(summary["cpu_us_per_tick"])
            stages[mode].append((summary["startup_s"], summary["shutdown_s"]))
        env = dict(os.environ, ROS_DOMAIN_ID=str(base + 3 * i + 2), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
        wall = middleware_floor.one_repeat(args.floor_ticks, env, 20.0)
        floor.append(args.floor_ticks * middleware_floor.PERIOD_NS * 1e-9 / wall)
        print(
            f"repeat {i}: graph {graph[-1]:.3f}x, composed {composed[-1]:.3f}x, floor {floor[-1]:.3f}x",
            file=sys.stderr,
        )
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
        "composed_rtf": composed,
        "composed_rtf_median": statistics.median(composed),
        "composed_over_graph_median_per_repeat": statistics.median(
            c / g for c, g in zip(composed, graph, strict=True)
        ),
        "composed_cpu_us_per_tick_median": statistics.median(c["composed"] for c in composed_cpu),
        "startup_s_median": {m: statistics.median(s for s, _ in v) for m, v in stages.items()},
        "shutdown_s_median": {m: statistics.median(s for _, s in v) for m, v in stages.items()},
        "machine": {"cpus": os.cpu_count()},
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(report, indent=2) + "\n")
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
