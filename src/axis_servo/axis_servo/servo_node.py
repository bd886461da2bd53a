"""ROS 2 node "servo": the run-time controller of one axis (one process per axis, namespace /axis_<a>).

Contract: docs/node_graph.md. Buffers ``/cnc/reference`` by stamp (its axis picked by JointState name) and,
on ``/drive/feedback`` of tick k with the reference of tick k at hand, computes
``u = AxisController.update(ref_mm, xm_mm, wm)`` and publishes ``command`` then ``estimate`` (relative
names: ``/axis_<a>/command``, ``/axis_<a>/estimate``). The controller is reset to the reference of the first
tick it computes (tick 0 in lockstep), as the in-process engine does.

Parameters: ``axis`` (read-only), the strategy switches ``disturbance_cancellation``, ``zpetc``,
``friction_feedforward`` and ``friction_compensation_alpha`` (changeable at run time, validated), the design
settings and the physical model (read-only; their names are machine.yaml's, defaults the paper's x / y values
for axis x / y). Units on topics are SI: metres are turned into mm by ``* 1e3``, mm into metres by ``* 1e-3``.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from typing import Any

import rclpy
from rcl_interfaces.msg import SetParametersResult
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from axis_servo.axis_model import AxisModelParameters
from axis_servo.controller import AxisController, DacSettings, FrictionFeedforward
from axis_servo.design import ServoDesignSettings, design_servo
from cnc_core.friction import FrictionParameters
from cnc_core.strategy import ControlStrategy
from cnc_core.timebase import period_ns, stamp_to_tick, tick_to_stamp
from cnc_ros.lockstep import LockstepShutdown, LockstepWaitSet, exit_if_teardown_hangs
from cnc_ros.wire import JointStateEncoder, WireFormatError, decode_joint_state
from drive_plant_sim.plant_node import (
    AXIS_DEFAULTS,
    AXIS_PARAMETERS,
    EXIT_FAULT,
    LOCKSTEP_QOS,
    RECORD_QOS,
    ParamSpec,
    declare,
)

__all__ = ["DESIGN_PARAMETERS", "MODEL_PARAMETERS", "ServoNode", "main"]

#: QoS of /cnc/reference (transient local: the interpolator's first burst reaches late joiners).
REFERENCE_QOS = QoSProfile(
    depth=30000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
    history=HistoryPolicy.KEEP_LAST,
)

#: The controller's model of the axis (read-only): the keys of AXIS_PARAMETERS the servo uses.
MODEL_PARAMETERS = (
    "amplifier_gain_a_per_v",
    "torque_constant_nm_per_a",
    "inertia_kg_m2",
    "viscous_friction_nm_s_per_rad",
    "screw_pitch_mm",
    "dac_bits",
    "dac_range_v",
) + tuple(k for k in AXIS_PARAMETERS if k.startswith("friction."))

#: Design settings (read-only): name -> (spec, default). Names follow machine.yaml's ``controller`` block.
DESIGN_PARAMETERS: dict[str, tuple[ParamSpec, Any]] = {
    "sample_period_s": (ParamSpec(float, "Ts (s)", 1e-6, 1.0), 0.001),
    "bandwidth_hz": (ParamSpec(float, "fc of the pole placement, Eq. 7 (Hz), below Nyquist", 0.0, 1e6), 30.0),
    "damping_ratio": (ParamSpec(float, "ζc of Eq. 7, in (0, 1)", 0.0, 1.0), 0.7),
    "kalman.dac_noise_variance_v2": (ParamSpec(float, "Rũ (V²), > 0", 0.0, 1e6), 7.7610e-9),
    "kalman.disturbance_variance_v2": (ParamSpec(float, "Rwd (V²), > 0", 0.0, 1e6), 0.01),
    "kalman.encoder_noise_variance_mm2": (ParamSpec(float, "Rx̃ (mm²), > 0", 0.0, 1e6), 4.9671e-7),
    "kalman.tachometer_noise_variance_rad2_s2": (ParamSpec(float, "Rw̃ ((rad/s)²), > 0", 0.0, 1e6), 0.05),
    "zpetc_zero_damping_threshold": (ParamSpec(float, "zeros damped less stay uncancelled", 0.0, 1.0), 0.5),
    "friction_deadband_rad_s": (ParamSpec(float, "Ωr of Eq. 33 (rad/s)", 0.0, 1e3), 1.0e-3),
}

_SWITCHES = {
    "disturbance_cancellation": "DC: feed the disturbance estimate back (Eq. 6)",
    "zpetc": "ZPETC in the reference channel (Eq. 29)",
    "friction_feedforward": "FFRIC: friction feedforward (Eq. 33)",
}
_ALPHA = ParamSpec(float, "α of Eq. 33, share of the friction model fed forward, in [0, 2]", 0.0, 2.0)


class ServoNode(Node):
    """The servo of one axis. ``fault`` is None or the reason of the fault."""

    def __init__(self, node_name: str = "servo", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        p = ParamSpec
        self.axis = declare(self, "axis", "x", p(str, "the axis this servo controls (x, y, ...)"))
        defaults = AXIS_DEFAULTS.get(self.axis, AXIS_DEFAULTS["x"])
        model = {k: declare(self, k, defaults[k], AXIS_PARAMETERS[k]) for k in MODEL_PARAMETERS}
        design = {k: declare(self, k, d, spec) for k, (spec, d) in DESIGN_PARAMETERS.items()}
        switches = {k: declare(self, k, True, p(bool, d), read_only=False) for k, d in _SWITCHES.items()}
        alpha = declare(
            self, "friction_compensation_alpha", defaults["friction_compensation_alpha"], _ALPHA, False
        )
        self.peer_timeout_s = declare(
            self,
            "peer_timeout_s",
            5.0,
            p(float, "fault when a tick's reference is missing this long (s)", 0.0, 1e6),
        )
        if not 0.0 < design["damping_ratio"] < 1.0:
            raise ValueError(f"damping_ratio must be in (0, 1), got {design['damping_ratio']}")
        params = AxisModelParameters(**{k: float(model[k]) for k in MODEL_PARAMETERS[:5]})
        settings = ServoDesignSettings(
            sample_period_s=design["sample_period_s"],
            bandwidth_hz=design["bandwidth_hz"],
            damping_ratio=design["damping_ratio"],
            dac_noise_variance_v2=design["kalman.dac_noise_variance_v2"],
            disturbance_variance_v2=design["kalman.disturbance_variance_v2"],
            encoder_noise_variance_mm2=design["kalman.encoder_noise_variance_mm2"],
            tachometer_noise_variance_rad2_s2=design["kalman.tachometer_noise_variance_rad2_s2"],
            zpetc_zero_damping_threshold=design["zpetc_zero_damping_threshold"],
        )
        self._friction = FrictionParameters(
            **{
                k.removeprefix("friction."): float(model[k])
                for k in MODEL_PARAMETERS
                if k.startswith("friction.")
            }
        )
        self._deadband = design["friction_deadband_rad_s"]
        self._kakt = float(model["amplifier_gain_a_per_v"]) * float(model["torque_constant_nm_per_a"])
        self.design = design_servo(params, settings)
        self.controller = AxisController(
            self.design,
            ControlStrategy(**switches),
            self._ffric(alpha),
            DacSettings(bits=model["dac_bits"], range_v=float(model["dac_range_v"])),
        )
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.period_ns = period_ns(settings.sample_period_s)

        self.command_pub = self.create_publisher(JointState, "command", LOCKSTEP_QOS)
        self.estimate_pub = self.create_publisher(JointState, "estimate", RECORD_QOS)
        # Serialized messages both ways (cnc_ros.wire): rclpy's message conversions cost more
        # per tick than the controller.
        self.reference_sub = self.create_subscription(
            JointState, "/cnc/reference", self._on_reference, REFERENCE_QOS, raw=True
        )
        self.feedback_sub = self.create_subscription(
            JointState, "/drive/feedback", self._on_feedback, LOCKSTEP_QOS, raw=True
        )
        self._command_encoder = JointStateEncoder([self.axis], 0, 0, 1)
        self._estimate_encoder = JointStateEncoder([self.axis], 1, 1, 1)
        self._references: dict[int, float] = {}  # tick -> reference (mm)
        # tick -> (xm mm, wm rad/s) waiting for the reference of that tick
        self._pending: dict[int, tuple[float, float]] = {}
        self._pending_since: float | None = None
        self._joint_index: dict[str, int] = {}  # topic -> index of this axis among the names
        self.next_tick: int | None = None  # the tick expected next (None before the first)
        self.ticks_computed = 0
        self.fault: str | None = None
        self._watchdog = self.create_timer(0.1, self.check_timeout)
        self.get_logger().info(
            f"servo of axis {self.axis}: strategy {self.controller.strategy}, alpha {alpha}, "
            f"delay {self.controller.delay_steps} tick(s)"
        )

    # ------------------------------------------------------------------ parameters
    def _ffric(self, alpha: float) -> FrictionFeedforward:
        return FrictionFeedforward(
            friction=self._friction,
            alpha=float(alpha),
            deadband_rad_s=self._deadband,
            volts_to_torque_nm_per_v=self._kakt,
        )

    def _on_set_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        strategy = self.controller.strategy
        values = {
            "disturbance_cancellation": strategy.disturbance_cancellation,
            "zpetc": strategy.zpetc,
            "friction_feedforward": strategy.friction_feedforward,
        }
        alpha = None
        for param in parameters:
            if param.name in values:
                if param.type_ != Parameter.Type.BOOL:
                    return SetParametersResult(successful=False, reason=f"{param.name} must be a bool")
                values[param.name] = bool(param.value)
            elif param.name == "friction_compensation_alpha":
                if param.type_ != Parameter.Type.DOUBLE:
                    return SetParametersResult(
                        successful=False, reason="friction_compensation_alpha must be a double"
                    )
                if not 0.0 <= param.value <= 2.0:
                    return SetParametersResult(
                        successful=False,
                        reason=f"friction_compensation_alpha = {param.value} is outside [0, 2]",
                    )
                alpha = float(param.value)
        new = ControlStrategy(**values)
        if new != strategy:
            self.controller.set_strategy(new)
            self.get_logger().info(f"strategy now {new}, delay {self.controller.delay_steps} tick(s)")
        if alpha is not None:
            self.controller.set_friction_feedforward(self._ffric(alpha))
            self.get_logger().info(f"friction_compensation_alpha now {alpha}")
        return SetParametersResult(successful=True)

    # ------------------------------------------------------------------ messages
    def _axis_sample(self, topic: str, data: bytes, with_velocity: bool) -> tuple[int, float, float] | None:
        """``(tick, position m, velocity)`` of this axis in a serialized JointState; None (logged) if absent.

        The index of the axis among the names is kept per topic: the names do not change from tick to
        tick, but they are checked on every message.
        """
        try:
            sec, nanosec, names, position, velocity, _effort = decode_joint_state(data)
        except (WireFormatError, UnicodeDecodeError) as exc:
            self.get_logger().warn(f"{topic}: not a JointState ({exc}): ignored")
            return None
        i = self._joint_index.get(topic)
        if i is None or i >= len(names) or names[i] != self.axis:
            if self.axis not in names:
                self.get_logger().warn(f"{topic} has no joint {self.axis!r} (names {list(names)})", once=True)
                return None
            i = self._joint_index[topic] = names.index(self.axis)
        if i >= len(position) or (with_velocity and i >= len(velocity)):
            self.get_logger().warn(
                f"{topic} without the position or velocity of joint {self.axis!r}: ignored"
            )
            return None
        return stamp_to_tick(sec, nanosec, self.period_ns), position[i], velocity[i] if with_velocity else 0.0

    def _on_reference(self, data: bytes) -> None:
        """A serialized ``/cnc/reference`` (sensor_msgs/JointState)."""
        sample = self._axis_sample("/cnc/reference", data, with_velocity=False)
        if sample is None:
            return
        k, position_m, _ = sample
        if self.next_tick is not None and k < self.next_tick:
            return  # already past it
        self._references[k] = position_m * 1e3
        if self._pending:
            self._run_pending()

    def _on_feedback(self, data: bytes) -> None:
        """A serialized ``/drive/feedback`` (sensor_msgs/JointState)."""
        sample = self._axis_sample("/drive/feedback", data, with_velocity=True)
        if sample is None:
            return
        k, position_m, velocity_rad_s = sample
        if self.next_tick is not None and k < self.next_tick:
            self.get_logger().warn(f"feedback of tick {k} again (expected {self.next_tick}): ignored")
            return
        self._pending[k] = (position_m * 1e3, velocity_rad_s)
        if self._pending_since is None:
            self._pending_since = time.monotonic()
        self._run_pending()

    def _run_pending(self) -> None:
        while self._pending and not self.fault:
            k = min(self._pending)
            ref = self._references.get(k)
            if ref is None:
                return  # wait for the reference of tick k
            xm, wm = self._pending.pop(k)
            if self.next_tick is None:
                self.controller.reset(ref)  # as the engine: reset to the reference of the first tick
            elif k != self.next_tick:
                self.get_logger().warn(f"feedback jumped from tick {self.next_tick} to {k}")
            self._compute(k, ref, xm, wm)
            refs = self._references
            refs.pop(k, None)
            # References arrive in tick order, so the stale ones are at the front of the dict; scanning
            # the whole dict instead would cost the whole lookahead (10 000 entries) every tick.
            while refs:
                oldest = next(iter(refs))
                if oldest > k:
                    break
                del refs[oldest]
            self.next_tick = k + 1
            self._pending_since = time.monotonic() if self._pending else None

    def _compute(self, k: int, ref_mm: float, xm_mm: float, wm: float) -> None:
        out = self.controller.update(ref_mm, xm_mm, wm)
        sec, nanosec = tick_to_stamp(k, self.period_ns)
        self.command_pub.publish(self._command_encoder.encode(sec, nanosec, (), (), (out.command_v,)))
        self.estimate_pub.publish(
            self._estimate_encoder.encode(
                sec,
                nanosec,
                (out.estimated_position_mm * 1e-3,),
                (out.estimated_velocity_rad_s,),
                (out.estimated_disturbance_v,),
            )
        )
        self.ticks_computed += 1

    # ------------------------------------------------------------------ faults
    def check_timeout(self) -> bool:
        """Fault if a feedback waited for its reference longer than ``peer_timeout_s``; True if faulted."""
        if self.fault:
            return True
        since = self._pending_since
        if since is not None and self.peer_timeout_s > 0 and time.monotonic() - since > self.peer_timeout_s:
            k = min(self._pending)
            self.fault = (
                f"no /cnc/reference for tick {k} (axis {self.axis}) "
                f"within peer_timeout_s = {self.peer_timeout_s} s"
            )
            self.get_logger().error(f"FAULT: {self.fault}; no command sent for it (the plant holds)")
            return True
        return False


def run_lockstep(node: ServoNode) -> int:
    """The fast loop: returns the exit code."""
    node._watchdog.cancel()
    with LockstepWaitSet(node, [node.feedback_sub, node.reference_sub]) as loop:
        while True:
            loop.dispatch(0.1)
            if node._pending_since is not None and node.check_timeout():
                return EXIT_FAULT


def main(args: Sequence[str] | None = None) -> int:
    """``servo --ros-args -r __ns:=/axis_x -p axis:=x ...``: the lockstep fast loop."""
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = ServoNode()
        code = run_lockstep(node)
    except (KeyboardInterrupt, ExternalShutdownException, LockstepShutdown):
        code = EXIT_FAULT if node is not None and node.fault else 0
    except ValueError as exc:
        print(f"servo: {exc}", file=sys.stderr)
        code = 2
    finally:
        exit_if_teardown_hangs("servo", code)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
