"""Jerk-limited toolpath interpolation (lines, arcs, G-code) for the CNC feed-drive emulator.

The core modules import no rclpy: :mod:`~cnc_interpolator.toolpath` (geometry),
:mod:`~cnc_interpolator.gcode` (G-code reader), :mod:`~cnc_interpolator.feed_profile` (jerk-limited
feed profile), :mod:`~cnc_interpolator.interpolator` (sampled reference),
:mod:`~cnc_interpolator.build` (the interpolator of a program on a machine configuration) and
:mod:`~cnc_interpolator.lookahead` (which references go out ahead of the clock). The node,
:mod:`~cnc_interpolator.interpolator_node`, publishes them.
"""

from cnc_interpolator.feed_profile import FeedProfile
from cnc_interpolator.gcode import GCodeError, GCodeProgram, load_gcode, parse_gcode
from cnc_interpolator.interpolator import Interpolator, InterpolatorSettings
from cnc_interpolator.toolpath import Arc, Line, Toolpath, paper_circle, paper_diamond

__all__ = [
    "Arc",
    "FeedProfile",
    "GCodeError",
    "GCodeProgram",
    "Interpolator",
    "InterpolatorSettings",
    "Line",
    "Toolpath",
    "load_gcode",
    "paper_circle",
    "paper_diamond",
    "parse_gcode",
]
