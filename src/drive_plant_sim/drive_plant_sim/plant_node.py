"""ROS 2 node "plant": the feed drives of every axis, the owner of /clock and of the lockstep tick.

Contract: docs/node_graph.md. Tick k: ``/drive/feedback``, ``/clock``, ``/drive/true_state`` of k; with
u(k) of every axis in (lockstep) or at the next wall-timer tick, a step over [k·Ts, (k+1)·Ts); after
``ticks`` ticks the final ``/clock`` and ``/diagnostics``. A lifecycle node; amplifier enable: ``~/estop``,
``~/reset``, ``~/start``, ``~/disable_amplifiers`` (std_srvs/Trigger). Run loops: :mod:`.plant_process`."""

from __future__ import annotations

import time
from collections.abc import Mapping
from functools import partial
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger

from cnc_core.timebase import period_ns, tick_to_stamp
from cnc_ros.contract import contract_topics, read_recorder_progress, serialized_reader, topic
from cnc_ros.diagnostics import DiagnosticStatus, RejectedInputs, diagnostic_array
from cnc_ros.guard import RejectedMessage, read_joints
from cnc_ros.lockstep import AmplifierStateLink
from cnc_ros.parameters import declare_node_parameters
from cnc_ros.wire import JointStateEncoder, encode_clock
from drive_plant_sim.build import configured_drive_plant, initial_positions_mm
from drive_plant_sim.enable import SERVICES
from drive_plant_sim.lifecycle import PlantLifecycle
from drive_plant_sim.ticking import StartGate, recorder_backpressure, tick_book

__all__ = ["EXIT_FAULT", "PlantNode"]

#: Exit code of a node that faulted (a peer missing at start-up or during the run).
EXIT_FAULT = 3


class PlantNode(LifecycleNode):
    """The plant node (see the module docstring). ``fault`` is None or the reason of the fault."""

    def __init__(self, node_name: str = "plant", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        config, run = declare_node_parameters(self, "plant")
        self.axes = config.axis_names
        self.clock_mode = run["clock_mode"]
        self.autostart = run["autostart"]
        self.sample_period_s, self.period_ns = config.sample_period_s, period_ns(config.sample_period_s)
        # Checked now, whatever the lifecycle does later: a bad parameter is exit 2 at once.
        initial_mm = initial_positions_mm(self.axes, run["initial_positions_m"])
        self.machine = PlantLifecycle(partial(configured_drive_plant, config, run, initial_mm))
        self.lifecycle_error = ""  #: why the last transition failed
        self.gate = StartGate(self.axes, run["wait_for_subscribers"], run["startup_timeout_s"])
        self.book = tick_book(self.clock_mode, self.axes, run, config.sample_period_s)
        self.feedback_pub = self._publisher(JointState, "/drive/feedback")
        self.clock_pub = self._publisher(Clock, "/clock")
        self.true_pub = self._publisher(JointState, "/drive/true_state")
        self.diag_pub = self._publisher(DiagnosticArray, "/diagnostics")  # latched: late readers get it too
        command = "/axis_{axis}/command"
        self.command_subs = [
            serialized_reader(self, JointState, command, partial(self._on_command, a), axis=a)
            for a in self.axes
        ]
        per_tick = [t for t, spec in contract_topics(self.axes).items() if spec.per_tick]
        self.recorder = recorder_backpressure(per_tick, self.clock_mode, run)
        self.progress_sub = serialized_reader(self, String, "/recorder/progress", self._on_recorder_progress)
        stamp = lambda: tick_to_stamp(self.book.tick, self.period_ns)  # noqa: E731
        self.rejected = RejectedInputs(self.get_logger(), self.diag_pub, "plant", "drive_plant_sim", stamp)
        self._feedback_encoder = JointStateEncoder(self.axes, *[len(self.axes)] * 2, 0)
        self._true_encoder = JointStateEncoder(self.axes, *[len(self.axes)] * 3)
        # fault: None or why; tick_held: the tick waits for the recorder (run_lockstep publishes it)
        self.fault, self.tick_held, self.run_started_s = None, False, 0.0
        for name, event in SERVICES.items():
            self.create_service(Trigger, f"~/{name}", partial(self.on_enable_event, event))
        self.servo_amplifiers = AmplifierStateLink(self, self.axes)
        settings = ", ".join(f"{k} {run[k]}" for k in ("seed", "ticks", "clock_mode", "cutting"))
        self.get_logger().info(f"axes {list(self.axes)}, {settings}; waiting for {self.gate.describe()}")

    # ------------------------------------------------------------------ lifecycle (drive_plant_sim.lifecycle)
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self._transition(self.machine.configure(self.book.started))

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        problem, change = self.machine.activate()
        self._report_amplifiers(change, "activate")
        return self._transition(problem)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """A faulted plant goes to error processing instead."""
        self._report_amplifiers(self.machine.deactivate(), "deactivate")
        return TransitionCallbackReturn.ERROR if self.fault else TransitionCallbackReturn.SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """The fault's safe state (amplifiers latched off, nothing stepped) is kept; -> unconfigured."""
        self.get_logger().error(f"error processing: {self.fault or 'a transition failed'}")
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        ticking = self.book.started and not self.book.finished and not self.fault
        return self._transition(self.machine.cleanup(ticking))

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Amplifiers off; a run under way ends at this tick, reported as a finished one is ("run
        interrupted"), and the process stays up with its publishers, which deliver what they sent."""
        self.machine.shutdown()
        if self.book.started and not self.book.finished:
            self.book.stop()
            self.tick_held = False
            self.get_logger().warn(f"lifecycle shutdown: run interrupted at tick {self.book.tick}")
            wall_s = repr(time.perf_counter() - self.run_started_s)
            values = {"ticks": str(self.book.tick), "wall_s": wall_s, "interrupted": "true"}
            self.publish_diagnostic(DiagnosticStatus.WARN, "run interrupted", values)
        return TransitionCallbackReturn.SUCCESS

    def _transition(self, problem: str | None) -> TransitionCallbackReturn:
        if problem is None:
            return TransitionCallbackReturn.SUCCESS
        self.lifecycle_error = problem
        self.get_logger().error(problem)
        return TransitionCallbackReturn.FAILURE

    def _report_amplifiers(self, change: str | None, transition: str) -> None:
        """A disable goes on /diagnostics (an activation's enable, the normal start: ~/transition_event)."""
        if change:
            self.get_logger().info(f"{change}: lifecycle {transition}")
            if not self.machine.enable.amplifiers_enabled:
                self.publish_diagnostic(DiagnosticStatus.WARN, change, {}, "plant/amplifiers")

    def _publisher(self, msg_type: type, name: str):
        return self.create_publisher(msg_type, name, topic(name).qos)

    def ready_to_start(self) -> bool:
        """Active, every peer matched for the settle time; what is missing is logged; fault on timeout."""
        if not self.machine.active:
            return False
        readers = self.feedback_pub.get_subscription_count(), self.true_pub.get_subscription_count()
        publishers = {a: s.get_publisher_count() for a, s in zip(self.axes, self.command_subs, strict=True)}
        ready, report, fault = self.gate.check(
            *readers, publishers, time.monotonic(), self.servo_amplifiers.missing()
        )
        if report:
            self.get_logger().info(report)
        if fault:
            self.set_fault(fault)
        return ready

    def start(self) -> None:
        """Start the run: in lockstep tick 0 goes out now (on the wall clock, at the first timer tick)."""
        self.book.start()
        self.run_started_s = time.perf_counter()
        self.get_logger().info("peers matched: starting at tick 0")
        if self.clock_mode == "lockstep":
            self.publish_tick()

    def publish_tick(self) -> None:
        """The current tick's feedback, /clock and true state."""
        sec, nanosec = tick_to_stamp(self.book.tick, self.period_ns)
        encoder_m, tach_rad_s, true_m, true_rad_s, disturbance_nm = self.machine.tick_signals()
        # The feedback first: the servos compute u(k) while the plant publishes the rest of tick k.
        self.feedback_pub.publish(self._feedback_encoder.encode(sec, nanosec, encoder_m, tach_rad_s, ()))
        self.clock_pub.publish(encode_clock(sec, nanosec))
        self.true_pub.publish(self._true_encoder.encode(sec, nanosec, true_m, true_rad_s, disturbance_nm))

    def _on_command(self, axis: str, data: bytes) -> None:
        """A serialized ``/axis_<axis>/command`` (sensor_msgs/JointState); a refused one is never used."""
        if self.fault or self.book.finished:
            return
        try:
            tick, (effort,) = read_joints(data, (axis,), ("effort",), (axis,), self.period_ns)
        except RejectedMessage as exc:
            self.rejected.reject(f"/axis_{axis}/command", exc.kind, str(exc))
            self.book.note_rejected(axis, exc.tick, str(exc))
            return
        if problem := self.book.offer(axis, tick, effort[0]):
            self.rejected.reject(f"/axis_{axis}/command", "stamp", problem)
        elif self.book.due():
            self.advance()

    def _on_recorder_progress(self, data: bytes) -> None:
        try:
            progress = read_recorder_progress(data)
        except ValueError as exc:
            self.rejected.reject("/recorder/progress", "malformed", str(exc))
            return
        self.recorder.on_progress(progress.counts, progress.publishers)

    def publish_held_tick(self) -> None:
        """Publish the tick held back for the recorder (by :mod:`drive_plant_sim.plant_process`)."""
        self.tick_held = False
        self.book.resume()
        self.publish_tick()

    def advance(self) -> None:
        """Step the drives over the current tick with the commands in; publish the next tick or end."""
        self.servo_amplifiers.tell(self.machine.enable.amplifiers_enabled)  # what u(k) met, before k + 1
        self.machine.plant.step(self.book.advance())
        if not self.book.finished:
            if self.recorder.holds_back(self.book.tick):
                self.tick_held = True  # published by the lockstep loop once the recorder caught up
            else:
                self.publish_tick()
            return
        self.clock_pub.publish(encode_clock(*tick_to_stamp(self.book.tick, self.period_ns)))
        wall_s = time.perf_counter() - self.run_started_s
        self.get_logger().info(f"finished after {self.book.tick} ticks in {wall_s:.3f} s")
        if self.clock_mode == "wall":
            self.report_wall(wall_s)
        else:
            values = {"ticks": str(self.book.tick), "wall_s": repr(wall_s)}
            values["recorder_waits"] = str(self.recorder.waits)
            self.publish_diagnostic(DiagnosticStatus.OK, "run finished", values)

    def report_wall(self, wall_s: float) -> None:
        """Log and publish the wall-clock statistics (deadline misses make it a WARN)."""
        line, on_time, values = self.book.report(wall_s)
        self.get_logger().info(line)
        level = DiagnosticStatus.OK if on_time else DiagnosticStatus.WARN
        self.publish_diagnostic(level, "wall-clock timing", values)

    def publish_diagnostic(self, level: int, message: str, values: Mapping[str, str], name="plant") -> None:
        stamp = tick_to_stamp(self.book.tick, self.period_ns)
        self.diag_pub.publish(diagnostic_array(name, "drive_plant_sim", level, message, values, stamp))
        self.rejected.publish()

    def on_enable_event(self, event: str, _request, response: Trigger.Response) -> Trigger.Response:
        """An enable service (:data:`drive_plant_sim.enable.SERVICES`), acting from the current tick on."""
        problem, change = self.machine.request(event)
        response.success, response.message = problem is None, problem or self.machine.enable.state
        if change:  # its own status name: the "plant" status is the run's figures
            self.get_logger().warn(change)
            level = DiagnosticStatus.OK if self.machine.enable.amplifiers_enabled else DiagnosticStatus.ERROR
            self.publish_diagnostic(level, change, {}, "plant/amplifiers")
        return response

    def set_fault(self, reason: str) -> None:
        """Safe state: hold (no further step), zero held command, amplifiers off; log + /diagnostics ERROR."""
        if self.fault:
            return
        self.fault = reason
        self.book.clear()
        self.get_logger().error(f"FAULT at tick {self.book.tick}: {reason}; plant holds with zero command")
        self.publish_diagnostic(DiagnosticStatus.ERROR, reason, {"tick": str(self.book.tick)})
        self.on_enable_event("fault", None, Trigger.Response())  # amplifiers latched off until reset+start
        if self.machine.active:  # the lifecycle's error processing: -> unconfigured, the safe state kept
            self.trigger_deactivate()
