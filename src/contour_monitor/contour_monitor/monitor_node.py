"""The monitor node: live contour and tracking error of the running graph, with running statistics.

Node ``monitor`` (docs/node_graph.md). Subscribes ``/drive/feedback``, ``/drive/true_state``,
``/cnc/reference`` (reliable, transient_local) and ``/cnc/program_info`` (latched JSON of the
interpolator). For every tick ``k`` for which it holds the feedback, the true state and the reference
(joined by header stamp, processed in tick order) it publishes:

- ``/monitor/contour_error`` (geometry_msgs/Vector3Stamped, stamp ``k · Ts``): ``vector.x`` = signed
  contour error of the encoder position [m], ``vector.y`` = of the true position [m], ``vector.z`` = 0;
- ``/monitor/tracking_error`` (sensor_msgs/JointState, stamp ``k · Ts``, ``name = ["x", "y"]``):
  ``position`` = ``reference(k − d) − encoder(k)`` [m]; not published for the first ``d`` ticks;
- ``/monitor/statistics`` (diagnostic_msgs/DiagnosticArray, stamp ``k · Ts``) every
  ``statistics_period_ticks`` ticks and once more at the end of the program: one status per metric,
  named ``contour_error``, ``contour_error_true``, ``tracking_error_x``, ``tracking_error_y``,
  ``table2_contour_error``, ``table2_tracking_error_x``, ``table2_tracking_error_y``, each with
  key/values ``max_um``, ``rms_um``, ``count`` (``repr`` of the float: the exact value), plus a status
  ``monitor`` with ``tick``, ``final`` (``true`` on the last one), the windows and the rest errors
  (``rest_before_x_um``, ``rest_after_x_um``, ``rest_true_before_x_um`` ..., once their window is
  complete), as `cnc sim` reports them.

All publishers: reliable, volatile, keep_last 1000. Errors are computed in mm by the cores
(:class:`~contour_monitor.contour.ContourErrorEstimator`,
:class:`~contour_monitor.tracking.TrackingErrorEstimator`), from positions converted ``m * 1e3``.

Statistics windows (the in-process engine's, so the final numbers equal `cnc sim`'s metrics): with
``S`` = ``motion_start_tick`` and ``E`` = ``motion_end_tick`` of ``/cnc/program_info`` and ``d`` =
``delay_steps``, the contour statistics cover ticks ``S ≤ k ≤ E + d`` and the tracking statistics ticks
``S + d ≤ k ≤ E + d``; Table 2's statistics ticks ``max(S − round(record_before_s / Ts), d)`` to the last;
the rest errors are means over the ``rest_window_ticks`` ticks before ``S`` and the last ones. The final
statistics are published when tick ``num_samples − 1`` (the program's
last tick) has been processed. Until program info with a started program has arrived, every tick counts.

Parameters: ``path`` (``circle``, ``diamond`` or a G-code file: the toolpath geometry; a different path
in ``/cnc/program_info`` replaces it), ``delay_steps`` (int ≥ 0: the ZPETC's causal delay, 2 with the
ZPETC, else 0), ``statistics_period_ticks`` (int ≥ 1, default 100), ``sample_period_s`` (default 0.001,
replaced by the program info's), ``record_before_s`` (default 0.38, machine.yaml ``simulation``),
``rest_window_ticks`` (default 50, the engine's ``REST_WINDOW_TICKS``).
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Vector3Stamped
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from cnc_core.timebase import period_ns, stamp_to_tick, tick_to_stamp
from cnc_interpolator.gcode import load_gcode
from cnc_interpolator.toolpath import Toolpath, paper_circle, paper_diamond
from cnc_ros.polled_spin import spin_polled
from cnc_ros.wire import (
    JointStateEncoder,
    WireFormatError,
    decode_joint_state,
    encode_vector3_stamped,
)
from contour_monitor.contour import ContourErrorEstimator
from contour_monitor.metrics import max_rms_um
from contour_monitor.statistics import RunningStatistics
from contour_monitor.tracking import TrackingErrorEstimator

#: How often the monitor wakes to process what arrived (s).
POLL_PERIOD_S = 0.01

__all__ = ["AXES", "MonitorNode", "load_toolpath", "main"]

AXES = ("x", "y")
_BUILTIN = {"circle": paper_circle, "diamond": paper_diamond}


def load_toolpath(path: str) -> Toolpath:
    """The toolpath geometry of ``circle``, ``diamond`` or a G-code file (mm)."""
    if path in _BUILTIN:
        return _BUILTIN[path]()
    return load_gcode(Path(path)).toolpath


def _qos(depth: int, transient_local: bool = False) -> QoSProfile:
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if transient_local else DurabilityPolicy.VOLATILE,
    )


class MonitorNode(Node):
    """Contour and tracking error of the graph; see the module docstring."""

    def __init__(self, node_name: str = "monitor", **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        self.declare_parameter(
            "path",
            "circle",
            ParameterDescriptor(
                type=ParameterType.PARAMETER_STRING,
                description="toolpath: 'circle', 'diamond' or a G-code file (its geometry)",
                read_only=True,
            ),
        )
        self.declare_parameter(
            "delay_steps",
            2,
            ParameterDescriptor(
                type=ParameterType.PARAMETER_INTEGER,
                description="ZPETC causal delay d (ticks): 2 with the ZPETC, 0 without",
                read_only=True,
                integer_range=[IntegerRange(from_value=0, to_value=1000, step=1)],
            ),
        )
        self.declare_parameter(
            "statistics_period_ticks",
            100,
            ParameterDescriptor(
                type=ParameterType.PARAMETER_INTEGER,
                description="publish /monitor/statistics every this many ticks",
                read_only=True,
                integer_range=[IntegerRange(from_value=1, to_value=10_000_000, step=1)],
            ),
        )
        self.declare_parameter(
            "sample_period_s",
            0.001,
            ParameterDescriptor(
                type=ParameterType.PARAMETER_DOUBLE,
                description="Ts (s); /cnc/program_info's value replaces it",
                read_only=True,
                floating_point_range=[FloatingPointRange(from_value=1e-6, to_value=1.0, step=0.0)],
            ),
        )
        self.declare_parameter(
            "record_before_s",
            0.38,
            ParameterDescriptor(
                type=ParameterType.PARAMETER_DOUBLE,
                description="Table 2's window starts this long before the motion (machine.yaml simulation)",
                read_only=True,
                floating_point_range=[FloatingPointRange(from_value=0.0, to_value=60.0, step=0.0)],
            ),
        )
        self.declare_parameter(
            "rest_window_ticks",
            50,
            ParameterDescriptor(
                type=ParameterType.PARAMETER_INTEGER,
                description="rest errors are averaged over this many ticks before the motion and at the end",
                read_only=True,
                integer_range=[IntegerRange(from_value=1, to_value=1_000_000, step=1)],
            ),
        )
        self.delay_steps = int(self.get_parameter("delay_steps").value)
        self.record_before_s = float(self.get_parameter("record_before_s").value)
        self.rest_window = int(self.get_parameter("rest_window_ticks").value)
        self.statistics_period = int(self.get_parameter("statistics_period_ticks").value)
        self._set_period(float(self.get_parameter("sample_period_s").value))
        self.path = str(self.get_parameter("path").value)
        self._set_toolpath(load_toolpath(self.path))
        self.program: dict | None = None
        self._reset_statistics()

        self._fb: dict[int, tuple[float, float]] = {}
        self._true: dict[int, tuple[float, float]] = {}
        self._ref: dict[int, tuple[float, float]] = {}
        self._index: dict[str, tuple[int, int]] = {}
        self.next_tick: int | None = None
        self.processed = 0
        self.callback_seconds = 0.0
        self.final_published = False
        self.last_tracking_m: tuple[float, float] | None = None

        self._contour_pub = self.create_publisher(Vector3Stamped, "/monitor/contour_error", _qos(10000))
        self._tracking_pub = self.create_publisher(JointState, "/monitor/tracking_error", _qos(10000))
        self._stats_pub = self.create_publisher(DiagnosticArray, "/monitor/statistics", _qos(10000))
        self._tracking_encoder = JointStateEncoder(AXES, len(AXES), 0, 0)
        self.create_subscription(String, "/cnc/program_info", self._on_program_info, _qos(1, True))
        # The per-tick topics as serialized messages (cnc_ros.wire): rclpy's conversion to
        # message objects would cost more than the contour error.
        self.create_subscription(
            JointState, "/cnc/reference", self._on_reference, _qos(30000, True), raw=True
        )
        self.create_subscription(JointState, "/drive/feedback", self._on_feedback, _qos(10000), raw=True)
        self.create_subscription(JointState, "/drive/true_state", self._on_true_state, _qos(10000), raw=True)

    # -- set-up ---------------------------------------------------------------------------------------
    def _set_period(self, sample_period_s: float) -> None:
        self.sample_period_s = sample_period_s
        self._period_ns = period_ns(sample_period_s)

    def _set_toolpath(self, toolpath: Toolpath) -> None:
        self.toolpath = toolpath
        self.contour = ContourErrorEstimator(toolpath)
        self.contour_true = ContourErrorEstimator(toolpath)
        self.tracking = TrackingErrorEstimator(AXES, delay_steps=self.delay_steps)

    def _reset_statistics(self) -> None:
        self.contour_stats = RunningStatistics()
        self.contour_true_stats = RunningStatistics()
        self.tracking_stats = {a: RunningStatistics() for a in AXES}
        self.table2_contour_stats = RunningStatistics()
        self.table2_tracking_stats = {a: RunningStatistics() for a in AXES}
        # Rest errors r - y (mm) per window ("before", "after") and position ("", "true"), per axis.
        self._rest_samples: dict[tuple[str, str], list[list[float]]] = {}
        self.rest: dict[str, float] = {}
        self.final_published = False

    def windows(self) -> tuple[tuple[int, int], tuple[int, int]] | None:
        """``((contour_first, contour_last), (tracking_first, tracking_last))`` ticks, inclusive."""
        p = self.program
        if not p or p.get("motion_start_tick") is None:
            return None
        d = self.delay_steps
        s, e = int(p["motion_start_tick"]), int(p["motion_end_tick"])
        return (s, e + d), (s + d, e + d)

    @property
    def _table2_first(self) -> int:
        """First tick of Table 2's window: ``max(start − record_before, d)``."""
        start = int(self.program["motion_start_tick"])
        return max(start - round(self.record_before_s / self.sample_period_s), self.delay_steps)

    def _on_program_info(self, msg: String) -> None:
        try:
            info = json.loads(msg.data)
        except ValueError:
            self.get_logger().error(f"unreadable /cnc/program_info: {msg.data!r}")
            return
        if info.get("sample_period_s"):
            self._set_period(float(info["sample_period_s"]))
        path = info.get("path")
        if path and path != self.path:
            try:
                toolpath = load_toolpath(path)
            except (OSError, ValueError) as exc:
                self.get_logger().error(f"cannot load the toolpath of {path!r}: {exc}")
            else:
                self.path = path
                self.toolpath = toolpath
                self.contour = ContourErrorEstimator(toolpath)
                self.contour_true = ContourErrorEstimator(toolpath)
                self.get_logger().info(f"toolpath from /cnc/program_info: {path!r}")
        previous = self.program
        self.program = info
        if previous is None or previous.get("motion_start_tick") != info.get("motion_start_tick"):
            self._reset_statistics()

    # -- inputs ---------------------------------------------------------------------------------------
    def _tick_and_xy_mm(self, topic: str, data: bytes) -> tuple[int, tuple[float, float]] | None:
        """Tick and (x, y) position in mm of a serialized JointState; None (logged) if unusable."""
        try:
            sec, nanosec, names, position, _velocity, _effort = decode_joint_state(data)
            index = self._index.get(topic)
            if index is None or (names and tuple(names[i] for i in index) != AXES):
                index = tuple(names.index(a) for a in AXES) if names else (0, 1)
                self._index[topic] = index
            xy = (position[index[0]] * 1e3, position[index[1]] * 1e3)
        except (WireFormatError, UnicodeDecodeError, ValueError, IndexError) as exc:
            self.get_logger().warn(f"{topic}: no x and y position in the message ({exc}): ignored")
            return None
        return stamp_to_tick(sec, nanosec, self._period_ns), xy

    def _on_reference(self, data: bytes) -> None:
        """A serialized ``/cnc/reference``."""
        sample = self._tick_and_xy_mm("/cnc/reference", data)
        if sample is not None:
            self._ref[sample[0]] = sample[1]
            self._process()

    def _on_feedback(self, data: bytes) -> None:
        """A serialized ``/drive/feedback``."""
        sample = self._tick_and_xy_mm("/drive/feedback", data)
        if sample is None:
            return
        k = sample[0]
        self._fb[k] = sample[1]
        if self.next_tick is None:
            self.next_tick = k
            if k != 0:
                self.get_logger().warning(f"first feedback is of tick {k}, not 0")
        self._process()

    def _on_true_state(self, data: bytes) -> None:
        """A serialized ``/drive/true_state``."""
        sample = self._tick_and_xy_mm("/drive/true_state", data)
        if sample is not None:
            self._true[sample[0]] = sample[1]
            self._process()

    # -- processing -----------------------------------------------------------------------------------
    def _process(self) -> None:
        k = self.next_tick
        if k is None:
            return
        fb, true, ref = self._fb, self._true, self._ref
        t0 = time.perf_counter()
        while k in fb and k in true and k in ref:
            self._step(k, fb.pop(k), true.pop(k), ref.pop(k))
            k += 1
        self.next_tick = k
        self.callback_seconds += time.perf_counter() - t0

    def _step(
        self, k: int, fb: tuple[float, float], true: tuple[float, float], ref: tuple[float, float]
    ) -> None:
        e = self.contour.update(fb)
        e_true = self.contour_true.update(true)
        tracking = self.tracking.update(ref, fb)
        windows = self.windows()
        if windows is None or windows[0][0] <= k <= windows[0][1]:
            self.contour_stats.update(e)
            self.contour_true_stats.update(e_true)
        if tracking is not None and (windows is None or windows[1][0] <= k <= windows[1][1]):
            for a, v in zip(AXES, tracking, strict=True):
                self.tracking_stats[a].update(v)
        if windows is not None and k >= self._table2_first:
            self.table2_contour_stats.update(e)
            if tracking is not None:
                for a, v in zip(AXES, tracking, strict=True):
                    self.table2_tracking_stats[a].update(v)
        sec, nanosec = tick_to_stamp(k, self._period_ns)
        self._contour_pub.publish(encode_vector3_stamped(sec, nanosec, e * 1e-3, e_true * 1e-3, 0.0))
        if tracking is not None:
            self._tracking_pub.publish(
                self._tracking_encoder.encode(sec, nanosec, [v * 1e-3 for v in tracking], (), ())
            )
        self._rest_errors(k, fb, true, ref)
        self.processed += 1
        p = self.program
        last = p.get("num_samples") if p else None
        if last is not None and k == int(last) - 1 and not self.final_published:
            self.publish_statistics(k, final=True)
        elif (k + 1) % self.statistics_period == 0:
            self.publish_statistics(k)

    def _rest_errors(self, k: int, fb, true, ref) -> None:
        p = self.program
        if not p or p.get("motion_start_tick") is None:
            return
        start, n, w = int(p["motion_start_tick"]), int(p["num_samples"]), self.rest_window
        if max(start - w, 0) <= k < start:
            when = "before"
        elif n - w <= k < n:
            when = "after"
        else:
            return
        for kind, pos in (("", fb), ("true", true)):
            rows = self._rest_samples.setdefault((when, kind), [[] for _ in AXES])
            for i in range(len(AXES)):
                rows[i].append(ref[i] - pos[i])
        if k in (start - 1, n - 1):  # the window is complete: its means, as the engine computes them
            for kind in ("", "true"):
                rows = self._rest_samples[(when, kind)]
                for i, a in enumerate(AXES):
                    key = f"rest_{when}_{a}_um" if not kind else f"rest_true_{when}_{a}_um"
                    self.rest[key] = float(np.mean(np.array(rows[i]))) * 1e3

    def statistics(self) -> dict[str, RunningStatistics]:
        """The running statistics by metric name (mm)."""
        out = {"contour_error": self.contour_stats, "contour_error_true": self.contour_true_stats}
        out.update({f"tracking_error_{a}": s for a, s in self.tracking_stats.items()})
        out["table2_contour_error"] = self.table2_contour_stats
        out.update({f"table2_tracking_error_{a}": s for a, s in self.table2_tracking_stats.items()})
        return out

    def publish_statistics(self, k: int, final: bool = False) -> None:
        arr = DiagnosticArray()
        arr.header.stamp.sec, arr.header.stamp.nanosec = tick_to_stamp(k, self._period_ns)
        for name, stats in self.statistics().items():
            um = max_rms_um(stats)
            arr.status.append(
                DiagnosticStatus(
                    level=DiagnosticStatus.OK,
                    name=name,
                    message="final" if final else "running",
                    hardware_id="monitor",
                    values=[
                        KeyValue(key="max_um", value=repr(um["max"])),
                        KeyValue(key="rms_um", value=repr(um["rms"])),
                        KeyValue(key="count", value=str(stats.count)),
                    ],
                )
            )
        values = [
            KeyValue(key="tick", value=str(k)),
            KeyValue(key="final", value="true" if final else "false"),
        ]
        windows = self.windows()
        if windows is not None:
            values.append(KeyValue(key="contour_window", value=f"{windows[0][0]}..{windows[0][1]}"))
            values.append(KeyValue(key="tracking_window", value=f"{windows[1][0]}..{windows[1][1]}"))
        values += [KeyValue(key=key, value=repr(v)) for key, v in self.rest.items()]
        arr.status.append(
            DiagnosticStatus(
                level=DiagnosticStatus.OK,
                name="monitor",
                message="final" if final else "running",
                hardware_id="monitor",
                values=values,
            )
        )
        self._stats_pub.publish(arr)
        if final:
            self.final_published = True
            self.get_logger().info(
                "final statistics: "
                + ", ".join(
                    f"{n} max {max_rms_um(s)['max']:.3f} rms {max_rms_um(s)['rms']:.3f} um"
                    for n, s in self.statistics().items()
                )
            )

    def per_tick_cost_us(self) -> float:
        """Mean processing time per tick (µs), contour + tracking + publishing."""
        return 1e6 * self.callback_seconds / self.processed if self.processed else math.nan


def main(args: list[str] | None = None) -> int:
    """``monitor --ros-args ...``: spin the node with a single-threaded executor."""
    rclpy.init(args=args)
    node = None
    try:
        node = MonitorNode()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        spin_polled(node, executor, POLL_PERIOD_S)  # off the critical path: wake every few ms
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (OSError, ValueError) as exc:
        print(f"monitor: {exc}", file=sys.stderr)
        return 2
    finally:
        if node is not None:
            if node.processed:
                print(
                    f"monitor: {node.processed} ticks, {node.per_tick_cost_us():.1f} us per tick",
                    file=sys.stderr,
                    flush=True,
                )
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
