"""The error report shared by the in-process engine, the monitor and the analysis of a recording.

Shape (µm, max = maximum absolute value)::

    {
        "contour_error_um": {"max": ..., "rms": ...},
        "tracking_error_um": {"x": {"max": ..., "rms": ...}, "y": {"max": ..., "rms": ...}},
    }

Inputs are statistics in mm (the cores' unit); this module converts to µm.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from contour_monitor.statistics import RunningStatistics

__all__ = ["MM_TO_UM", "error_report", "max_rms_um"]

#: Micrometres per millimetre.
MM_TO_UM = 1000.0


def max_rms_um(stats: RunningStatistics) -> dict[str, float]:
    """``{"max": max |value|, "rms": rms}`` of statistics in mm, converted to µm (NaN when empty)."""
    if stats.count == 0:
        return {"max": math.nan, "rms": math.nan}
    return {"max": stats.max_abs * MM_TO_UM, "rms": stats.rms * MM_TO_UM}


def error_report(
    contour: RunningStatistics | None = None,
    tracking: Mapping[str, RunningStatistics] | None = None,
) -> dict[str, dict]:
    """Build the report dict from statistics (mm in, µm out).

    Parameters
    ----------
    contour
        Statistics of the contour error in mm. None omits the ``"contour_error_um"`` key.
    tracking
        Axis name -> statistics of that axis' tracking error in mm. None omits the
        ``"tracking_error_um"`` key.

    Returns
    -------
    dict
        ``{"contour_error_um": {"max", "rms"}, "tracking_error_um": {axis: {"max", "rms"}}}`` in µm,
        axes in the mapping's order.
    """
    report: dict[str, dict] = {}
    if contour is not None:
        report["contour_error_um"] = max_rms_um(contour)
    if tracking is not None:
        report["tracking_error_um"] = {axis: max_rms_um(s) for axis, s in tracking.items()}
    return report
