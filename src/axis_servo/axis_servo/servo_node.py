"""ROS 2 node "servo": the run-time controller of one axis (one process per axis, namespace /axis_<a>).

Contract: docs/node_graph.md. Buffers ``/cnc/reference`` by stamp (its axis picked by JointState name) and,
on ``/drive/feedback`` of tick k with the reference of tick k at hand, computes
``u = AxisController.update(ref_mm, xm_mm, wm)`` and publishes ``/axis_<a>/command`` then
``/axis_<a>/estimate``. The controller is reset to the reference of the first tick it computes (tick 0 in
lockstep), as the in-process engine does; the pairing is :class:`axis_servo.servo_runtime.TickPairing`.
A following-error trip at tick k (:mod:`axis_servo.following_error`) goes on ``/diagnostics`` and to the
plant's ``/plant/disable_amplifiers``, answered before the command of tick k (0 V) goes out; the plant
says when the amplifiers go off or on again (``/axis_<a>/amplifiers``, std_srvs/SetBool).

Parameters: every machine key under its dotted name and the servo's own ``axis`` and ``peer_timeout_s``
(:mod:`cnc_core.parameters`). ``axis`` may be left empty: the namespace ``/axis_<a>`` names it; a servo
outside such a namespace, or with an axis the machine lacks, refuses to start (one line, exit code 2). At
run time the strategy switches ``controller.disturbance_cancellation``, ``controller.zpetc``,
``controller.friction_feedforward`` and this axis' ``axes.<a>.friction_compensation_alpha`` may change
(checked by the schema, applied between ticks). Units on topics are SI: metres are turned into mm by
``* 1e3``, mm into metres by ``* 1e-3``.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping, Sequence
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool, Trigger

from axis_servo.build import axis_controller
from axis_servo.following_error import TRIP_STATUS_NAME, trip_line, trip_report, trip_values
from axis_servo.servo_runtime import TickPairing, apply_changes, describe_controller, resolve_axis
from cnc_core.timebase import period_ns, tick_to_stamp
from cnc_ros.contract import (
    AMPLIFIERS_SERVICE,
    BACKGROUND_READER_DEPTH,
    axis_topic,
    serialized_reader,
    topic,
)
from cnc_ros.diagnostics import DiagnosticStatus, RejectedInputs, diagnostic_array
from cnc_ros.guard import RejectedMessage, read_joints
from cnc_ros.lockstep import LockstepShutdown, LockstepWaitSet, call_service
from cnc_ros.parameters import accept_updates, declare_node_parameters
from cnc_ros.process import end_node_process, init_node_process, node_main
from cnc_ros.wire import JointStateEncoder

__all__ = ["EXIT_FAULT", "EXIT_USAGE", "ServoNode", "main"]

#: Exit codes: refused to start (parameters, axis), and a peer fault (a reference missing too long).
EXIT_USAGE = 2
EXIT_FAULT = 3

_REFERENCE = "/cnc/reference"
_FEEDBACK = "/drive/feedback"


class ServoNode(Node):
    """The servo of one axis. ``fault`` is None or the reason of the fault."""

    def __init__(self, node_name: str = "servo", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        config, run = declare_node_parameters(self, "servo")
        self.axis = resolve_axis(self.get_namespace(), run["axis"], config.axis_names)
        self.peer_timeout_s = run["peer_timeout_s"]
        self.controller = axis_controller(config, self.axis, config.default_strategy())
        self.period_ns = period_ns(config.sample_period_s)
        accept_updates(self, "servo", config.axis_names, self._apply)
        topics = ((JointState, "/axis_{axis}/command"), (JointState, "/axis_{axis}/estimate"))
        topics += ((DiagnosticArray, "/diagnostics"),)
        self.command_pub, self.estimate_pub, self.diagnostics_pub = (
            self.create_publisher(kind, axis_topic(name, self.axis), topic(name).qos) for kind, name in topics
        )
        self.disable_amplifiers = self.create_client(Trigger, "/plant/disable_amplifiers")
        self.create_service(SetBool, AMPLIFIERS_SERVICE.format(axis=self.axis), self._on_amplifiers)
        self.tripped_at: int | None = None
        # Serialized messages both ways (cnc_ros.wire): rclpy's message conversions cost more
        # per tick than the controller. The reference reader keeps the whole lookahead a late match gets.
        self.reference_sub = serialized_reader(
            self, JointState, _REFERENCE, self._on_reference, BACKGROUND_READER_DEPTH
        )
        self.feedback_sub = serialized_reader(self, JointState, _FEEDBACK, self._on_feedback)
        self._command_encoder = JointStateEncoder([self.axis], 0, 0, 1)
        self._estimate_encoder = JointStateEncoder([self.axis], 1, 1, 1)
        self.pairing = TickPairing()
        self.known_axes = frozenset(config.axis_names)
        stamp = lambda: tick_to_stamp(self.pairing.next_tick or 0, self.period_ns)  # noqa: E731
        self.rejected = RejectedInputs(
            self.get_logger(), self.diagnostics_pub, f"axis_{self.axis}", "axis_servo", stamp
        )
        self.fault: str | None = None
        self._watchdog = self.create_timer(0.1, self.check_peers)
        self.get_logger().info(describe_controller(self.axis, self.controller))

    def _apply(self, changes: Mapping[str, Any]) -> None:
        """Run-time changes the schema accepted: the strategy switches and this axis' α."""
        for line in apply_changes(self.controller, self.axis, changes):
            self.get_logger().info(line)

    def _on_amplifiers(self, request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
        """The plant, between two ticks: the amplifiers on or off from the tick it took our command of."""
        self.controller.set_amplifiers_enabled(request.data)
        response.success, response.message = True, "on" if request.data else "off"
        return response

    # ------------------------------------------------------------------ messages
    def _axis_sample(self, topic: str, data: bytes, fields: tuple[str, ...]) -> tuple[int, tuple] | None:
        """``(tick, values)`` of this axis in a serialized JointState (``values[f][0]``: field ``fields[f]``);
        None when refused (:mod:`cnc_ros.guard`: counted, logged at a bounded rate, never used)."""
        try:
            return read_joints(data, (self.axis,), fields, self.known_axes, self.period_ns)
        except RejectedMessage as exc:
            self.rejected.reject(topic, exc.kind, str(exc))
            if topic == _FEEDBACK:
                self.pairing.note_refused_feedback(exc.tick, str(exc))
            return None

    def _on_reference(self, data: bytes) -> None:
        """A serialized ``/cnc/reference`` (sensor_msgs/JointState)."""
        sample = self._axis_sample(_REFERENCE, data, ("position",))
        if sample is None:
            return
        k, ((position_m,),) = sample
        if problem := self.pairing.reference_problem(k):
            self.rejected.reject(_REFERENCE, "stamp", problem)
        elif self.pairing.add_reference(k, position_m * 1e3):
            self._run_pending()

    def _on_feedback(self, data: bytes) -> None:
        """A serialized ``/drive/feedback`` (sensor_msgs/JointState)."""
        sample = self._axis_sample(_FEEDBACK, data, ("position", "velocity"))
        if sample is None:
            return
        k, ((position_m,), (velocity_rad_s,)) = sample
        problem = self.pairing.feedback_problem(k)
        if problem:
            self.rejected.reject(_FEEDBACK, "stamp", problem)
            return
        self.pairing.add_feedback(k, position_m * 1e3, velocity_rad_s)
        self._run_pending()

    def _run_pending(self) -> None:
        pop_ready = self.pairing.pop_ready
        while not self.fault:
            ready = pop_ready()
            if ready is None:
                return  # no feedback left, or the reference of the earliest one is still to come
            k, ref_mm, xm_mm, wm, expected = ready
            if expected is None:
                self.controller.reset(ref_mm)  # as the engine: reset to the reference of the first tick
            elif k != expected:
                self.get_logger().warn(f"feedback jumped from tick {expected} to {k}")
            self._compute(k, ref_mm, xm_mm, wm)

    def _compute(self, k: int, ref_mm: float, xm_mm: float, wm: float) -> None:
        out = self.controller.update(ref_mm, xm_mm, wm)
        sec, nanosec = tick_to_stamp(k, self.period_ns)
        if self.tripped_at is None and self.controller.following_error_trip is not None:
            self._trip(k, (sec, nanosec))
        self.command_pub.publish(self._command_encoder.encode(sec, nanosec, (), (), (out.command_v,)))
        x, w, d = out.estimated_position_mm * 1e-3, out.estimated_velocity_rad_s, out.estimated_disturbance_v
        self.estimate_pub.publish(self._estimate_encoder.encode(sec, nanosec, (x,), (w,), (d,)))

    def _trip(self, k: int, stamp: tuple[int, int]) -> None:
        """The following error tripped at tick k: report it; the plant disables the amplifiers before
        this tick's command (0 V) is sent, so that it applies it disabled, as the engine."""
        self.tripped_at = k
        report = trip_report(self.axis, k, self.controller.following_error_trip)
        self.get_logger().error(f"FAULT: {trip_line(report)}")
        status = (TRIP_STATUS_NAME, f"axis_{self.axis}", DiagnosticStatus.ERROR, trip_line(report))
        self.diagnostics_pub.publish(diagnostic_array(*status, trip_values(report), stamp))
        if call_service(self.disable_amplifiers, Trigger.Request(), timeout_s=5.0) is None:
            self.get_logger().error("no answer from /plant/disable_amplifiers: the command alone is 0 V")

    # ------------------------------------------------------------------ peers
    def check_timeout(self) -> bool:
        """Fault if a feedback waited for its reference longer than ``peer_timeout_s``; True if faulted."""
        if self.fault:
            return True
        k = self.pairing.overdue_tick(self.peer_timeout_s)
        refused = self.pairing.refused_overdue()
        if k is None and refused is None:
            return False
        self.fault = refused or (
            f"no /cnc/reference for tick {k} (axis {self.axis}) "
            f"within peer_timeout_s = {self.peer_timeout_s} s"
        )
        self.get_logger().error(f"FAULT (axis {self.axis}): {self.fault}; no command sent (the plant holds)")
        if refused and call_service(self.disable_amplifiers, Trigger.Request(), timeout_s=1.0) is None:
            self.get_logger().error("no answer from /plant/disable_amplifiers")
        return True

    def report_waiting(self) -> None:
        """Say what the servo waits for while nothing arrives; publish the refused inputs' counts."""
        self.rejected.publish()
        what = self.pairing.waiting_for()
        if what is not None:
            references = self.reference_sub.get_publisher_count()
            feedback = self.feedback_sub.get_publisher_count()
            self.get_logger().info(
                f"waiting for {what}; publishers matched: {_REFERENCE} {references}, {_FEEDBACK} {feedback}"
            )

    def check_peers(self) -> bool:
        """The watchdog under an ordinary executor: the peer timeout and the waiting report."""
        if self.check_timeout():
            return True
        self.report_waiting()
        return False


def run_lockstep(node: ServoNode) -> int:
    """The fast loop: returns the exit code. A dispatch that took nothing (0.1 s idle) reports waiting."""
    node._watchdog.cancel()
    with LockstepWaitSet(node, [node.feedback_sub, node.reference_sub]) as loop:
        while True:
            taken = loop.dispatch(0.1)
            waiting = node.pairing.pending_since_s is not None or node.pairing.refused is not None
            if waiting and node.check_timeout():
                return EXIT_FAULT
            if not taken:
                node.report_waiting()


@node_main
def main(args: Sequence[str] | None = None) -> int:
    """``servo --ros-args -r __ns:=/axis_x [--params-file P]``: the lockstep fast loop."""
    init_node_process(args)
    node, code = None, 0
    try:
        node = ServoNode()
        code = run_lockstep(node)
    except ValueError as exc:
        if node is not None:
            raise  # not a start-up refusal
        print(f"servo: {exc}", file=sys.stderr)  # a parameter, the axis or the design is unusable
        code = EXIT_USAGE
    except (KeyboardInterrupt, ExternalShutdownException, LockstepShutdown):
        code = EXIT_FAULT if node is not None and node.fault else 0
    finally:
        end_node_process(node)
    return code


if __name__ == "__main__":
    sys.exit(main())
