"""ROS 2 node "plant": the feed drives of every axis, the owner of /clock and of the lockstep tick.

Contract: docs/node_graph.md. Tick k (lockstep): publish ``/clock`` = k·Ts, ``/drive/feedback`` and
``/drive/true_state`` of tick k; when u(k) (same stamp) is held from ``/axis_<a>/command`` of every axis,
step :class:`~drive_plant_sim.drive.DrivePlant` over [k·Ts, (k+1)·Ts) and go on with k + 1. After ``ticks``
ticks one more ``/clock`` = ticks·Ts is published and the node idles until shut down.

The node class works under any rclpy executor (``rclpy.spin(node)``): the tick is driven by the command
callbacks, a 10 ms timer starts it once the peers are matched, a watchdog timer enforces
``peer_timeout_s``. :func:`main` instead runs the fast loop of :mod:`cnc_ros.lockstep` (the same
callbacks, dispatched from one reused wait set). ``clock_mode: wall`` ticks on a wall timer instead and
reports the tick-period percentiles and deadline misses (log + ``/diagnostics``).

Units on topics are SI (mm·1e-3 -> m); the core works in mm, rad/s, V.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from cnc_core.friction import FrictionParameters
from cnc_core.timebase import period_ns, stamp_to_tick, tick_to_stamp
from cnc_ros.lockstep import LockstepShutdown, LockstepWaitSet, exit_if_teardown_hangs
from cnc_ros.wire import JointStateEncoder, WireFormatError, decode_joint_state, encode_clock
from drive_plant_sim.cutting import CuttingForceModel, CuttingParameters, immersion_angles_rad
from drive_plant_sim.drive import DriveParameters, DrivePlant

__all__ = [
    "AXIS_DEFAULTS",
    "AXIS_PARAMETERS",
    "CUTTING_PARAMETERS",
    "EXIT_FAULT",
    "ParamSpec",
    "PlantNode",
    "declare",
    "main",
]

#: Exit code of a node that faulted (peer timeout).
EXIT_FAULT = 3

#: QoS of /clock, /drive/feedback, /axis_*/command (node_graph.md).
LOCKSTEP_QOS = QoSProfile(
    depth=10000, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST
)
#: QoS of /drive/true_state, /axis_*/estimate.
RECORD_QOS = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
#: QoS of /diagnostics (faults, the run's wall time): reliable, transient local, the last 10.
DIAGNOSTICS_QOS = QoSProfile(
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
    history=HistoryPolicy.KEEP_LAST,
)


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: type, range (inclusive; None = unbounded), description."""

    kind: type
    description: str
    low: float | None = None
    high: float | None = None


_BIG = 1e9

#: Per-axis physical parameters: the keys of machine.yaml's ``axes.<a>`` block (friction flattened with
#: dots), as the plant declares them under ``<a>.`` and the servo without prefix.
AXIS_PARAMETERS: dict[str, ParamSpec] = {
    "amplifier_gain_a_per_v": ParamSpec(float, "Ka, amplifier gain (A/V), > 0", 0.0, 1e3),
    "torque_constant_nm_per_a": ParamSpec(float, "Kt, motor torque constant (N·m/A), > 0", 0.0, 1e2),
    "inertia_kg_m2": ParamSpec(float, "J, equivalent inertia at the motor (kg·m²), > 0", 0.0, 1e2),
    "viscous_friction_nm_s_per_rad": ParamSpec(float, "B, viscous friction (N·m·s/rad)", 0.0, 1e2),
    "screw_pitch_mm": ParamSpec(float, "ball-screw lead (mm/rev), > 0", 0.0, 1e3),
    "encoder_counts_per_rev": ParamSpec(int, "encoder counts per motor revolution", 1, 2**32),
    "dac_bits": ParamSpec(int, "DAC resolution (bits)", 1, 32),
    "dac_range_v": ParamSpec(float, "DAC output range ±V (saturation), > 0", 0.0, 1e3),
    "current_limit_a": ParamSpec(float, "amplifier current limit (A), > 0", 0.0, 1e4),
    "tachometer_noise_variance_rad2_s2": ParamSpec(float, "tachometer noise variance ((rad/s)²)", 0.0, 1e4),
    "friction.static_positive_nm": ParamSpec(float, "T+stat of Eq. 32 (N·m)", 0.0, 1e3),
    "friction.static_negative_nm": ParamSpec(float, "T-stat of Eq. 32 (N·m, <= 0)", -1e3, 0.0),
    "friction.stribeck_velocity_positive_rad_s": ParamSpec(float, "Ω1+ of Eq. 32 (rad/s, > 0)", 0.0, 1e6),
    "friction.stribeck_velocity_negative_rad_s": ParamSpec(float, "Ω1- of Eq. 32 (rad/s, < 0)", -1e6, 0.0),
    "friction.coulomb_positive_nm": ParamSpec(float, "T+coul of Eq. 32 (N·m)", 0.0, 1e3),
    "friction.coulomb_negative_nm": ParamSpec(float, "T-coul of Eq. 32 (N·m, <= 0)", -1e3, 0.0),
    "friction.coulomb_velocity_positive_rad_s": ParamSpec(float, "Ω2+ of Eq. 32 (rad/s, > 0)", 0.0, 1e6),
    "friction.coulomb_velocity_negative_rad_s": ParamSpec(float, "Ω2- of Eq. 32 (rad/s, < 0)", -1e6, 0.0),
}

_COMMON = {
    "torque_constant_nm_per_a": 0.4769,
    "screw_pitch_mm": 10.0,
    "encoder_counts_per_rev": 4096,
    "dac_bits": 16,
    "dac_range_v": 10.0,
    "current_limit_a": 50.0,
    "tachometer_noise_variance_rad2_s2": 0.05,
}
_FRICTION_KEYS = (
    "static_positive_nm",
    "static_negative_nm",
    "stribeck_velocity_positive_rad_s",
    "stribeck_velocity_negative_rad_s",
    "coulomb_positive_nm",
    "coulomb_negative_nm",
    "coulomb_velocity_positive_rad_s",
    "coulomb_velocity_negative_rad_s",
)


def _friction(values: Sequence[float]) -> dict[str, float]:
    return {f"friction.{k}": v for k, v in zip(_FRICTION_KEYS, values, strict=True)}


#: Defaults: the paper's x and y axes (Section 4, Eq. 2 / Eq. 32), equal to the shipped machine.yaml.
#: Other axis names get the x values. ``friction_compensation_alpha`` is used by the servo only.
AXIS_DEFAULTS: dict[str, dict[str, Any]] = {
    "x": {
        "amplifier_gain_a_per_v": 6.4898,
        "inertia_kg_m2": 0.007650,
        "viscous_friction_nm_s_per_rad": 0.0321,
        **_COMMON,
        **_friction((3.647, -2.702, 2.0, -2.0, 2.205, -1.656, 2.0, -2.0)),
        "friction_compensation_alpha": 0.6,
    },
    "y": {
        "amplifier_gain_a_per_v": 7.5768,
        "inertia_kg_m2": 0.00979005,
        "viscous_friction_nm_s_per_rad": 0.0287,
        **_COMMON,
        **_friction((3.652, -3.218, 4.1, -3.6, 3.058, -2.739, 5.4, -4.2)),
        "friction_compensation_alpha": 0.7,
    },
}

#: machine.yaml's ``cutting`` block, declared as ``cutting.<key>``, with the Section 5.2 defaults.
CUTTING_PARAMETERS: dict[str, tuple[ParamSpec, Any]] = {
    "material": (ParamSpec(str, "workpiece material (a label for reports)"), "Al 7075"),
    "tangential_cutting_coefficient_n_mm2": (ParamSpec(float, "Ktc (N/mm²)", 0.0, 1e5), 796.0),
    "radial_cutting_coefficient_n_mm2": (ParamSpec(float, "Krc (N/mm²)", 0.0, 1e5), 168.0),
    "tangential_edge_coefficient_n_mm": (ParamSpec(float, "Kte (N/mm)", 0.0, 1e4), 27.7),
    "radial_edge_coefficient_n_mm": (ParamSpec(float, "Kre (N/mm)", 0.0, 1e4), 30.8),
    "axial_depth_mm": (ParamSpec(float, "axial depth of cut (mm)", 0.0, 1e3), 2.0),
    "cutter_diameter_mm": (ParamSpec(float, "cutter diameter (mm), > 0", 0.0, 1e3), 25.4),
    "flutes": (ParamSpec(int, "number of teeth", 1, 64), 2),
    "spindle_speed_rpm": (ParamSpec(float, "spindle speed (rev/min), > 0", 0.0, 1e6), 14000.0),
    "radial_immersion": (ParamSpec(float, "radial depth / diameter (1 = slotting), > 0", 0.0, 1.0), 1.0),
}

_TYPES = {
    bool: ParameterType.PARAMETER_BOOL,
    int: ParameterType.PARAMETER_INTEGER,
    float: ParameterType.PARAMETER_DOUBLE,
    str: ParameterType.PARAMETER_STRING,
    list: ParameterType.PARAMETER_STRING_ARRAY,
}


def declare(node: Node, name: str, default: Any, spec: ParamSpec, read_only: bool = True) -> Any:
    """Declare one parameter with a descriptor (type, description, inclusive range, read_only); return it."""
    descriptor = ParameterDescriptor(
        name=name, type=_TYPES[spec.kind], description=spec.description, read_only=read_only
    )
    if spec.kind is float and (spec.low is not None or spec.high is not None):
        lo = -_BIG if spec.low is None else float(spec.low)
        hi = _BIG if spec.high is None else float(spec.high)
        descriptor.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]
    elif spec.kind is int and (spec.low is not None or spec.high is not None):
        lo = -(2**62) if spec.low is None else int(spec.low)
        hi = 2**62 if spec.high is None else int(spec.high)
        descriptor.integer_range = [IntegerRange(from_value=lo, to_value=hi, step=1)]
    if spec.kind is str:
        # `-p axis:=y` reaches rcl as YAML 1.1, where a bare y / n is a bool: accept it as the letter.
        descriptor.dynamic_typing = True
    value = node.declare_parameter(name, default, descriptor).value
    if spec.kind is str and isinstance(value, bool):
        value = "y" if value else "n"
    elif spec.kind is str and not isinstance(value, str):
        raise ValueError(f"parameter {name} must be a string, got {value!r}")
    if spec.kind is float:
        return float(value)
    if spec.kind is list:
        return list(value)
    return value


def drive_parameters_from(values: Mapping[str, Any]) -> DriveParameters:
    """DriveParameters from the flat ``AXIS_PARAMETERS`` keys (``friction.<key>``)."""
    friction = FrictionParameters(**{k: float(values[f"friction.{k}"]) for k in _FRICTION_KEYS})
    kwargs = {k: values[k] for k in AXIS_PARAMETERS if not k.startswith("friction.")}
    return DriveParameters(friction=friction, **kwargs)


class PlantNode(Node):
    """The plant node (see the module docstring). ``fault`` is None or the reason of the fault."""

    def __init__(self, node_name: str = "plant", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        p = ParamSpec
        self.axes = declare(self, "axes", ["x", "y"], p(list, "axis names, in stepping order"))
        if not self.axes or len(set(self.axes)) != len(self.axes):
            raise ValueError(f"parameter axes must be non-empty and unique, got {self.axes!r}")
        self.sample_period_s = declare(
            self, "sample_period_s", 0.001, p(float, "Ts, servo period (s)", 1e-6, 1.0)
        )
        self.seed = declare(self, "seed", 0, p(int, "seed of the plant's single random generator", 0, 2**62))
        self.ticks = declare(self, "ticks", 0, p(int, "ticks to run (0: until shut down)", 0, 2**62))
        self.clock_mode = declare(self, "clock_mode", "lockstep", p(str, "lockstep | wall"))
        if self.clock_mode not in ("lockstep", "wall"):
            raise ValueError(f"clock_mode must be 'lockstep' or 'wall', got {self.clock_mode!r}")
        self.cutting_on = declare(self, "cutting", False, p(bool, "apply the Section 5.2 milling load"))
        self.wait_for_subscribers = declare(
            self,
            "wait_for_subscribers",
            len(self.axes) + 2,
            p(
                int,
                "subscriptions /drive/feedback needs before tick 0 (default: axes + 2); those beyond the "
                "servos (monitor, recorder) must subscribe to /drive/true_state too",
                0,
                1000,
            ),
        )
        self.peer_timeout_s = declare(
            self,
            "peer_timeout_s",
            5.0,
            p(float, "fault when a tick's commands are missing this long (s)", 0.0, 1e6),
        )
        self._matched_since: float | None = None
        self.startup_timeout_s = declare(
            self,
            "startup_timeout_s",
            0.0,
            p(float, "fault if peers are unmatched this long (s; 0: forever)", 0.0, 1e6),
        )
        self.substeps = declare(
            self, "plant_substeps", 10, p(int, "integration sub-steps per servo period", 1, 1000)
        )
        drives: dict[str, DriveParameters] = {}
        initial: dict[str, float] = {}
        for a in self.axes:
            defaults = AXIS_DEFAULTS.get(a, AXIS_DEFAULTS["x"])
            values = {k: declare(self, f"{a}.{k}", defaults[k], spec) for k, spec in AXIS_PARAMETERS.items()}
            drives[a] = drive_parameters_from(values)
            initial[a] = declare(
                self, f"{a}.initial_position_m", 0.0, p(float, "initial table position (m)", -1e3, 1e3)
            )
        cut = {k: declare(self, f"cutting.{k}", d, spec) for k, (spec, d) in CUTTING_PARAMETERS.items()}
        model = None
        cutting_axes = ("x", "y")
        if self.cutting_on:
            if not all(a in self.axes for a in cutting_axes):
                raise ValueError("cutting needs axes x and y")
            diameter = cut["cutter_diameter_mm"]
            entry, exit_ = immersion_angles_rad(
                cut["radial_immersion"] * diameter, diameter, down_milling=True
            )
            model = CuttingForceModel(
                CuttingParameters(
                    **{k: cut[k] for k in CUTTING_PARAMETERS if k not in ("material", "radial_immersion")},
                    start_angle_rad=entry,
                    exit_angle_rad=exit_,
                )
            )
        # Same construction as cnc_bringup.engine.Engine: one Generator, axes in parameter order.
        self.plant = DrivePlant(
            drives,
            self.sample_period_s,
            self.seed,
            substeps=self.substeps,
            cutting=model,
            cutting_axes=cutting_axes,
        )
        self.plant.set_positions_mm({a: initial[a] * 1e3 for a in self.axes})
        self._drives = [self.plant[a] for a in self.axes]
        self.period_ns = period_ns(self.sample_period_s)

        self.clock_pub = self.create_publisher(Clock, "/clock", LOCKSTEP_QOS)
        self.feedback_pub = self.create_publisher(JointState, "/drive/feedback", LOCKSTEP_QOS)
        self.true_pub = self.create_publisher(JointState, "/drive/true_state", RECORD_QOS)
        # Latched: a reader that matches late (a runner, `ros2 topic echo`) still gets the final status.
        self.diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
        # Serialized messages both ways (cnc_ros.wire): the per-tick conversions of rclpy's
        # message classes cost more than the plant's step.
        self.command_subs = [
            self.create_subscription(
                JointState,
                f"/axis_{a}/command",
                lambda data, a=a: self._on_command(a, data),
                LOCKSTEP_QOS,
                raw=True,
            )
            for a in self.axes
        ]
        n = len(self.axes)
        self._feedback_encoder = JointStateEncoder(self.axes, n, n, 0)
        self._true_encoder = JointStateEncoder(self.axes, n, n, n)
        self.tick = 0
        self.started = False
        self.finished = False
        self.fault: str | None = None
        self._commands: dict[str, float] = {}
        self._held = dict.fromkeys(self.axes, 0.0)
        self._newest_tick = dict.fromkeys(self.axes, -1)
        self._last_progress = time.monotonic()
        self._start_time = time.monotonic()
        # Wall-clock statistics.
        self._periods_ns: list[int] = []
        self._last_wall_ns: int | None = None
        self.deadline_misses = 0
        self.commands_received = 0
        self.misses_by_axis = dict.fromkeys(self.axes, 0)
        # Under a plain executor: start when matched, watchdog. The fast loop in main() does both itself.
        self._start_timer = self.create_timer(0.01, self._try_start)
        self._watchdog = self.create_timer(0.1, self._check_watchdog)
        self._wall_timer = None
        self.get_logger().info(
            f"plant: axes {self.axes}, Ts {self.sample_period_s} s, seed {self.seed}, ticks {self.ticks}, "
            f"clock_mode {self.clock_mode}, cutting {self.cutting_on}, waiting for "
            f"{self.wait_for_subscribers} feedback subscriber(s) and the command publishers of every axis"
        )

    # ------------------------------------------------------------------ start
    def missing_peers(self) -> list[str]:
        """What is not matched yet (empty when tick 0 may start)."""
        missing = []
        have = self.feedback_pub.get_subscription_count()
        if have < self.wait_for_subscribers:
            missing.append(f"/drive/feedback subscribers {have}/{self.wait_for_subscribers}")
        # The readers of the feedback that are not servos (monitor, recorder) record the true state too:
        # a tick sent before they match is lost to them (volatile).
        want = max(self.wait_for_subscribers - len(self.axes), 0)
        have = self.true_pub.get_subscription_count()
        if have < want:
            missing.append(f"/drive/true_state subscribers {have}/{want}")
        for a, sub in zip(self.axes, self.command_subs, strict=True):
            if sub.get_publisher_count() < 1:
                missing.append(f"publisher of /axis_{a}/command (servo of axis {a})")
        return missing

    #: Seconds all peers must have been matched before tick 0.
    START_SETTLE_S = 0.3

    def ready_to_start(self) -> bool:
        """Every peer matched, and for ``START_SETTLE_S`` already (call it repeatedly while waiting).

        Matched here does not yet mean matched at the other end: a reader that has not yet discovered
        this plant's writer drops what it sends (volatile), and a servo that misses tick 0 stalls the
        run. Discovery is let settle both ways before the first tick.
        """
        if self.missing_peers():
            self._matched_since = None
            return False
        if self._matched_since is None:
            self._matched_since = time.monotonic()
        return time.monotonic() - self._matched_since >= self.START_SETTLE_S

    def _try_start(self) -> None:
        if self.started or self.fault:
            self._start_timer.cancel()
            return
        if self.ready_to_start():
            self.start()
        elif (
            self._matched_since is None
            and self.startup_timeout_s > 0
            and time.monotonic() - self._start_time > self.startup_timeout_s
        ):
            self.set_fault("peers not matched within startup_timeout_s: " + "; ".join(self.missing_peers()))

    def start(self) -> None:
        """Publish tick 0 (lockstep) or start the wall timer."""
        if self.started:
            return
        self.started = True
        self._start_timer.cancel()
        self._last_progress = time.monotonic()
        self._run_started = time.perf_counter()
        self.get_logger().info("peers matched: starting at tick 0")
        if self.clock_mode == "wall":
            self._wall_timer = self.create_timer(self.sample_period_s, self._on_wall_tick)
        else:
            self._publish_tick()

    # ------------------------------------------------------------------ per tick
    def _stamp(self, tick: int, header_stamp) -> None:
        header_stamp.sec, header_stamp.nanosec = tick_to_stamp(tick, self.period_ns)

    def _publish_tick(self) -> None:
        sec, nanosec = tick_to_stamp(self.tick, self.period_ns)
        drives = self._drives
        # The feedback first: the servos compute u(k) while the plant publishes the rest of tick k.
        self.feedback_pub.publish(
            self._feedback_encoder.encode(
                sec,
                nanosec,
                [d.measured_position_mm * 1e-3 for d in drives],
                [d.measured_velocity_rad_s for d in drives],
                (),
            )
        )
        self.clock_pub.publish(encode_clock(sec, nanosec))
        self.true_pub.publish(
            self._true_encoder.encode(
                sec,
                nanosec,
                [d.true_position_mm * 1e-3 for d in drives],
                [d.true_velocity_rad_s for d in drives],
                [d.disturbance_torque_nm for d in drives],
            )
        )

    def _on_command(self, axis: str, data: bytes) -> None:
        """A serialized ``/axis_<axis>/command`` (sensor_msgs/JointState)."""
        if self.fault or self.finished:
            return
        try:
            sec, nanosec, names, _position, _velocity, effort = decode_joint_state(data)
        except (WireFormatError, UnicodeDecodeError) as exc:
            self.get_logger().warn(f"/axis_{axis}/command not a JointState ({exc}): ignored")
            return
        if names and names[0] != axis:
            self.get_logger().warn(f"/axis_{axis}/command carries joint {names[0]!r}: ignored")
            return
        if not effort:
            self.get_logger().warn(f"/axis_{axis}/command without effort: ignored")
            return
        k = stamp_to_tick(sec, nanosec, self.period_ns)
        self.commands_received += 1
        if self.clock_mode == "wall":
            if k > self._newest_tick[axis]:
                self._newest_tick[axis] = k
                self._held[axis] = effort[0]
            return
        if k != self.tick or not self.started:
            self.get_logger().warn(f"/axis_{axis}/command for tick {k} while at tick {self.tick}: ignored")
            return
        if axis in self._commands:
            self.get_logger().warn(f"second /axis_{axis}/command for tick {k}: ignored")
            return
        self._commands[axis] = effort[0]
        if len(self._commands) == len(self.axes):
            self._advance(self._commands)
            self._commands = {}

    def _advance(self, commands: Mapping[str, float]) -> None:
        self.plant.step(commands)
        self.tick += 1
        self._last_progress = time.monotonic()
        if self.ticks and self.tick >= self.ticks:
            self.clock_pub.publish(encode_clock(*tick_to_stamp(self.tick, self.period_ns)))
            self.finished = True
            wall_s = time.perf_counter() - self._run_started
            self.get_logger().info(f"finished after {self.tick} ticks in {wall_s:.3f} s")
            if self.clock_mode == "wall":
                self._report_wall(wall_s)
            else:
                self.publish_diagnostic(
                    DiagnosticStatus.OK, "run finished", {"ticks": str(self.tick), "wall_s": repr(wall_s)}
                )
        else:
            self._publish_tick()

    def _on_wall_tick(self) -> None:
        now = time.perf_counter_ns()
        if self.finished or self.fault:
            if self._wall_timer is not None:
                self._wall_timer.cancel()
            return
        if self._last_wall_ns is None:
            self._last_wall_ns = now
            self._publish_tick()  # tick 0
            return
        self._periods_ns.append(now - self._last_wall_ns)
        self._last_wall_ns = now
        missed = [a for a in self.axes if self._newest_tick[a] != self.tick]
        if missed:
            self.deadline_misses += 1
            for a in missed:
                self.misses_by_axis[a] += 1
        self._advance(dict(self._held))

    # ------------------------------------------------------------------ statistics, faults
    def wall_statistics(self) -> dict[str, float]:
        """Tick-period percentiles (ms), deadline misses, ticks (wall-clock mode)."""
        periods = np.asarray(self._periods_ns, dtype=float) * 1e-6
        stats = {
            "ticks": float(self.tick),
            "commands_received": float(self.commands_received),
            "deadline_misses": float(self.deadline_misses),
        }
        for a, n in self.misses_by_axis.items():
            stats[f"deadline_misses_{a}"] = float(n)
        if periods.size:
            for name, q in (("p50_ms", 50.0), ("p99_ms", 99.0), ("p99.9_ms", 99.9)):
                stats[name] = float(np.percentile(periods, q))
            stats["max_ms"] = float(periods.max())
        return stats

    def _report_wall(self, wall_s: float) -> None:
        stats = self.wall_statistics()
        stats["wall_s"] = wall_s
        text = ", ".join(f"{k} {v:.4g}" for k, v in stats.items())
        self.get_logger().info(f"wall-clock timing: {text}")
        level = DiagnosticStatus.OK if self.deadline_misses == 0 else DiagnosticStatus.WARN
        self.publish_diagnostic(level, "wall-clock timing", {k: f"{v:.6g}" for k, v in stats.items()})

    def publish_diagnostic(self, level: int, message: str, values: Mapping[str, str]) -> None:
        array = DiagnosticArray()
        # Sim time, like every message of the graph: the recorder logs it at this tick.
        self._stamp(self.tick, array.header.stamp)
        status = DiagnosticStatus(level=level, name="plant", message=message, hardware_id="drive_plant_sim")
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        array.status = [status]
        self.diag_pub.publish(array)

    def missing_commands(self) -> list[str]:
        return [f"/axis_{a}/command (axis {a})" for a in self.axes if a not in self._commands]

    def set_fault(self, reason: str) -> None:
        """Safe state: hold (no further step), zero held command; log + /diagnostics ERROR."""
        if self.fault:
            return
        self.fault = reason
        self._held = dict.fromkeys(self.axes, 0.0)
        self._commands = {}
        self.get_logger().error(f"FAULT at tick {self.tick}: {reason}; plant holds with zero command")
        self.publish_diagnostic(DiagnosticStatus.ERROR, reason, {"tick": str(self.tick)})

    def waiting_for_commands(self) -> bool:
        return self.started and not self.finished and not self.fault and self.clock_mode == "lockstep"

    def _check_watchdog(self) -> None:
        if self.waiting_for_commands() and time.monotonic() - self._last_progress > self.peer_timeout_s > 0:
            self.set_fault(
                f"no command for tick {self.tick} within peer_timeout_s = {self.peer_timeout_s} s from: "
                + ", ".join(self.missing_commands())
            )


def run_lockstep(node: PlantNode) -> int:
    """The fast loop (lockstep mode): returns the exit code."""
    node._start_timer.cancel()
    node._watchdog.cancel()
    with LockstepWaitSet(node, node.command_subs) as loop:
        startup = node.startup_timeout_s if node.startup_timeout_s > 0 else None
        if not loop.spin_until(node.ready_to_start, startup, poll_s=0.02):
            node.set_fault("peers not matched within startup_timeout_s: " + "; ".join(node.missing_peers()))
            return EXIT_FAULT
        node.start()
        timeout = node.peer_timeout_s if node.peer_timeout_s > 0 else None
        while not node.finished:
            tick = node.tick
            if not loop.spin_until(lambda tick=tick: node.tick != tick or node.finished, timeout):
                node._check_watchdog()
                node.set_fault(f"no command for tick {node.tick}: " + ", ".join(node.missing_commands()))
                loop.dispatch(0.2)  # let the diagnostic go out
                return EXIT_FAULT
        # Run over: idle (services and parameters still answered) until shut down.
        while True:
            loop.dispatch(1.0)


def main(args: Sequence[str] | None = None) -> int:
    """``plant --ros-args ...``: lockstep fast loop, or the wall timer under a normal executor."""
    rclpy.init(args=args)
    code = 0
    node = None
    try:
        node = PlantNode()
        if node.clock_mode == "lockstep":
            code = run_lockstep(node)
        else:
            executor = SingleThreadedExecutor()
            executor.add_node(node)
            while rclpy.ok() and not node.fault:
                executor.spin_once(timeout_sec=0.1)
            code = EXIT_FAULT if node.fault else 0
    except (KeyboardInterrupt, ExternalShutdownException, LockstepShutdown):
        code = EXIT_FAULT if node is not None and node.fault else 0
    except ValueError as exc:
        print(f"plant: {exc}", file=sys.stderr)
        code = 2
    finally:
        exit_if_teardown_hangs("plant", code)
        if node is not None:
            if node.clock_mode == "wall" and node.started and not node.finished:
                node._report_wall(time.perf_counter() - node._run_started)
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
