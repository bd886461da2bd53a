"""The paper's tuning of α (Eq. 33) as a sweep, and the throughput of `cnc sweep` on this machine.

Runs, as a user would, one ``cnc sweep`` of ZPETC+PPC+DC+FFRIC over α = 0, 0.05, ..., 1 (the same α
on both axes, ``axes.*.friction_compensation_alpha``) on the circle and the diamond with seeds
0..N-1 (21 × 2 × 10 = 420 runs by default) on the default local cluster. From its table it takes the
median over the seeds of each error at each α, the α that minimises it, and the sweep's own figures
(runs, wall_s, startup_s, sim_s_per_wall_s; end to end with the cluster's start-up as well), and
writes them to ``bench/results/sweep_alpha.json`` and the curves to ``bench/results/sweep_alpha.png``
(cited in the README, "Sweeps").

The axes do not interact in the plant without cutting (tests/test_cli_overrides.py), so the tracking
error of x depends on α_x alone and that of y on α_y alone: the one sweep gives each axis' curve.

    .venv/bin/python bench/sweep_alpha.py [--values 21] [--seeds 10] [--workers N]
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

RESULTS = Path(__file__).resolve().parent / "results"
ALPHA_KEY = "axes.x.friction_compensation_alpha"
#: The paper's α (Section 4, after Eq. 33): tuned on the circle's quadrants.
PAPER_ALPHA = {"x": 0.6, "y": 0.7}
#: The errors whose medians are plotted and minimised: (column of the table, label).
METRICS = (
    ("table2_error_um.contour_error_um.max", "contour max, Table 2 window (µm)"),
    ("table2_error_um.contour_error_um.rms", "contour rms, Table 2 window (µm)"),
    ("tracking_error_um.x.max", "tracking x max, motion (µm)"),
    ("tracking_error_um.y.max", "tracking y max, motion (µm)"),
)


def engine_rtf(repeats: int = 3, kernels: str = "compiled") -> float:
    """Median simulated s per wall s of one circle run in this process (one core) with ``kernels`` (the
    sweep's are the compiled ones), for context: the machine is shared, and the sweep's figure is only
    meaningful beside the engine's at the same time."""
    from cnc_bringup.engine import Engine
    from cnc_core.config import load_config

    config, rtf = load_config(), []
    for seed in range(repeats):
        engine = Engine(config, "circle", "zpetc+ppc+dc+ffric", seed=seed)
        t0 = time.perf_counter()
        result = engine.run(kernels)
        rtf.append(result.ticks * result.sample_period_s / (time.perf_counter() - t0))
    return statistics.median(rtf)


def run_sweep(values: int, seeds: int, workers: int | None) -> tuple[dict, float]:
    """The ``cnc sweep --json`` object and the command's own wall time, start-up to exit."""
    cnc = Path(sys.executable).parent / "cnc"
    with tempfile.TemporaryDirectory() as tmp:
        argv = [str(cnc), "sweep", "--param", f"axes.*.friction_compensation_alpha=0:1:{values}"]
        argv += ["--path", "circle", "--path", "diamond", "--strategy", "zpetc+ppc+dc+ffric"]
        argv += ["--seeds", str(seeds), "--json", "--output", str(Path(tmp) / "alpha")]
        argv += [] if workers is None else ["--workers", str(workers)]
        t0 = time.perf_counter()
        out = subprocess.run(argv, check=True, capture_output=True, text=True).stdout
        return json.loads(out), time.perf_counter() - t0


def _column(row: dict, dotted: str) -> float:
    value = row
    for part in dotted.split("."):
        value = value[part]
    return float(value)


def curves(rows: list[dict]) -> dict:
    """Per path and metric: the α grid, the median over the seeds at each α, and the minimising α."""
    out: dict = {}
    for path in dict.fromkeys(r["path"] for r in rows):
        alphas = sorted({r[ALPHA_KEY] for r in rows if r["path"] == path})
        out[path] = {"alpha": alphas}
        for metric, _ in METRICS:
            med = [
                statistics.median(_column(r, metric) for r in rows if r["path"] == path and r[ALPHA_KEY] == a)
                for a in alphas
            ]
            best = min(range(len(alphas)), key=lambda i: med[i])
            out[path][metric] = {"median": med, "best_alpha": alphas[best], "best_median": med[best]}
    return out


def plot(curve: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5), sharex=True)
    for ax, (metric, label) in zip(axes.ravel(), METRICS, strict=True):
        for name, c in curve.items():
            ax.plot(c["alpha"], c[metric]["median"], marker="o", ms=3, label=name)
        for (axis, alpha), side in zip(PAPER_ALPHA.items(), ("right", "left"), strict=True):
            ax.axvline(alpha, color="grey", lw=0.8, ls="--")
            ax.text(alpha, ax.get_ylim()[1], f" paper α{axis} ", va="top", ha=side, fontsize=7, color="grey")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("α of Eq. 33 (both axes)")
    axes[0, 0].legend()
    fig.suptitle("ZPETC+PPC+DC+FFRIC: median over seeds against α (cnc sweep)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--values", type=int, default=21, help="α values from 0 to 1")
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--workers", type=int, default=None, help="local cluster (default: cores)")
    parser.add_argument("--output", type=Path, default=RESULTS / "sweep_alpha.json")
    args = parser.parse_args()
    engine_rtf(1)  # load the compiled kernels before the clock
    before = engine_rtf()
    report, command_s = run_sweep(args.values, args.seeds, args.workers)
    after = engine_rtf()
    rows = report.pop("rows")
    curve = curves(rows)
    result = {
        "benchmark": "sweep_alpha",
        "command": f"cnc sweep --param axes.*.friction_compensation_alpha=0:1:{args.values} --path circle "
        f"--path diamond --strategy zpetc+ppc+dc+ffric --seeds {args.seeds}",
        "note": "wall_s: first run submitted to last row; command_s: the whole command, cluster start-up "
        "and exit included; sim_s: ticks x Ts summed over the runs (rests included)",
        "sweep": {
            k: report[k] for k in ("runs", "workers", "startup_s", "wall_s", "sim_s", "sim_s_per_wall_s")
        },
        "command_s": command_s,
        "sim_s_per_command_s": report["sim_s"] / command_s,
        "engine_rtf_one_core": {"before": before, "after": after, "kernels": "compiled"},
        "parallel_efficiency": report["sim_s_per_wall_s"] / (report["workers"] * (before + after) / 2),
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "load": os.getloadavg()},
        "paper_alpha": PAPER_ALPHA,
        "curves": curve,
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(result, indent=1) + "\n")
    plot(curve, args.output.with_suffix(".png"))
    keys = ("sweep", "command_s", "sim_s_per_command_s", "engine_rtf_one_core", "parallel_efficiency")
    print(json.dumps({k: result[k] for k in keys}, indent=1))
    for name, c in curve.items():
        for metric, _ in METRICS:
            m = c[metric]
            print(f"{name:8s} {metric:40s} best α {m['best_alpha']:.2f}: {m['best_median']:.3f} µm")


if __name__ == "__main__":
    main()
