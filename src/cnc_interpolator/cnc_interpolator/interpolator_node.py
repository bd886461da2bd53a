"""The interpolator node: publishes the sampled reference of a toolpath ahead of the plant's clock.

Node ``interpolator`` (docs/node_graph.md). It wraps :class:`~cnc_interpolator.interpolator.Interpolator`
and publishes, on ``/cnc/reference`` (sensor_msgs/JointState, reliable, transient_local, keep_last
``max(2 * lookahead_ticks, 100)``), the reference of tick ``k`` stamped ``k · Ts``: ``name = ["x", "y"]``,
``position`` in metres (``mm * 1e-3``), ``velocity`` in m/s (``mm/s * 1e-3``), ``effort`` empty.

Timing. Ticks of a started program are published up to ``lookahead_ticks`` ahead of the clock; ticks
that only hold a point at rest (before ``~/start``, past the end of the program) only
``min(hold_lookahead_ticks, lookahead_ticks)`` ahead. As soon as it starts, the node publishes what
that allows for clock ``-1`` (with the defaults: the whole of a program shorter than 10 s, so a run of
the program sends no reference during the motion); then, whenever it sees ``/clock`` = ``k · Ts``, every
tick it allows for ``k`` not yet published. Each tick is published exactly once, in order. Past the end
of the program the end point is held at zero velocity, for as long as the clock goes on.

Start. With ``autostart`` true the program starts at tick 0 (the first tick not yet published when the
node starts). With ``autostart`` false the node publishes the program's start point (zero velocity)
until the ``~/start`` service (std_srvs/Trigger) is called; the program then starts at the *first tick
not yet published*, i.e. about ``min(hold_lookahead_ticks, lookahead_ticks)`` ticks after the clock tick
at which ``~/start`` was handled (the references already sent are never rewritten).
``/cnc/program_info`` tells that tick.

Loading. ``~/load`` (std_srvs/Trigger) re-reads the ``path`` parameter and the trajectory parameters
(set them first, e.g. ``ros2 param set /interpolator path part.ngc``) and loads that program. It is
refused while a program runs (started and its last tick not yet published). A malformed G-code file
gives ``success = false`` with the :class:`~cnc_interpolator.gcode.GCodeError` text
(``file:line:column: message``); the node keeps the previous program and keeps running. The loaded
program is held at its start point and starts like a program at node start: at once with
``autostart`` true, else on ``~/start``.

``/cnc/program_info`` (std_msgs/String, reliable, transient_local, depth 1) is a JSON object, republished
on every load and start::

    {"path": "circle", "sample_period_s": 0.001, "started": true, "start_tick": 0,
     "num_samples": 1843, "motion_start_tick": 300, "motion_end_tick": 1642,
     "program_ticks": 1843, "lookahead_ticks": 50}

``num_samples`` is the absolute tick count through the end of the program (``start_tick`` + the
interpolator's ``num_samples``): a run of that many plant ticks covers the whole program, exactly as
`cnc sim` runs it. ``motion_start_tick`` and ``motion_end_tick`` (first tick at rest again) are absolute
ticks, computed as the in-process engine computes them. Before the start ``started`` is false and those
three are null.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger

from cnc_core.timebase import period_ns, stamp_to_tick, tick_to_stamp
from cnc_interpolator.gcode import GCodeError, load_gcode
from cnc_interpolator.interpolator import Interpolator, InterpolatorSettings
from cnc_interpolator.toolpath import paper_circle, paper_diamond
from cnc_ros.polled_spin import spin_polled
from cnc_ros.wire import JointStateEncoder, WireFormatError, decode_clock

#: Default ``lookahead_ticks`` and ``hold_lookahead_ticks`` (machine.yaml does not set them).
DEFAULT_LOOKAHEAD_TICKS = 10000
DEFAULT_HOLD_LOOKAHEAD_TICKS = 500

#: How often the node wakes to read /clock and publish ahead (s); hold_lookahead_ticks must cover it
#: at the fastest tick rate (500 ticks at 5x real time: 0.1 s).
POLL_PERIOD_S = 0.02

__all__ = ["AXES", "InterpolatorNode", "build_interpolator", "last_tick_allowed", "main", "reference_qos"]

#: Axes of the XY reference, in the order of the JointState arrays.
AXES = ("x", "y")
#: Built-in toolpaths of Section 5.
BUILTIN_PATHS = {"circle": paper_circle, "diamond": paper_diamond}

# Defaults: cnc_bringup/config/machine.yaml (trajectory and simulation sections).
_DEFAULTS = {
    "sample_period_s": 0.001,
    "feed_mm_s": 170.0,
    "acceleration_mm_s2": 2000.0,
    "jerk_mm_s3": 50000.0,
    "corner_stop_angle_deg": 5.0,
    "dwell_before_s": 0.88,
    "dwell_after_s": 0.9,
}


def reference_qos(lookahead_ticks: int) -> QoSProfile:
    """QoS of ``/cnc/reference`` (docs/node_graph.md): reliable, transient local, depth 2 × lookahead."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=max(2 * int(lookahead_ticks), 1000),
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )


def build_interpolator(path: str, settings: InterpolatorSettings) -> Interpolator:
    """The interpolator of a built-in path or a G-code file, as the engine builds it.

    G-code rapids (``G0``) move at ``settings.feed_mm_s``. Raises
    :class:`~cnc_interpolator.gcode.GCodeError` for a malformed program and ``OSError`` for an
    unreadable file.
    """
    if path in BUILTIN_PATHS:
        return Interpolator(BUILTIN_PATHS[path](), None, settings)
    program = load_gcode(Path(path), rapid_feed_mm_s=settings.feed_mm_s)
    return Interpolator(program.toolpath, program.feeds_mm_s, settings)


def _float_descriptor(description: str, low: float, high: float, read_only: bool = False):
    return ParameterDescriptor(
        type=ParameterType.PARAMETER_DOUBLE,
        description=description,
        read_only=read_only,
        floating_point_range=[FloatingPointRange(from_value=low, to_value=high, step=0.0)],
    )


def last_tick_allowed(
    clock_tick: int, end_tick: int | None, lookahead_ticks: int, hold_lookahead_ticks: int
) -> int:
    """The last reference tick the interpolator publishes once ``/clock`` has reached ``clock_tick``.

    Ticks of the program (up to ``end_tick``, the absolute tick count through its end; None before
    ``~/start``) go out ``lookahead_ticks`` ahead, ticks that only hold a point at rest
    ``min(hold_lookahead_ticks, lookahead_ticks)`` ahead: sending 10 s of a resting reference costs every
    reader of ``/cnc/reference`` a message per tick and tells the servos nothing new.
    """
    near = clock_tick + min(hold_lookahead_ticks, lookahead_ticks)
    if end_tick is None:  # not started: the start point is held
        return near
    return min(clock_tick + lookahead_ticks, max(near, end_tick - 1))


class _Program:
    """A loaded program: per-tick references in SI units plus its placement on the tick clock."""

    def __init__(self, path: str, interp: Interpolator, sample_period_s: float) -> None:
        self.path = path
        self.interpolator = interp
        # Conversion to SI: multiply, never divide (bit-for-bit with the engine's _through_si).
        self.position_m = (interp.position_mm * 1e-3).tolist()
        self.velocity_m_s = (interp.velocity_mm_s * 1e-3).tolist()
        self.start_point_m = self.position_m[0]
        self.end_point_m = self.position_m[-1]
        self.num_samples = interp.num_samples
        self.start_tick: int | None = None
        Ts = sample_period_s
        self.motion_start_offset = round(interp.motion_start_s / Ts)
        self.motion_ticks = round(interp.duration_s / Ts)

    @property
    def started(self) -> bool:
        return self.start_tick is not None

    @property
    def end_tick(self) -> int | None:
        """Absolute tick count through the program's end (None before the start)."""
        return None if self.start_tick is None else self.start_tick + self.num_samples

    def reference(self, k: int) -> tuple[list[float], list[float]]:
        """Reference of absolute tick ``k``: ``(position_m, velocity_m_s)``."""
        if self.start_tick is None or k < self.start_tick:
            return self.start_point_m, [0.0, 0.0]
        i = k - self.start_tick
        if i >= self.num_samples:
            return self.end_point_m, [0.0, 0.0]
        return self.position_m[i], self.velocity_m_s[i]


class InterpolatorNode(Node):
    """Publishes ``/cnc/reference`` ahead of ``/clock``; see the module docstring."""

    def __init__(self, node_name: str = "interpolator", **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        self.declare_parameter(
            "path",
            "circle",
            ParameterDescriptor(
                type=ParameterType.PARAMETER_STRING,
                description="toolpath: 'circle', 'diamond' or a G-code (.ngc) file; applied by ~/load",
            ),
        )
        self.declare_parameter(
            "sample_period_s",
            _DEFAULTS["sample_period_s"],
            _float_descriptor("Ts, interpolation and servo period (s)", 1e-6, 1.0, read_only=True),
        )
        self.declare_parameter(
            "feed_mm_s", _DEFAULTS["feed_mm_s"], _float_descriptor("F, maximum feed (mm/s)", 1e-6, 1e5)
        )
        self.declare_parameter(
            "acceleration_mm_s2",
            _DEFAULTS["acceleration_mm_s2"],
            _float_descriptor("A, maximum tangential acceleration (mm/s^2)", 1e-6, 1e7),
        )
        self.declare_parameter(
            "jerk_mm_s3",
            _DEFAULTS["jerk_mm_s3"],
            _float_descriptor("J, maximum tangential jerk (mm/s^3)", 1e-6, 1e10),
        )
        self.declare_parameter(
            "corner_stop_angle_deg",
            _DEFAULTS["corner_stop_angle_deg"],
            _float_descriptor("joins turning more than this come to rest (degrees)", 0.0, 180.0),
        )
        self.declare_parameter(
            "dwell_before_s",
            _DEFAULTS["dwell_before_s"],
            _float_descriptor("rest at the start point before the motion (s)", 0.0, 60.0),
        )
        self.declare_parameter(
            "dwell_after_s",
            _DEFAULTS["dwell_after_s"],
            _float_descriptor("rest at the end point after the motion (s)", 0.0, 60.0),
        )
        self.declare_parameter(
            "lookahead_ticks",
            DEFAULT_LOOKAHEAD_TICKS,
            ParameterDescriptor(
                type=ParameterType.PARAMETER_INTEGER,
                description="ticks of a program published ahead of /clock (>= the ZPETC preview, 2)",
                read_only=True,
                integer_range=[IntegerRange(from_value=2, to_value=100000, step=1)],
            ),
        )
        self.declare_parameter(
            "hold_lookahead_ticks",
            DEFAULT_HOLD_LOOKAHEAD_TICKS,
            ParameterDescriptor(
                type=ParameterType.PARAMETER_INTEGER,
                description="ticks holding a point at rest (before ~/start, after the end) published "
                "ahead of /clock; capped at lookahead_ticks",
                read_only=True,
                integer_range=[IntegerRange(from_value=2, to_value=100000, step=1)],
            ),
        )
        self.declare_parameter(
            "autostart",
            True,
            ParameterDescriptor(
                type=ParameterType.PARAMETER_BOOL,
                description="start each loaded program at once (else hold its start point until ~/start)",
            ),
        )
        self.sample_period_s = float(self.get_parameter("sample_period_s").value)
        self._period_ns = period_ns(self.sample_period_s)
        self.lookahead_ticks = int(self.get_parameter("lookahead_ticks").value)
        self.hold_lookahead_ticks = min(
            int(self.get_parameter("hold_lookahead_ticks").value), self.lookahead_ticks
        )
        self.next_tick = 0  #: first tick not yet published
        self.last_clock_tick: int | None = None

        self._ref_pub = self.create_publisher(
            JointState, "/cnc/reference", reference_qos(self.lookahead_ticks)
        )
        latched = QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=1,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL,
        )
        self._info_pub = self.create_publisher(String, "/cnc/program_info", latched)
        # Only the newest /clock matters here: depth 1 spares this node the takes of every tick. Reliable
        # all the same, so that the last clock of a run (its end) always arrives: the references this
        # node then sends must not depend on timing, or two runs of one seed would record different ones.
        clock_qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=1,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.VOLATILE,
        )
        self._encoder = JointStateEncoder(AXES, len(AXES), len(AXES), 0)

        self.program = self._load_program()  # raises on a bad program at start: nothing to hold then
        if bool(self.get_parameter("autostart").value):
            self.program.start_tick = self.next_tick
        self._publish_info()
        self._publish_up_to(self.last_tick_allowed(-1))
        self.create_subscription(Clock, "/clock", self._on_clock, clock_qos, raw=True)
        self.create_service(Trigger, "~/start", self._on_start)
        self.create_service(Trigger, "~/load", self._on_load)
        self.get_logger().info(
            f"program {self.program.path!r}: {self.program.num_samples} ticks, "
            + ("started at tick 0" if self.program.started else "waiting for ~/start")
        )

    # -- program handling ---------------------------------------------------------------------------
    def _settings(self) -> InterpolatorSettings:
        p = {name: float(self.get_parameter(name).value) for name in _DEFAULTS}
        return InterpolatorSettings(**p)

    def _load_program(self) -> _Program:
        path = str(self.get_parameter("path").value)
        interp = build_interpolator(path, self._settings())
        return _Program(path, interp, self.sample_period_s)

    def program_info(self) -> dict:
        """The JSON object published on ``/cnc/program_info``."""
        prog = self.program
        info = {
            "path": prog.path,
            "sample_period_s": self.sample_period_s,
            "started": prog.started,
            "start_tick": prog.start_tick,
            "num_samples": prog.end_tick,
            "motion_start_tick": None,
            "motion_end_tick": None,
            "program_ticks": prog.num_samples,
            "lookahead_ticks": self.lookahead_ticks,
            "hold_lookahead_ticks": self.hold_lookahead_ticks,
        }
        if prog.started:
            info["motion_start_tick"] = prog.start_tick + prog.motion_start_offset
            info["motion_end_tick"] = info["motion_start_tick"] + prog.motion_ticks
        return info

    def _publish_info(self) -> None:
        self._info_pub.publish(String(data=json.dumps(self.program_info())))

    def running(self) -> bool:
        """A program is started and its last tick is not yet published."""
        end = self.program.end_tick
        return end is not None and self.next_tick < end

    # -- publishing ---------------------------------------------------------------------------------
    def last_tick_allowed(self, clock_tick: int) -> int:
        """The last tick that may be published once ``/clock`` has reached ``clock_tick``."""
        return last_tick_allowed(
            clock_tick, self.program.end_tick, self.lookahead_ticks, self.hold_lookahead_ticks
        )

    def _publish_up_to(self, last_tick: int) -> None:
        period = self._period_ns
        reference = self.program.reference
        publish = self._ref_pub.publish
        encode = self._encoder.encode
        while self.next_tick <= last_tick:
            k = self.next_tick
            sec, nanosec = tick_to_stamp(k, period)
            position, velocity = reference(k)
            publish(encode(sec, nanosec, position, velocity, ()))
            self.next_tick = k + 1

    def _on_clock(self, data: bytes) -> None:
        """A serialized ``/clock`` (rosgraph_msgs/Clock)."""
        try:
            sec, nanosec = decode_clock(data)
        except WireFormatError as exc:
            self.get_logger().warn(f"/clock: {exc}: ignored")
            return
        k = stamp_to_tick(sec, nanosec, self._period_ns)
        self.last_clock_tick = k
        self._publish_up_to(self.last_tick_allowed(k))

    # -- services -----------------------------------------------------------------------------------
    def _on_start(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        prog = self.program
        if prog.started:
            response.success = False
            response.message = f"program {prog.path!r} already started at tick {prog.start_tick}"
            return response
        prog.start_tick = self.next_tick
        self._publish_info()
        response.success = True
        response.message = f"program {prog.path!r} starts at tick {prog.start_tick}"
        self.get_logger().info(response.message)
        return response

    def _on_load(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        if self.running():
            response.success = False
            response.message = (
                f"program {self.program.path!r} is running (ticks up to {self.program.end_tick - 1}); "
                "load refused"
            )
            return response
        try:
            program = self._load_program()
        except GCodeError as exc:
            response.success = False
            response.message = str(exc)
            self.get_logger().error(f"load failed: {exc}")
            return response
        except (OSError, ValueError) as exc:
            response.success = False
            response.message = f"{type(exc).__name__}: {exc}"
            self.get_logger().error(f"load failed: {response.message}")
            return response
        self.program = program
        if bool(self.get_parameter("autostart").value):
            program.start_tick = self.next_tick
        self._publish_info()
        response.success = True
        state = f"started at tick {program.start_tick}" if program.started else "waiting for ~/start"
        response.message = f"loaded {program.path!r}: {program.num_samples} ticks, {state}"
        self.get_logger().info(response.message)
        return response


def main(args: list[str] | None = None) -> int:
    """``interpolator --ros-args ...``: spin the node with a single-threaded executor."""
    rclpy.init(args=args)
    node = None
    try:
        try:
            node = InterpolatorNode()
        except (GCodeError, OSError, ValueError) as exc:
            print(f"interpolator: cannot load the program: {exc}", file=sys.stderr)
            return 2
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        # Off the critical path: a lookahead of many ticks lets it wake every few ms, not every tick.
        spin_polled(node, executor, POLL_PERIOD_S)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
