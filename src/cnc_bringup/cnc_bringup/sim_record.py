"""`cnc sim --record FILE.mcap`: the engine's run written as the node graph's recorder writes it.

The same topics, types, offered QoS, stamps, log times and CDR payloads as a `cnc run --record` of the
same program, strategy and seed, so that one analysis (`cnc analyze`) serves both: each payload is
encoded by the encoder the publishing node uses (:mod:`cnc_ros.wire`; rclpy's serializer and the
recorder's canonical form for the String and DiagnosticArray topics) from the very values the node
publishes:

- ``/drive/feedback``, ``/clock`` (one a tick and the final one), ``/drive/true_state``: the plant's,
  from :attr:`cnc_bringup.engine.RunRecord.published_m` and the engine's per-tick record;
- ``/axis_<a>/command``, ``/axis_<a>/estimate``: the servos' outputs;
- ``/cnc/reference``, ``/cnc/program_info``: the interpolator's :class:`ReferenceStream` driven by the
  same clock (the whole program before tick 0, then the resting end point ahead of each clock);
- ``/monitor/contour_error``, ``/monitor/tracking_error``, ``/monitor/statistics``: a
  :class:`~contour_monitor.monitor_core.MonitorCore` fed what the monitor node reads;
- ``/diagnostics``: the plant's closing status (its ``wall_s`` is the engine's wall time, so this one
  payload differs from a graph run's, as it differs between two graph runs).

Messages go to the file in the recorder's order (:class:`~contour_monitor.log_order.LogOrder`: log time,
then the contract's topic order), with the emulator's metadata record
(:mod:`contour_monitor.run_metadata`).
"""

from __future__ import annotations

import json
from pathlib import Path

from cnc_core.parameters import RUN_PARAMETERS
from cnc_core.timebase import period_ns, tick_to_stamp
from cnc_interpolator.lookahead import Program, ReferenceStream
from cnc_ros.contract import contract_topics
from cnc_ros.wire import JointStateEncoder, encode_clock, encode_vector3_stamped
from contour_monitor.log_order import LogOrder
from contour_monitor.mcap_writer import Ros2McapWriter, offered_qos_yaml
from contour_monitor.monitor_core import MonitorCore
from contour_monitor.run_metadata import RUN_METADATA_NAME, run_metadata

from .engine import Engine, RunResult

__all__ = ["record_engine_run"]


class _Messages:
    """The run's messages, logged as the recorder logs them and written in its order at the end."""

    def __init__(self, writer: Ros2McapWriter, axes: tuple[str, ...]) -> None:
        self.order: dict[str, int] = {}
        for name, spec in contract_topics(axes).items():
            if spec.recorded:
                writer.add_topic(name, spec.type_name, offered_qos_yaml([spec.qos]))
                self.order[name] = len(self.order)
        self.log = LogOrder(writer.write, 0, 1)

    def stamped(self, topic: str, t_ns: int, data: bytes) -> None:
        self.log.stamped(t_ns, self.order[topic], topic, data)

    def clock(self, t_ns: int, data: bytes) -> None:
        self.log.clock(t_ns, self.order["/clock"], "/clock", data)

    def unstamped(self, topic: str, data: bytes) -> None:
        self.log.unstamped(self.order[topic], topic, data)


def _serialized(msg) -> bytes:
    """A message object's CDR, in the canonical form the recorder writes."""
    from rclpy.serialization import serialize_message

    from cnc_ros.canonical import CdrCanonicalizer

    return CdrCanonicalizer(type(msg)).canonical(serialize_message(msg))


def _diagnostic_array(stamp: tuple[int, int], statuses) -> bytes:
    """A ``diagnostic_msgs/DiagnosticArray`` of ``(name, message, hardware_id, [(key, value)])``."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    arr = DiagnosticArray()
    arr.header.stamp.sec, arr.header.stamp.nanosec = stamp
    arr.status = [
        DiagnosticStatus(
            level=DiagnosticStatus.OK,
            name=name,
            message=message,
            hardware_id=hardware_id,
            values=[KeyValue(key=k, value=v) for k, v in values],
        )
        for name, message, hardware_id, values in statuses
    ]
    return _serialized(arr)


def _write_drive(out: _Messages, result: RunResult, period: int) -> None:
    """The plant's and the servos' topics of every tick, and the final clock."""
    axes, rec = result.axes, result.record
    n = len(axes)
    feedback_enc, true_enc = JointStateEncoder(axes, n, n, 0), JointStateEncoder(axes, n, n, n)
    command_enc = {a: JointStateEncoder([a], 0, 0, 1) for a in axes}
    estimate_enc = {a: JointStateEncoder([a], 1, 1, 1) for a in axes}
    fb_m, true_m = result.record.published_m["feedback"].tolist(), result.record.published_m["true"].tolist()
    fb_w, true_w = rec.feedback_velocity_rad_s.tolist(), rec.true_velocity_rad_s.tolist()
    dist, cmd, est = rec.disturbance_torque_nm.tolist(), rec.command_v.tolist(), rec.estimate.tolist()
    for k in range(result.ticks):
        sec, nanosec = tick_to_stamp(k, period)
        t = k * period
        out.stamped("/drive/feedback", t, feedback_enc.encode(sec, nanosec, fb_m[k], fb_w[k], ()))
        out.clock(t, encode_clock(sec, nanosec))
        out.stamped("/drive/true_state", t, true_enc.encode(sec, nanosec, true_m[k], true_w[k], dist[k]))
        for i, a in enumerate(axes):
            out.stamped(f"/axis_{a}/command", t, command_enc[a].encode(sec, nanosec, (), (), (cmd[k][i],)))
            x_hat, w_hat, d_hat = est[k][i]
            data = estimate_enc[a].encode(sec, nanosec, (x_hat * 1e-3,), (w_hat,), (d_hat,))
            out.stamped(f"/axis_{a}/estimate", t, data)
    out.clock(result.ticks * period, encode_clock(*tick_to_stamp(result.ticks, period)))


def _write_reference(out: _Messages, engine: Engine, result: RunResult, period: int) -> ReferenceStream:
    """The interpolator's topics: its program info, then the references due at each clock."""
    from std_msgs.msg import String

    run = RUN_PARAMETERS["interpolator"]
    stream = ReferenceStream(
        Program(result.path, engine.interpolator),
        run["lookahead_ticks"].default,
        run["hold_lookahead_ticks"].default,
        run["autostart"].default,
    )
    out.unstamped("/cnc/program_info", _serialized(String(data=json.dumps(stream.info()))))
    axes = engine.axes  # the path's, as the interpolator node's reference: z too on a machine with z
    encoder = JointStateEncoder(axes, len(axes), len(axes), 0)
    # The interpolator is told of a trip's amplifier-off once the references due at its clock are out.
    abort_at = None if result.fault is None else int(result.fault["tick"])
    for clock_tick in range(-1, result.ticks + 1):
        for k in stream.due(clock_tick):
            position, velocity = stream.program.reference(k)
            out.stamped(
                "/cnc/reference",
                k * period,
                encoder.encode(*tick_to_stamp(k, period), position, velocity, ()),
            )
        if clock_tick == abort_at:
            stream.abort(clock_tick)
    return stream


def _write_monitor(
    out: _Messages, engine: Engine, result: RunResult, stream: ReferenceStream, period: int
) -> None:
    """The monitor's topics, from a monitor core fed what the monitor node reads."""
    monitor = RUN_PARAMETERS["monitor"]
    core = MonitorCore(
        result.path,
        # The geometry the monitor node loads from the program (load_toolpath): the engine's, which its
        # interpolator read with the same machine options, so that a program given by its recorded text
        # (`cnc resim`) needs no file here.
        engine.toolpath,
        result.delay_steps,
        result.sample_period_s,
        engine.config.simulation["record_before_s"],
        monitor["rest_window_ticks"].default,
        monitor["statistics_period_ticks"].default,
    )
    core.set_program(stream.info())
    for k in range(stream.next_tick):
        position, _ = stream.program.reference(k)
        core.add_reference(k, tuple([v * 1e3 for v in position]))
    # What the monitor node reads: the positions of its path axes, by name, from the plant's messages.
    index = [result.axes.index(a) for a in core.axes]
    fb_m, true_m = result.record.published_m["feedback"].tolist(), result.record.published_m["true"].tolist()
    tracking_enc = JointStateEncoder(core.axes, len(core.axes), 0, 0)
    for k in range(result.ticks):
        core.add_feedback(k, tuple([fb_m[k][i] * 1e3 for i in index]))
        core.add_true_state(k, tuple([true_m[k][i] * 1e3 for i in index]))
        for e in core.process():
            sec, nanosec = tick_to_stamp(e.tick, period)
            t = e.tick * period
            contour = encode_vector3_stamped(sec, nanosec, e.contour_mm * 1e-3, e.contour_true_mm * 1e-3, 0.0)
            out.stamped("/monitor/contour_error", t, contour)
            if e.tracking_mm is not None:
                position_m = [v * 1e-3 for v in e.tracking_mm]
                out.stamped(
                    "/monitor/tracking_error", t, tracking_enc.encode(sec, nanosec, position_m, (), ())
                )
            if e.statistics is not None:
                final = e.statistics == "final"
                statuses = [
                    (name, "final" if final else "running", "monitor", values)
                    for name, values in core.status_values(e.tick, final)
                ]
                out.stamped("/monitor/statistics", t, _diagnostic_array((sec, nanosec), statuses))


def record_engine_run(
    engine: Engine,
    result: RunResult,
    path: Path,
    wall_s: float,
    written_by: str = "cnc sim --record",
    program_text: str | None = None,
) -> Path:
    """Write ``result`` (the run of ``engine``) to the new MCAP file ``path``; return it.

    ``written_by`` goes to the metadata record; ``program_text`` is the G-code of ``result.path`` when
    it did not come from that file (`cnc resim` runs a recording's text; None: the file is read).
    """
    period = period_ns(result.sample_period_s)
    with Ros2McapWriter(path) as writer:
        meta = run_metadata(
            engine.config, result.path, result.strategy, result.seed, result.cutting, written_by, program_text
        )
        writer.add_metadata(RUN_METADATA_NAME, meta)
        out = _Messages(writer, result.axes)
        stream = _write_reference(out, engine, result, period)
        _write_drive(out, result, period)
        _write_monitor(out, engine, result, stream, period)
        plant = [("ticks", str(result.ticks)), ("wall_s", repr(wall_s)), ("recorder_waits", "0")]
        statuses = [("plant", "run finished", "drive_plant_sim", plant)]
        out.stamped(
            "/diagnostics",
            result.ticks * period,
            _diagnostic_array(tick_to_stamp(result.ticks, period), statuses),
        )
        out.log.flush()
    return path
