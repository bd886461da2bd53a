"""Cost of one contour-error update (ContourErrorEstimator.update) on the paper's circle and diamond.

The monitor node runs one update per tick; this was an assertion of the test run (< 20 µs) and is a
benchmark now, because timing on these 2-core machines is noisy. Points 10 µm outside the path, 5 000
per path, median over ``--repeats`` passes.

    .venv/bin/python bench/contour_speed.py [--repeats 7]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np

from cnc_interpolator.toolpath import paper_circle, paper_diamond
from contour_monitor.contour import ContourErrorEstimator


def points_outside(toolpath, n: int = 5000, offset_mm: float = 0.01) -> list[tuple[float, float]]:
    """``n`` points ``offset_mm`` outside the path, in the order of travel."""
    s = np.linspace(0.0, toolpath.length, n, endpoint=False)
    out = []
    for si in s:
        p = np.asarray(toolpath.point_at(float(si)), dtype=float)
        t = np.asarray(toolpath.tangent_at(float(si)), dtype=float)
        # Counter-clockwise travel: outside is to the right of the tangent.
        normal = np.array([t[1], -t[0]])
        out.append(tuple(p + offset_mm * normal))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    result = {}
    for name, make in (("circle", paper_circle), ("diamond", paper_diamond)):
        toolpath = make()
        points = points_outside(toolpath)
        per_update = []
        for _ in range(args.repeats):
            estimator = ContourErrorEstimator(toolpath)
            t0 = time.perf_counter()
            for p in points:
                estimator.update(p)
            per_update.append((time.perf_counter() - t0) / len(points) * 1e6)
        result[name] = {"median_us_per_update": statistics.median(per_update), "all_us": per_update}
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
