"""What the tests know of the repository without asking the packages' code.

Its root, its seven packages, and machine.yaml's keys as plain YAML gives them: the tests of the
parameter files compare the code's dotted keys against this reading, not against cnc_core.config.
"""

from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
#: The packages under src/, foundation first (the layers of docs/node_graph.md).
PACKAGES = (
    "cnc_core",
    "cnc_ros",
    "cnc_interpolator",
    "axis_servo",
    "drive_plant_sim",
    "contour_monitor",
    "cnc_bringup",
)


def dotted_leaves(mapping: Mapping[str, Any], prefix: str = "") -> Iterator[tuple[str, Any]]:
    """Every leaf of a nested mapping under its dotted key (``axes.x.inertia_kg_m2``)."""
    for key, value in mapping.items():
        if isinstance(value, dict):
            yield from dotted_leaves(value, f"{prefix}{key}.")
        else:
            yield f"{prefix}{key}", value
