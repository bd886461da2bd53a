"""This checkout against an earlier revision, side by side in one run: engine speed and the graph's RTF.

Checks the base revision out into a temporary git worktree and alternates, ``--rounds`` times, the two
sides (the order swapped every round, so that a slow spell of the machine does not land on one side
only): each side runs its own ``bench/engine_speed.py`` and ``bench/graph_rtf.py`` (one graph run
beside one middleware-floor run), with its own sources first on PYTHONPATH, so that its nodes, started
as the .venv's console scripts, import its own code. Reports the medians per side and the ratios head /
base, and writes them to ``bench/results/compare_<base>.json``.

    .venv/bin/python bench/compare_revisions.py --base c8df33f [--rounds 5]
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

REPO = Path(__file__).resolve().parents[1]
STRATEGY = "zpetc+ppc+dc+ffric"


def _run_json(root: Path, script: str, args: list[str], out: Path) -> dict:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(str(p) for p in sorted((root / "src").iterdir())))
    subprocess.run(
        [sys.executable, str(root / "bench" / script), *args, "--output", str(out)],
        cwd=root,
        env=env,
        check=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        timeout=900,
    )
    return json.loads(out.read_text())


def _engine_rtf(engine: dict) -> float:
    """The Python engine's circle RTF with the full strategy, from either format of engine_speed.json
    (since the compiled kernels it measures both, under ``runs``; like is compared with like)."""
    if "strategies" in engine:
        return engine["strategies"][STRATEGY]["rtf_median"]
    return engine["runs"][f"circle {STRATEGY}"]["python_rtf_median"]


def one_side(root: Path, scratch: Path) -> dict[str, float]:
    """Engine RTF (median of 3 circle runs with the full strategy), graph and floor RTF (one each)."""
    args = ["--repeats", "3"]
    if "--no-first-run" in (root / "bench" / "engine_speed.py").read_text():
        args += ["--no-first-run", "--path", "circle"]
    engine = _run_json(root, "engine_speed.py", args, scratch / "engine.json")
    graph = _run_json(root, "graph_rtf.py", ["--repeats", "1"], scratch / "graph.json")
    return {
        "engine_rtf": _engine_rtf(engine),
        "graph_rtf": graph["graph_rtf_median"],
        "floor_rtf": graph["floor_rtf_median"],
        "graph_over_floor": graph["graph_rtf_median"] / graph["floor_rtf_median"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", required=True, help="the earlier revision (commit, tag, branch)")
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    base_rev = subprocess.run(
        ["git", "rev-parse", "--short", args.base], cwd=REPO, check=True, capture_output=True, text=True
    ).stdout.strip()
    head_rev = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], cwd=REPO, check=True, capture_output=True, text=True
    ).stdout.strip()
    with tempfile.TemporaryDirectory(prefix="cnc-compare-") as tmp:
        base_root = Path(tmp) / "base"
        subprocess.run(["git", "worktree", "add", "--detach", str(base_root), base_rev], cwd=REPO, check=True)
        try:
            sides: dict[str, list[dict]] = {"base": [], "head": []}
            roots = {"base": base_root, "head": REPO}
            for r in range(args.rounds):
                for side in ("base", "head") if r % 2 == 0 else ("head", "base"):
                    sides[side].append(one_side(roots[side], Path(tmp)))
                    print(f"round {r} {side}: {sides[side][-1]}", file=sys.stderr)
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(base_root)], cwd=REPO, check=False)
    medians = {
        side: {key: statistics.median(run[key] for run in runs) for key in runs[0]}
        for side, runs in sides.items()
    }
    report = {
        "benchmark": "compare_revisions",
        "base": base_rev,
        "head": head_rev,
        "rounds": args.rounds,
        "strategy": STRATEGY,
        "runs": sides,
        "medians": medians,
        "head_over_base": {key: medians["head"][key] / medians["base"][key] for key in medians["head"]},
        "machine": {"cpus": os.cpu_count()},
    }
    out = REPO / "bench" / "results" / f"compare_{base_rev}.json"
    out.write_text(json.dumps(report, indent=2) + "\n")
    print(json.dumps({k: report[k] for k in ("base", "head", "medians", "head_over_base")}, indent=2))


if __name__ == "__main__":
    main()
