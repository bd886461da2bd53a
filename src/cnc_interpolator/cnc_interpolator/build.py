"""The interpolator's settings from a machine configuration: the one builder the engine and the node use."""

from __future__ import annotations

from cnc_core.config import MachineConfig
from cnc_interpolator.interpolator import InterpolatorSettings

__all__ = ["interpolator_settings"]


def interpolator_settings(config: MachineConfig) -> InterpolatorSettings:
    """Ts, the Section 5 feed limits and the rests before and after the motion."""
    t, s = config.trajectory, config.simulation
    return InterpolatorSettings(
        sample_period_s=config.sample_period_s,
        feed_mm_s=t["feed_mm_s"],
        acceleration_mm_s2=t["acceleration_mm_s2"],
        jerk_mm_s3=t["jerk_mm_s3"],
        corner_stop_angle_deg=t["corner_stop_angle_deg"],
        dwell_before_s=s["dwell_before_s"],
        dwell_after_s=s["dwell_after_s"],
    )
