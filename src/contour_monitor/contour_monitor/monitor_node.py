"""The monitor node: live contour and tracking error of the running graph, with running statistics.

Node ``monitor`` (docs/node_graph.md). Subscribes ``/drive/feedback``, ``/drive/true_state``,
``/cnc/reference`` and ``/cnc/program_info`` (the interpolator's latched JSON); QoS from
:mod:`cnc_ros.contract`. For every tick ``k`` for which it holds the feedback, the true state and the
reference (joined by header stamp, processed in tick order by
:class:`~contour_monitor.monitor_core.MonitorCore`) it publishes:

- ``/monitor/contour_error`` (geometry_msgs/Vector3Stamped, stamp ``k · Ts``): ``vector.x`` = signed
  contour error of the encoder position [m], ``vector.y`` = of the true position [m], ``vector.z`` = 0;
- ``/monitor/tracking_error`` (sensor_msgs/JointState, stamp ``k · Ts``, ``name = ["x", "y"]``):
  ``position`` = ``reference(k − d) − encoder(k)`` [m]; not published for the first ``d`` ticks;
- ``/monitor/statistics`` (diagnostic_msgs/DiagnosticArray, stamp ``k · Ts``) every
  ``statistics_period_ticks`` ticks and once more after the program's last tick: one status per metric,
  named ``contour_error``, ``contour_error_true``, ``tracking_error_x``, ``tracking_error_y``,
  ``table2_contour_error``, ``table2_tracking_error_x``, ``table2_tracking_error_y``, each with
  key/values ``max_um``, ``rms_um``, ``count`` (``repr`` of the float: the exact value), plus a status
  ``monitor`` with ``tick``, ``final`` (``true`` on the last one), the windows and the rest errors
  (``rest_before_x_um``, ``rest_after_x_um``, ``rest_true_before_x_um`` ..., once their window is
  complete), as `cnc sim` reports them. The windows are :mod:`contour_monitor.windows`'.

Parameters (:mod:`cnc_core.parameters`, kind ``monitor``): every machine key — Ts is
``sample_period_s`` (the program info's replaces it), Table 2's window starts
``simulation.record_before_s`` before the motion — and ``path`` (the toolpath geometry; a different path
in ``/cnc/program_info`` replaces it), ``delay_steps``, ``statistics_period_ticks``, ``rest_window_ticks``.
While a publisher of an input is missing it says so every few seconds.
"""

from __future__ import annotations

import json
import math
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Vector3Stamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from cnc_core.timebase import period_ns, tick_to_stamp
from cnc_ros.contract import BACKGROUND_READER_DEPTH, reader_qos, serialized_reader, topic
from cnc_ros.diagnostics import RejectedInputs
from cnc_ros.guard import RejectedMessage, read_joints
from cnc_ros.parameters import ParameterError, declare_node_parameters
from cnc_ros.peers import report_missing_publishers
from cnc_ros.polled_spin import run_polled_node
from cnc_ros.process import init_node_process, node_main
from cnc_ros.wire import JointStateEncoder, encode_vector3_stamped
from contour_monitor.monitor_core import MonitorCore, TickErrors, load_toolpath

__all__ = ["MonitorNode", "report_cost", "main"]

#: How often the monitor wakes to process what arrived (s).
POLL_PERIOD_S = 0.01
_REFERENCE, _FEEDBACK, _TRUE = "/cnc/reference", "/drive/feedback", "/drive/true_state"


class MonitorNode(Node):
    """Contour and tracking error of the graph; see the module docstring."""

    def __init__(self, node_name: str = "monitor", **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        config, run = declare_node_parameters(self, "monitor")
        self._config = config  # the machine a program's coordinates are read for (work offsets)
        self.core = MonitorCore(
            run["path"],
            load_toolpath(run["path"], config),
            run["delay_steps"],
            config.sample_period_s,
            config.simulation["record_before_s"],
            run["rest_window_ticks"],
            run["statistics_period_ticks"],
        )
        self._period_ns = period_ns(self.core.sample_period_s)
        diagnostics = self.create_publisher(DiagnosticArray, "/diagnostics", topic("/diagnostics").qos)
        stamp = lambda: tick_to_stamp(self.core.next_tick, self._period_ns)  # noqa: E731
        self.rejected = RejectedInputs(self.get_logger(), diagnostics, "monitor", "contour_monitor", stamp)
        self.callback_seconds = 0.0  #: time spent processing ticks (s)
        axes = self.core.axes
        self._tracking_encoder = JointStateEncoder(axes, len(axes), 0, 0)
        self._contour_pub, self._tracking_pub, self._stats_pub = (
            self.create_publisher(msg_type, name, topic(name).qos)
            for msg_type, name in (
                (Vector3Stamped, "/monitor/contour_error"),
                (JointState, "/monitor/tracking_error"),
                (DiagnosticArray, "/monitor/statistics"),
            )
        )
        self._subscribe()

    def _subscribe(self) -> None:
        """The four inputs, with the readers' QoS of the contract; say what is missing."""
        inputs = [
            self.create_subscription(
                String, "/cnc/program_info", self._on_program_info, reader_qos("/cnc/program_info")
            )
        ]
        # The per-tick topics as serialized messages (cnc_ros.wire): rclpy's conversion to message
        # objects would cost more than the contour error.
        for name, add, depth in (
            # The reference runs ahead of the clock by up to the interpolator's lookahead: a deeper reader.
            (_REFERENCE, self.core.add_reference, BACKGROUND_READER_DEPTH),
            (_FEEDBACK, self.core.add_feedback, None),
            (_TRUE, self.core.add_true_state, None),
        ):
            callback = self._make_callback(name, add)
            inputs.append(serialized_reader(self, JointState, name, callback, depth))
        report_missing_publishers(self, inputs)

    # -- inputs ---------------------------------------------------------------------------------------
    def _on_program_info(self, msg: String) -> None:
        try:
            info = json.loads(msg.data)
        except ValueError:
            self.get_logger().error(f"unreadable /cnc/program_info: {msg.data!r}")
            return
        path = info.get("path")
        if path and path != self.core.path:
            try:
                self.core.set_toolpath(path, load_toolpath(path, self._config))
            except (OSError, ValueError) as exc:
                self.get_logger().error(f"cannot load the toolpath of {path!r}: {exc}")
            else:
                self.get_logger().info(f"toolpath from /cnc/program_info: {path!r}")
        self.core.set_program(info)
        self._period_ns = period_ns(self.core.sample_period_s)

    def _make_callback(self, name: str, add):
        def callback(data: bytes) -> None:
            sample = self._tick_and_xy_mm(name, data)
            if sample is None:
                return
            if problem := add(*sample):
                self.rejected.reject(name, "stamp", f"{name} of {problem}")
            else:
                self._publish_ready()

        return callback

    def _tick_and_xy_mm(self, name: str, data: bytes) -> tuple[int, tuple[float, float]] | None:
        """Tick and (x, y) position in mm of a serialized JointState; None if refused (:mod:`cnc_ros.guard`:
        counted, logged at a bounded rate, the counts on /diagnostics)."""
        try:
            k, (position_m,) = read_joints(data, self.core.axes, ("position",), (), self._period_ns)
        except RejectedMessage as exc:
            self.rejected.reject(name, exc.kind, str(exc))
            return None
        return k, tuple([v * 1e3 for v in position_m])

    # -- outputs --------------------------------------------------------------------------------------
    def _publish_ready(self) -> None:
        """Publish the errors of every tick now complete (per-tick hot path)."""
        t0 = time.perf_counter()
        for t in self.core.process():
            self._publish_tick(t)
        self.callback_seconds += time.perf_counter() - t0

    def _publish_tick(self, t: TickErrors) -> None:
        sec, nanosec = tick_to_stamp(t.tick, self._period_ns)
        self._contour_pub.publish(
            encode_vector3_stamped(sec, nanosec, t.contour_mm * 1e-3, t.contour_true_mm * 1e-3, 0.0)
        )
        if t.tracking_mm is not None:
            position_m = [v * 1e-3 for v in t.tracking_mm]
            self._tracking_pub.publish(self._tracking_encoder.encode(sec, nanosec, position_m, (), ()))
        if t.statistics is not None:
            self._publish_statistics(t.tick, final=t.statistics == "final")

    def _publish_statistics(self, k: int, final: bool = False) -> None:
        """Publish ``/monitor/statistics`` as of tick ``k``."""
        arr = DiagnosticArray()
        arr.header.stamp.sec, arr.header.stamp.nanosec = tick_to_stamp(k, self._period_ns)
        arr.status = [
            DiagnosticStatus(
                level=DiagnosticStatus.OK,
                name=name,
                message="final" if final else "running",
                hardware_id="monitor",
                values=[KeyValue(key=key, value=value) for key, value in values],
            )
            for name, values in self.core.status_values(k, final)
        ]
        self._stats_pub.publish(arr)
        if final:
            self.get_logger().info(f"final statistics: {self.core.summary()}")

    def per_tick_cost_us(self) -> float:
        """Mean processing time per tick (µs), contour + tracking + publishing."""
        processed = self.core.processed
        return 1e6 * self.callback_seconds / processed if processed else math.nan


def report_cost(node: MonitorNode) -> None:
    """What processing cost the monitor per tick, on stderr, once it processed any."""
    if node.core.processed:
        print(
            f"monitor: {node.core.processed} ticks, {node.per_tick_cost_us():.1f} us per tick",
            file=sys.stderr,
            flush=True,
        )


@node_main
def main(args: list[str] | None = None) -> int:
    """``monitor --ros-args ...``: spin the node, polled, until shut down."""
    init_node_process(args)
    return run_polled_node(
        "monitor", MonitorNode, POLL_PERIOD_S, (ParameterError, OSError, ValueError), teardown=report_cost
    )


if __name__ == "__main__":
    sys.exit(main())
