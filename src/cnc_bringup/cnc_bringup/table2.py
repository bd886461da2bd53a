"""Table 2 of the paper: measured tracking and contour errors (µm) per path and control strategy.

Rows are keyed by (path, strategy, cutting). Each value is (max, rms) for the contour error and for the
x and y tracking errors, as printed. The last row of Table 2 is headed "Diamond shaped path (no
cutting)" in the paper, but it is the machining test of Section 5.2 (Fig. 4): it is keyed as cutting.
"""

from __future__ import annotations

from typing import NamedTuple


class Table2Row(NamedTuple):
    contour: tuple[float, float]
    tracking_x: tuple[float, float]
    tracking_y: tuple[float, float]


TABLE2: dict[tuple[str, str, bool], Table2Row] = {
    ("circle", "ppc", False): Table2Row((43.33, 21.32), (94.23, 26.40), (51.21, 22.65)),
    ("circle", "ppc+dc", False): Table2Row((40.49, 20.69), (87.22, 24.22), (40.44, 16.55)),
    ("circle", "zpetc+ppc+dc", False): Table2Row((10.78, 2.18), (12.38, 3.28), (13.83, 2.24)),
    ("circle", "zpetc+ppc+dc+ffric", False): Table2Row((10.77, 1.99), (12.83, 3.15), (11.49, 2.08)),
    ("diamond", "ppc", False): Table2Row((20.75, 8.34), (75.67, 28.92), (72.05, 28.94)),
    ("diamond", "ppc+dc", False): Table2Row((24.37, 4.54), (66.20, 25.59), (62.93, 25.40)),
    ("diamond", "zpetc+ppc+dc", False): Table2Row((10.31, 2.63), (12.43, 3.39), (10.27, 1.87)),
    ("diamond", "zpetc+ppc+dc+ffric", False): Table2Row((9.75, 2.50), (11.49, 3.06), (7.04, 1.79)),
    ("circle", "zpetc+ppc+dc+ffric", True): Table2Row((9.67, 2.10), (14.80, 3.24), (11.06, 2.12)),
    ("diamond", "zpetc+ppc+dc+ffric", True): Table2Row((10.35, 2.62), (12.99, 3.37), (7.83, 1.82)),
}
