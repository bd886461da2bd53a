"""The interpolator node: publishes the sampled reference of a toolpath ahead of the plant's clock.

Node ``interpolator`` (docs/node_graph.md). It publishes on ``/cnc/reference`` (sensor_msgs/JointState)
the reference of tick ``k`` stamped ``k · Ts``: ``name = ["x", "y"]``, ``position`` in metres,
``velocity`` in m/s, ``effort`` empty. Which ticks go out when, and what they hold, is
:class:`~cnc_interpolator.lookahead.ReferenceStream`'s: as soon as it starts the node publishes what it
allows for clock -1 (with the defaults the whole of a program shorter than 10 s, so that a run sends
no reference during the motion); then, whenever it sees ``/clock`` = ``k · Ts``, what it allows for
``k``. Past the end of the program the end point is held at rest for as long as the clock goes on.
Until the first ``/clock`` it says every few seconds that it waits for it.

Parameters: every machine key (:mod:`cnc_core.parameters`; ``trajectory.*``,
``simulation.dwell_before_s`` and ``simulation.dwell_after_s`` and ``sample_period_s`` shape the
reference) and its own ``path``, ``lookahead_ticks``, ``hold_lookahead_ticks`` and ``autostart``.

Start. With ``autostart`` true a program starts at once (at tick 0 at node start), else it holds its
start point until ``~/start`` (std_srvs/Trigger); it then starts at the first tick not yet published,
about ``min(hold_lookahead_ticks, lookahead_ticks)`` ticks after the clock tick at which ``~/start``
was handled. ``/cnc/program_info`` tells that tick.

Loading. ``~/load`` (std_srvs/Trigger) loads the program the ``path`` parameter names (set it first:
``ros2 param set /interpolator path part.ngc``), refused while a program runs (started and its last
tick not yet published). A malformed G-code file gives ``success = false`` with the
:class:`~cnc_interpolator.gcode.GCodeError` text (``file:line:column: message``); the node keeps the
previous program and keeps running. The loaded program starts as one at node start does.

``/cnc/program_info`` (std_msgs/String) is the JSON object of
:meth:`~cnc_interpolator.lookahead.ReferenceStream.info`, republished on every load and start::

    {"path": "circle", "sample_period_s": 0.001, "started": true, "start_tick": 0,
     "num_samples": 3200, "motion_start_tick": 880, "motion_end_tick": 2299,
     "program_ticks": 3200, "lookahead_ticks": 10000, "hold_lookahead_ticks": 500}
"""

from __future__ import annotations

import json
import sys
from typing import Any

from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import SetBool, Trigger

from cnc_core.plan import path_axes
from cnc_core.timebase import period_ns, stamp_to_tick, tick_to_stamp
from cnc_interpolator.build import build_interpolator, load_program
from cnc_interpolator.gcode import GCodeError
from cnc_interpolator.lookahead import Program, ReferenceStream
from cnc_ros.contract import INTERPOLATOR_AMPLIFIERS_SERVICE, serialized_reader, topic
from cnc_ros.parameters import ParameterError, accept_updates, declare_node_parameters
from cnc_ros.polled_spin import run_polled_node, take_queued
from cnc_ros.process import init_node_process, node_main
from cnc_ros.wire import JointStateEncoder, WireFormatError, decode_clock

__all__ = ["InterpolatorNode", "ProgramError", "main", "make_interpolator"]

#: How often the node wakes to read /clock and publish ahead (s); hold_lookahead_ticks must cover it
#: at the fastest tick rate (500 ticks at 5x real time: 0.1 s).
POLL_PERIOD_S = 0.02
#: How often a node that has seen no /clock yet says so (s).
WAITING_LOG_PERIOD_S = 3.0

REFERENCE = "/cnc/reference"
PROGRAM_INFO = "/cnc/program_info"
CLOCK = "/clock"


class InterpolatorNode(Node):
    """Publishes ``/cnc/reference`` ahead of ``/clock``; see the module docstring."""

    def __init__(self, node_name: str = "interpolator", **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        self._config, self._run = declare_node_parameters(self, "interpolator")
        accept_updates(self, "interpolator", self._config.axis_names, self._run.update)
        self._period_ns = period_ns(self._config.sample_period_s)
        self.stream = ReferenceStream(  # raises on a bad program at start: nothing to hold then
            self._load_program(),
            self._run["lookahead_ticks"],
            self._run["hold_lookahead_ticks"],
            self._run["autostart"],
        )
        axes = path_axes(self._config)  # the reference's axes: x, y (and z on a machine with z)
        self._encoder = JointStateEncoder(axes, len(axes), len(axes), 0)
        # Transient local and twice the largest lookahead deep (the contract): a servo that matches
        # after the first burst still receives every reference sent before it.
        self._ref_pub = self.create_publisher(JointState, REFERENCE, topic(REFERENCE).qos)
        # Latched, depth 1: a late reader (the monitor, the runner) needs only the newest program.
        self._info_pub = self.create_publisher(String, PROGRAM_INFO, topic(PROGRAM_INFO).qos)
        self._publish_info()
        self._publish(self.stream.due(-1))
        # Only the newest /clock matters here: depth 1 spares this node the takes of every tick. Reliable
        # all the same, so that the last clock of a run (its end) always arrives: the references this
        # node then sends must not depend on timing, or two runs of one seed would record different ones.
        self._clock_sub = serialized_reader(self, Clock, CLOCK, self._on_clock, depth=1)
        self._clock_tick = -1  #: the newest /clock seen (-1: none yet)
        self.create_service(Trigger, "~/start", self._on_start)
        self.create_service(SetBool, INTERPOLATOR_AMPLIFIERS_SERVICE, self._on_amplifiers)
        self.create_service(Trigger, "~/load", self._on_load)
        # An executor timer, not a check in the polled loop: it costs the loop nothing.
        self._waiting = self.create_timer(WAITING_LOG_PERIOD_S, self._log_waiting)
        self.get_logger().info(f"program {self.stream.describe()}")

    def _load_program(self) -> Program:
        path = self._run["path"]
        program = load_program(path, self._config)
        for warning in program.warnings if program is not None else ():
            self.get_logger().warn(warning)
        return Program(path, build_interpolator(path, self._config, program))

    def _publish_info(self) -> None:
        self._info_pub.publish(String(data=json.dumps(self.stream.info())))

    def _log_waiting(self) -> None:
        self.get_logger().info(
            f"waiting for {CLOCK} (the plant): ticks up to {self.stream.next_tick - 1} of {REFERENCE} "
            f"sent ahead, {self._ref_pub.get_subscription_count()} reader(s) of it matched"
        )

    def _publish(self, ticks: range) -> None:
        """Publish the reference of ``ticks``. The per-tick hot path: names bound once, one encode each."""
        period = self._period_ns
        reference = self.stream.program.reference
        publish = self._ref_pub.publish
        encode = self._encoder.encode
        for k in ticks:
            sec, nanosec = tick_to_stamp(k, period)
            position, velocity = reference(k)
            publish(encode(sec, nanosec, position, velocity, ()))

    def _on_clock(self, data: bytes) -> None:
        """A serialized ``/clock`` (rosgraph_msgs/Clock)."""
        try:
            sec, nanosec = decode_clock(data)
        except WireFormatError as exc:
            self.get_logger().warn(f"{CLOCK}: {exc}: ignored")
            return
        if self._waiting is not None:  # the first clock: the plant is there
            self.destroy_timer(self._waiting)
            self._waiting = None
        self._clock_tick = stamp_to_tick(sec, nanosec, self._period_ns)
        self._publish(self.stream.due(self._clock_tick))

    def _on_amplifiers(self, request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
        """The plant, between two ticks: the amplifiers went off (or on) at the tick of its newest /clock.
        That clock went out before this call, from the same plant, and is taken first (the lockstep plant
        publishes the next one only once this is answered), so that the ticks due at it are out before
        the program is abandoned: which ticks hold is the same in every run (module docstring)."""
        take_queued(self._clock_sub)
        if request.data:
            held = self.stream.program.held_from is not None
            response.message = "amplifiers on" + (": the aborted program stays held" if held else "")
        else:
            response.message = self.stream.abort(self._clock_tick)
            self.get_logger().warn(response.message)
        response.success = True
        return response

    def _on_start(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        response.success, response.message = self.stream.start()
        if response.success:
            self._publish_info()
            self.get_logger().info(response.message)
        return response

    def _on_load(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        refusal = self.stream.load_refusal()
        if refusal is not None:
            response.success, response.message = False, refusal
            return response
        try:
            program = self._load_program()
        except GCodeError as exc:
            problem = str(exc)
        except (OSError, ValueError) as exc:
            problem = f"{type(exc).__name__}: {exc}"
        else:
            response.success, response.message = True, self.stream.load(program, self._run["autostart"])
            self._publish_info()
            self.get_logger().info(response.message)
            return response
        response.success, response.message = False, problem
        self.get_logger().error(f"load failed: {problem}")
        return response


class ProgramError(Exception):
    """The program the node is to start with cannot be loaded."""


def make_interpolator(**kwargs: Any) -> InterpolatorNode:
    """The node (``kwargs`` as rclpy's ``Node``); a bad parameter refuses as itself, any other error of
    the start as the program's (:class:`ProgramError`)."""
    try:
        return InterpolatorNode(**kwargs)
    except ParameterError:
        raise
    except (GCodeError, OSError, ValueError) as exc:
        raise ProgramError(f"cannot load the program: {exc}") from None


@node_main
def main(args: list[str] | None = None) -> int:
    """``interpolator --ros-args ...``: the node, polled (:func:`~cnc_ros.polled_spin.run_polled_node`)."""
    init_node_process(args)
    # Off the critical path: a lookahead of many ticks lets it wake every few ms, not every tick.
    return run_polled_node("interpolator", make_interpolator, POLL_PERIOD_S, (ParameterError, ProgramError))


if __name__ == "__main__":
    sys.exit(main())
