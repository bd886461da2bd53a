"""The nodes' ROS parameters, derived from one machine configuration.

machine.yaml is the single source of the machine's numbers. `cnc run` writes a ROS 2 parameter file
from it for each run; `config/nodes.yaml` is the same file for the shipped configuration and the circle,
for `ros2 run ... --params-file` and the launch file (a test keeps it equal to what this module
generates). Nothing here imports rclpy.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from cnc_core.config import MachineConfig
from cnc_core.strategy import ControlStrategy

#: Header of the generated parameter file.
HEADER = (
    "# ROS 2 parameters of the node graph, generated from machine.yaml by\n"
    "# `cnc params` (cnc_bringup/node_parameters.py). Do not edit: edit machine.yaml and regenerate.\n"
)


def _flatten(mapping: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in mapping.items():
        if isinstance(value, dict):
            out.update(_flatten(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def node_parameters(
    config: MachineConfig,
    *,
    path: str = "circle",
    strategy: str | None = None,
    seed: int = 0,
    cutting: bool = False,
    ticks: int = 0,
    start_mm: tuple[float, float] | None = None,
    clock_mode: str = "lockstep",
    wait_for_subscribers: int | None = None,
    peer_timeout_s: float = 10.0,
    delay_steps: int | None = None,
) -> dict[str, dict[str, dict[str, Any]]]:
    """Parameter-file content (node -> ``ros__parameters``) for the graph running ``path``.

    ``delay_steps`` is the ZPETC's causal delay the monitor aligns for (designed here when None).
    ``start_mm`` is the program's start point; the plant places each axis ``initial_offset_mm`` short of
    it, as the engine does. ``ticks`` is how long the plant runs (0: until shut down).
    """
    axes = config.axis_names
    Ts = config.sample_period_s
    sim, ctl, traj = config.simulation, config.controller, config.trajectory
    strategy_flags = ControlStrategy.from_name(strategy) if strategy else config.default_strategy()
    offset = sim["initial_offset_mm"]
    plant: dict[str, Any] = {
        "axes": list(axes),
        "sample_period_s": Ts,
        "seed": seed,
        "ticks": ticks,
        "clock_mode": clock_mode,
        "cutting": cutting,
        "plant_substeps": sim["plant_substeps"],
        "peer_timeout_s": peer_timeout_s,
    }
    if wait_for_subscribers is not None:
        plant["wait_for_subscribers"] = wait_for_subscribers
    for i, a in enumerate(axes):
        physical = {k: v for k, v in _flatten(config.axis(a)).items() if k != "friction_compensation_alpha"}
        plant.update({f"{a}.{k}": v for k, v in physical.items()})
        start = 0.0 if start_mm is None or i >= len(start_mm) else float(start_mm[i])
        plant[f"{a}.initial_position_m"] = (start - offset) * 1e-3
    plant.update({f"cutting.{k}": v for k, v in config.raw["cutting"].items()})

    params: dict[str, dict[str, dict[str, Any]]] = {"plant": {"ros__parameters": plant}}
    for a in axes:
        axis = _flatten(config.axis(a))
        servo = {
            "axis": a,
            **{k: v for k, v in axis.items() if k not in ("encoder_counts_per_rev", "current_limit_a")},
            "sample_period_s": Ts,
            "bandwidth_hz": ctl["bandwidth_hz"],
            "damping_ratio": ctl["damping_ratio"],
            **{f"kalman.{k}": v for k, v in ctl["kalman"].items()},
            "zpetc_zero_damping_threshold": ctl["zpetc_zero_damping_threshold"],
            "friction_deadband_rad_s": ctl["friction_deadband_rad_s"],
            "disturbance_cancellation": strategy_flags.disturbance_cancellation,
            "zpetc": strategy_flags.zpetc,
            "friction_feedforward": strategy_flags.friction_feedforward,
            "peer_timeout_s": peer_timeout_s,
        }
        servo.pop("tachometer_noise_variance_rad2_s2", None)
        params[f"/axis_{a}/servo"] = {"ros__parameters": servo}
    params["interpolator"] = {
        "ros__parameters": {
            "path": path,
            "sample_period_s": Ts,
            "feed_mm_s": traj["feed_mm_s"],
            "acceleration_mm_s2": traj["acceleration_mm_s2"],
            "jerk_mm_s3": traj["jerk_mm_s3"],
            "corner_stop_angle_deg": traj["corner_stop_angle_deg"],
            "dwell_before_s": sim["dwell_before_s"],
            "dwell_after_s": sim["dwell_after_s"],
        }
    }
    delay = delay_steps if delay_steps is not None else 0
    if delay_steps is None and strategy_flags.zpetc:
        from axis_servo.build import design_for_axis

        delay = design_for_axis(config, axes[0]).zpetc.preview_steps
    params["monitor"] = {
        "ros__parameters": {
            "path": path,
            "sample_period_s": Ts,
            "delay_steps": delay,
            "record_before_s": sim["record_before_s"],
        }
    }
    return params


class _QuotingDumper(yaml.SafeDumper):
    """Quotes every string: rcl's YAML 1.1 parser reads a bare ``y`` (the axis) as a boolean."""


_QuotingDumper.add_representer(
    str, lambda dumper, value: dumper.represent_scalar("tag:yaml.org,2002:str", value, style='"')
)


def parameter_file_text(params: dict) -> str:
    """``params`` as the text of a ROS 2 parameter file."""
    return HEADER + yaml.dump(params, Dumper=_QuotingDumper, sort_keys=False, allow_unicode=True)


def write_parameter_file(params: dict, path: Path) -> Path:
    """Write ``params`` as a ROS 2 parameter file."""
    path.write_text(parameter_file_text(params))
    return path
