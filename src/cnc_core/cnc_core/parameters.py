"""The ROS parameters of every node, from one schema: the machine's keys and each node's own.

Every node declares the whole machine configuration under the dotted names of
:func:`cnc_core.config.flatten` (``sample_period_s``, ``axis_names``, ``axes.x.inertia_kg_m2``,
``controller.bandwidth_hz``, ...), so that one ``/**`` section of a parameter file configures every node
alike and each node validates it as :func:`cnc_core.config.load_config` validates the file. Beside it
each node has a few parameters of its own, listed here with their defaults: what it runs (the program,
the number of ticks, the seed) and how it waits for its peers.

The default of a machine key is its value in the shipped machine.yaml; an axis that file lacks has no
defaults, and a node configured with it must be given every key of that axis. Nothing here imports
rclpy: :mod:`cnc_ros.parameters` turns these fields into ROS parameter descriptors.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from cnc_core.config import Field, MachineConfig, flatten, machine_fields

__all__ = ["NODE_KINDS", "RUN_PARAMETERS", "is_read_only", "node_defaults", "node_fields", "run_values"]

_TIMEOUT = {"low": 0.0, "high": 1e6}

#: Each node's own parameters (not machine keys), by node kind.
RUN_PARAMETERS: dict[str, dict[str, Field]] = {
    "plant": {
        "seed": Field(
            int, "seed of the plant's random generator (tachometer noise)", 0, 2**63 - 1, default=0
        ),
        "ticks": Field(int, "ticks to run, then stop and report (0: until shut down)", 0, 2**62, default=0),
        "clock_mode": Field(
            str,
            "lockstep: tick when every command is in; wall: 1 kHz wall timer",
            default="lockstep",
            choices=("lockstep", "wall"),
        ),
        "cutting": Field(bool, "apply the Section 5.2 milling load", default=False),
        "autostart": Field(
            bool,
            "configure and activate the lifecycle node at start-up (false: wait for its lifecycle "
            "transitions, which cnc run drives)",
            default=True,
        ),
        "wait_for_subscribers": Field(
            int,
            "/drive/feedback readers needed before tick 0 (0: one per axis, the servos); readers beyond the "
            "servos (monitor, recorder) must read /drive/true_state too",
            0,
            1000,
            default=0,
        ),
        "peer_timeout_s": Field(
            float, "fault when a tick's commands are missing this long (s)", **_TIMEOUT, default=10.0
        ),
        "command_watchdog_ms": Field(
            float,
            "wall clock: fault, amplifiers off, no later than this long after an axis' newest command came "
            "(ms; 0: never)",
            **_TIMEOUT,
            default=100.0,
        ),
        "recorder_max_lag_ticks": Field(
            int,
            "lockstep: hold a tick while a recorder holds this many ticks fewer of a per-tick topic (below "
            "the publishers' 10 000-sample history, which a slower reader loses; 0: never wait)",
            0,
            9_000,
            default=5_000,
        ),
        "startup_timeout_s": Field(
            float,
            "fault if a peer is still missing after this long (s; 0: wait, naming the missing peers every "
            "few seconds)",
            **_TIMEOUT,
            default=0.0,
        ),
        "initial_positions_m": Field(
            list,
            "table position of each axis at tick 0, in axis_names order (m; empty: all at 0)",
            -1e3,
            1e3,
            item=float,
            default=[],
        ),
        "feedback_frozen_from_tick": Field(
            int,
            "fault injection: from this tick on every encoder and tachometer keeps that tick's reading "
            "(a stuck sensor; 0: never)",
            0,
            2**62,
            default=0,
        ),
    },
    "servo": {
        "axis": Field(
            str,
            "the axis this servo controls (one of axis_names; empty: from the namespace /axis_<a>)",
            default="",
            allow_empty=True,
        ),
        "peer_timeout_s": Field(
            float,
            "fault when a tick's reference or feedback is missing this long (s)",
            **_TIMEOUT,
            default=10.0,
        ),
    },
    "interpolator": {
        "path": Field(
            str,
            "toolpath: circle, diamond or a G-code (.ngc) file; applied by ~/load",
            default="circle",
            dynamic_in=("interpolator",),
        ),
        "lookahead_ticks": Field(
            int,
            "ticks of a program published ahead of /clock (>= the ZPETC preview)",
            2,
            10_000,
            default=10_000,
        ),
        "hold_lookahead_ticks": Field(
            int,
            "ticks holding a point at rest (before ~/start, after the end) published ahead of /clock; "
            "capped at lookahead_ticks",
            2,
            10_000,
            default=500,
        ),
        "autostart": Field(
            bool,
            "start each loaded program at once (else hold its start point until ~/start)",
            default=True,
            dynamic_in=("interpolator",),
        ),
    },
    "monitor": {
        "path": Field(str, "toolpath whose geometry the contour error is measured to", default="circle"),
        "delay_steps": Field(
            int, "ZPETC causal delay d (ticks) the tracking error is aligned for", 0, 1000, default=0
        ),
        "statistics_period_ticks": Field(
            int, "publish /monitor/statistics every this many ticks", 1, 10_000_000, default=100
        ),
        "rest_window_ticks": Field(
            int,
            "rest errors are averaged over this many ticks before the motion and at the end",
            1,
            1_000_000,
            default=50,
        ),
    },
    "recorder": {
        "output": Field(str, "the .mcap file or bag directory to write", default="run.mcap"),
        # What the recording's own metadata record says the run was (the plant and the interpolator run it).
        "path": Field(str, "the program run: circle, diamond or a G-code (.ngc) file", default="circle"),
        "seed": Field(int, "the plant's seed, as the plant was given it", 0, 2**63 - 1, default=0),
        "cutting": Field(bool, "whether the plant applies the milling load", default=False),
        "format": Field(
            str,
            "one .mcap file, or a rosbag2 bag directory",
            default="file",
            choices=("file", "bag_directory"),
        ),
        "topics": Field(
            list, "topics recorded from the start (in addition to the contract's)", item=str, default=[]
        ),
        "discover": Field(bool, "also record every other topic that appears in the graph", default=True),
        "discovery_period_s": Field(float, "graph polling period (s)", 0.01, 60.0, default=0.5),
        "queue_depth": Field(int, "history depth of every subscription", 1, 10_000_000, default=30_000),
        "reorder_window_ticks": Field(
            int,
            "messages are written once /clock is this many ticks past them (what a SIGKILL can lose beside "
            "the chunk in progress)",
            0,
            10_000_000,
            default=20,
        ),
        "compression": Field(str, "chunk compression", default="zstd", choices=("zstd", "lz4", "none")),
    },
}

#: The node kinds, in the order the graph runner starts them (the plant last).
NODE_KINDS = tuple(RUN_PARAMETERS)


def node_fields(kind: str, axis_names: tuple[str, ...] | list[str]) -> dict[str, Field]:
    """Every parameter node ``kind`` declares, machine keys first, with its field."""
    if kind not in RUN_PARAMETERS:
        raise ValueError(f"unknown node kind {kind!r} (known: {', '.join(RUN_PARAMETERS)})")
    fields = machine_fields(axis_names)
    overlap = fields.keys() & RUN_PARAMETERS[kind].keys()
    if overlap:  # a schema error, caught by the tests
        raise ValueError(f"{kind}: run parameters shadow machine keys: {sorted(overlap)}")
    return {**fields, **RUN_PARAMETERS[kind]}


def node_defaults(kind: str, defaults: MachineConfig) -> dict[str, Any]:
    """The default of every parameter of ``kind``: the machine keys from ``defaults`` (the shipped
    machine.yaml), the node's own from the schema. An axis ``defaults`` lacks has none."""
    return {**flatten(defaults), **{k: f.default for k, f in RUN_PARAMETERS[kind].items()}}


def is_read_only(kind: str, name: str, field: Field) -> bool:
    """Whether ``name`` is fixed for the node's lifetime (every parameter but the few dynamic ones)."""
    return kind not in field.dynamic_in


def run_values(kind: str, values: Mapping[str, Any]) -> dict[str, Any]:
    """The node's own parameters out of all its values."""
    return {k: values[k] for k in RUN_PARAMETERS[kind]}
