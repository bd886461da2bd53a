"""Reading a recording back into per-tick arrays, and its metrics recomputed with the same cores.

A recording is the MCAP the recorder writes (a ``.mcap`` file or a rosbag2 bag directory holding one).
:func:`read_recording` decodes it with ``mcap`` + ``mcap_ros2`` into a :class:`Recording` of numpy arrays
indexed by tick (``tick = round(stamp / Ts)``), converted back to the cores' units (m * 1e3 -> mm; motor
velocities rad/s, commands V, torques N·m unchanged). :func:`recording_metrics` recomputes the error
report exactly as the in-process engine does (same estimators, the windows of
:mod:`contour_monitor.windows`), so for a graph run it equals `cnc sim`'s metrics.

Nothing here imports rclpy.
"""

from __future__ import annotations

import json
import os
from collections import Counter
from dataclasses import dataclass, field

import numpy as np
from mcap_ros2.decoder import DecoderFactory

from cnc_core.plan import PATH_AXES, PATH_AXES_XYZ
from cnc_core.timebase import MAX_TICK_JUMP, period_ns, stamp_to_tick
from cnc_interpolator.toolpath import Toolpath
from contour_monitor.bag_reader import BagContents, mcap_file_of, read_bag
from contour_monitor.contour3d import contour_estimator
from contour_monitor.recorded_columns import (
    UNDECODABLE,
    Columns,
    JointColumns,
    ObjectColumn,
    column_for,
    decoding_for,
)
from contour_monitor.run_metadata import RUN_METADATA_NAME, parse_run_metadata
from contour_monitor.tracking import TrackingErrorEstimator
from contour_monitor.windows import REST_WINDOW_TICKS, MetricWindows, WindowedMetrics

__all__ = [
    "EXPECTED_TYPES",
    "RUN_SIGNALS",
    "Recording",
    "errors_and_metrics",
    "metrics_from_arrays",
    "mcap_file_of",
    "read_recording",
    "recording_metrics",
]

_JS = "sensor_msgs/msg/JointState"
#: The types of the topics this analysis reads (a topic recorded with another type is left out).
EXPECTED_TYPES = {
    "/cnc/reference": _JS,
    "/cnc/program_info": "std_msgs/msg/String",
    "/drive/feedback": _JS,
    "/drive/true_state": _JS,
    "/clock": "rosgraph_msgs/msg/Clock",
    "/monitor/contour_error": "geometry_msgs/msg/Vector3Stamped",
    "/monitor/tracking_error": _JS,
    "/monitor/statistics": "diagnostic_msgs/msg/DiagnosticArray",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
}
_AXIS_TOPIC_TYPES = {"command": _JS, "estimate": _JS}
#: The per-tick signals of a :class:`Recording` that a run's report is evaluated from, in the order
#: :meth:`cnc_bringup.engine.RunSetup.evaluate` takes them.
RUN_SIGNALS = (
    "reference_mm",
    "feedback_position_mm",
    "feedback_velocity_rad_s",
    "true_position_mm",
    "true_velocity_rad_s",
    "disturbance_torque_nm",
    "command_v",
    "estimate",
)
#: The longest recording read into per-tick arrays (ticks; 1 h at 1 kHz): stamps beyond it are not the
#: emulator's simulated time.
MAX_TICKS = 3_600_000


@dataclass
class Recording:
    """Per-tick signals of a recording (NaN where a tick has no message). Positions in mm."""

    sample_period_s: float
    axes: tuple[str, ...]
    ticks: int
    reference_mm: np.ndarray  #: ticks × 2 (x, y)
    reference_velocity_mm_s: np.ndarray  #: ticks × 2
    feedback_position_mm: np.ndarray  #: ticks × axes
    feedback_velocity_rad_s: np.ndarray
    true_position_mm: np.ndarray
    true_velocity_rad_s: np.ndarray
    disturbance_torque_nm: np.ndarray
    command_v: np.ndarray  #: ticks × axes
    estimate: np.ndarray  #: ticks × axes × 3: x^ (mm), w^ (rad/s), d^ (V)
    contour_error_mm: np.ndarray  #: ticks × 2: from the encoder, from the true position (monitor)
    tracking_error_mm: np.ndarray  #: ticks × 2 (monitor)
    clock_ticks: np.ndarray  #: the /clock values, as ticks
    program_info: dict | None = None
    statistics: list[dict] = field(default_factory=list)  #: /monitor/statistics, decoded
    #: Every status on /diagnostics: tick, name, level, message, values (key -> string).
    diagnostics: list[dict] = field(default_factory=list)
    message_counts: dict[str, int] = field(default_factory=dict)
    complete: bool = True  #: the file was whole (footer and summary); False: cut short
    problems: list[str] = field(default_factory=list)  #: what is missing or unreadable, one line each
    run_metadata: dict | None = None  #: the emulator's own metadata record, parsed (None: none)
    topic_types: dict[str, str] = field(default_factory=dict)  #: every recorded topic's type
    summary_counts: dict[str, int] | None = None  #: per topic, from a complete file's statistics


def _tick(stamp, period: int) -> int:
    return stamp_to_tick(stamp.sec, stamp.nanosec, period)


def _expected_type(topic: str) -> str | None:
    if topic in EXPECTED_TYPES:
        return EXPECTED_TYPES[topic]
    head, _, tail = topic[1:].partition("/")
    return _AXIS_TOPIC_TYPES.get(tail) if head.startswith("axis_") else None


def _read_topics(path) -> tuple[BagContents, dict[str, Columns | ObjectColumn], list[str]]:
    """The recording read once, each message of a topic this analysis reads decoded into its topic's
    column as it is read (:mod:`contour_monitor.recorded_columns`); the problems of what was left out.

    A topic is read when its type (its last channel's, :meth:`BagContents.topic_types`) is the one
    expected; the messages of a channel of another type on it are undecodable."""
    factory = DecoderFactory()
    by_topic: dict[str, Columns | ObjectColumn] = {}
    by_channel: dict[int, tuple] = {}  # channel id: (its record, its topic's column, its decoding)

    def on_message(bag: BagContents, channel, log_time: int, sequence: int, data: bytes) -> None:
        entry = by_channel.get(channel.id)
        if entry is None or entry[0] is not channel:  # a channel record redefined: read anew
            entry = by_channel[channel.id] = (channel, *_column_of(bag, channel, by_topic, factory))
        if entry[1] is not None:
            entry[1].add(log_time, sequence, data, entry[2])

    bag = read_bag(path, on_message)
    problems = [bag.problem] if bag.problem else []
    for t, type_name in bag.topic_types().items():
        expected = _expected_type(t)
        if expected is not None and type_name != expected:
            problems.append(f"{t} is recorded as {type_name or 'untyped'}, not {expected}: left out")
            by_topic.pop(t, None)
    problems.extend(
        f"{t}: {c.undecodable} messages could not be decoded: left out"
        for t, c in by_topic.items()
        if c.undecodable
    )
    return bag, by_topic, problems


def _column_of(bag: BagContents, channel, by_topic: dict, factory: DecoderFactory) -> tuple:
    """``(column, decoding)`` of a channel: its topic's column (None: a topic this analysis does not
    read) and how its payloads are read (undecodable: a schema of another type)."""
    expected = _expected_type(channel.topic)
    if expected is None:
        return None, None
    schema = bag.schemas.get(channel.schema_id)
    decoding = (
        decoding_for(expected, channel.message_encoding, schema, factory)
        if schema is not None and schema.name == expected
        else UNDECODABLE
    )
    if channel.topic not in by_topic:
        by_topic[channel.topic] = column_for(expected, decoding)
    return by_topic[channel.topic], decoding


def _common(values, default):
    """The value most of ``values`` share (the real publisher's, beside a few strays), else ``default``."""
    found = Counter(values).most_common(1)
    return found[0][0] if found else default


def _joint_names(column: JointColumns | None, order: np.ndarray | None, default, skip_empty: bool):
    """The joint names most messages of ``column`` carry, counted in the order of arrival."""
    if column is None or not len(column):
        return default
    ids = np.frombuffer(column.name_id, dtype=np.int64)[order].tolist()
    names = column.names
    return _common((names[i] for i in ids if names[i] or not skip_empty), default)


def _no_samples(n: int, na: int, n_reference: int = 2, n_tracking: int = 2) -> dict[str, np.ndarray]:
    """The per-tick arrays of a :class:`Recording` of ``n`` ticks and ``na`` axes, all NaN; the
    reference and the tracking error have one column per path axis (``n_reference``, ``n_tracking``)."""
    out = {name: np.full((n, na), np.nan) for name in RUN_SIGNALS}
    for name in ("reference_mm", "reference_velocity_mm_s"):
        out[name] = np.full((n, n_reference), np.nan)
    out["contour_error_mm"] = np.full((n, 2), np.nan)
    out["tracking_error_mm"] = np.full((n, n_tracking), np.nan)
    out["estimate"] = np.full((n, na, 3), np.nan)
    return out


def _program_info(column: ObjectColumn | None, problems: list[str]) -> dict | None:
    """The last ``/cnc/program_info``, decoded (None, said in ``problems`` if it is not JSON)."""
    if column is None or not len(column):
        return None
    try:
        return json.loads(column.in_order()[-1].data)
    except ValueError:
        problems.append("/cnc/program_info is not JSON: left out")
        return None


def _clock_ticks(clock: Columns | None, order: np.ndarray | None, period: int) -> np.ndarray:
    """The ticks ``/clock`` published, in log-time order (none without a ``/clock``)."""
    if clock is None or not len(clock):
        return np.array([], dtype=np.int64)
    return clock.ticks(period)[order]


def _sample_period(given: float | None, meta: dict | None, info: dict | None) -> float:
    """The sample period (s): ``given``, else the run metadata's, else the program info's, else 1 ms."""
    from_meta = (meta or {}).get("sample_period_s")
    if given:
        return given
    return (from_meta if isinstance(from_meta, float) else (info or {}).get("sample_period_s")) or 0.001


def read_recording(path: str | os.PathLike[str], sample_period_s: float | None = None) -> Recording:
    """Decode a recording, whole or cut short (:mod:`contour_monitor.bag_reader`), into per-tick arrays.

    ``sample_period_s`` defaults to the recording's metadata, else ``/cnc/program_info``, else 0.001 s;
    the ticks run to the last feedback (or reference) tick. :attr:`Recording.problems` lists what is
    missing. Raises ``BagError`` for a path that is not a recording, ``ValueError`` for stamps that are
    not simulated ticks.

    The file is read once, in the memory of its per-tick arrays and of about 140 bytes a per-tick
    message (:mod:`contour_monitor.recorded_columns`), not of the messages as objects.
    """
    bag, columns, problems = _read_topics(path)
    meta_record = bag.last_metadata(RUN_METADATA_NAME)
    meta = parse_run_metadata(meta_record) if meta_record is not None else None
    info = _program_info(columns.get("/cnc/program_info"), problems)
    Ts = _sample_period(sample_period_s, meta, info)
    period = period_ns(Ts)
    orders = {t: c.order() for t, c in columns.items()}
    feedback = columns.get("/drive/feedback")
    axes: tuple[str, ...] = _joint_names(feedback, orders.get("/drive/feedback"), PATH_AXES, skip_empty=True)
    # The reference and the tracking error are of the path axes: x, y (and z on a machine with z).
    reference = columns.get("/cnc/reference")
    ref_names = _joint_names(reference, orders.get("/cnc/reference"), None, skip_empty=False)
    taken = {
        t: _ticks_taken(
            columns.get(t), orders.get(t), period, ref_names if t == "/cnc/reference" else axes, (0,)
        )
        for t in ("/cnc/reference", "/drive/feedback", "/drive/true_state")
    }
    source = taken["/drive/feedback"] if len(taken["/drive/feedback"][0]) else taken["/cnc/reference"]
    n = int(source[0][-1]) + 1 if len(source[0]) else 0
    if n > MAX_TICKS:
        raise ValueError(
            f"{str(bag.path)!r}: stamps reach tick {n - 1}, past 1 h: not the emulator's sim time"
        )
    tracks = columns.get("/monitor/tracking_error")
    n_tracking = 2
    if tracks is not None and len(tracks):
        first = int(orders["/monitor/tracking_error"][0])
        n_tracking = int(np.frombuffer(tracks.lengths, dtype=np.int64)[3 * first])
    rec = Recording(
        sample_period_s=Ts,
        axes=axes,
        ticks=n,
        **_no_samples(n, len(axes), len(ref_names) if ref_names else 2, n_tracking),
        clock_ticks=_clock_ticks(columns.get("/clock"), orders.get("/clock"), period),
        program_info=info,
        message_counts=bag.message_counts(),
        complete=bag.complete,
        problems=problems,
        run_metadata=meta,
        topic_types=bag.topic_types(),
        summary_counts=bag.summary_counts,
    )
    _fill_drive(rec, columns, orders, taken, period)
    _fill_monitor(rec, columns, orders, period)
    return rec


def _ticks_taken(
    column: JointColumns | None, order: np.ndarray | None, period: int, names, fields: tuple[int, ...]
) -> tuple[np.ndarray, np.ndarray]:
    """``(ticks, messages)``, by tick: of each tick, the index in ``column`` of the message the graph's
    readers took.

    A per-tick topic has one publisher sending its ticks in order (the plant, a servo, the
    interpolator). A stray message (another publisher on the topic, as ``tests/test_graph_bad_input.py``
    injects) must not stand in for the real one here either: as the nodes do
    (:mod:`cnc_ros.guard`), only a message with the joint names expected (when known) and one finite
    value per name in each of ``fields`` (0 position, 1 velocity, 2 effort) is usable; the first usable
    message of a tick wins, and one stamped more than :data:`cnc_core.timebase.MAX_TICK_JUMP` after the
    newest taken (a far-future stamp that arrived before its tick's real message) is left out. Without
    the recorder's order of arrival (another recorder's file), log-time order stands in for it."""
    if column is None or not len(column):
        return np.array([], dtype=np.int64), np.array([], dtype=np.int64)
    ks = column.ticks(period)[order]
    usable = _usable(column, names, fields)[order] & (ks >= 0)
    steps = np.diff(ks)
    if usable.all() and np.all(steps > 0) and np.all(steps <= MAX_TICK_JUMP):
        return ks, order  # every message taken: the run without strays
    taken: dict[int, int] = {}
    newest = None
    for k, i, ok in zip(ks.tolist(), order.tolist(), usable.tolist(), strict=True):
        if not ok or k in taken:
            continue
        if newest is not None and k > newest + MAX_TICK_JUMP:
            continue
        taken[k] = i
        newest = k if newest is None else max(newest, k)
    by_tick = sorted(taken.items())
    return np.array([k for k, _ in by_tick], dtype=np.int64), np.array(
        [i for _, i in by_tick], dtype=np.int64
    )


def _usable(column: JointColumns, names: tuple[str, ...] | None, fields: tuple[int, ...]) -> np.ndarray:
    """Per message: a JointState the graph's nodes would take (:mod:`cnc_ros.guard`): the joint names
    expected (when known), one finite value per name in each of ``fields``."""
    lengths, starts, values = column.field_arrays()
    name_id = np.frombuffer(column.name_id, dtype=np.int64)
    counts = np.array([len(nm) for nm in column.names], dtype=np.int64)[name_id]
    ok = np.ones(len(column), dtype=bool)
    if names:
        ok &= np.array([nm == names for nm in column.names], dtype=bool)[name_id]
    width = np.full(len(column), len(names)) if names else counts
    not_finite = np.concatenate(([0], np.cumsum(~np.isfinite(values))))
    for f in fields:
        ok &= (width == 0) | (lengths[:, f] == width)
        ok &= not_finite[starts[:, f] + lengths[:, f]] == not_finite[starts[:, f]]
    return ok


def _put_rows(target: np.ndarray, ks: np.ndarray, rows, lengths: np.ndarray, scale: float | None) -> None:
    """``target[k, :len] = row * scale`` for each message, in order (a later one of a tick wins); ticks
    outside ``target`` are left out. ``rows(c)`` gives column ``c`` of every message (valid where its
    length exceeds ``c``)."""
    inside = (ks >= 0) & (ks < len(target))
    for c in range(target.shape[1]):
        sel = inside & (lengths > c)
        if not sel.any():
            continue
        values = rows(c)[sel]
        if scale is not None:
            values = values * scale
        kk = ks[sel]
        last = len(kk) - 1 - np.unique(kk[::-1], return_index=True)[1]
        target[kk[last], c] = values[last]


def _joint_field(column: JointColumns, idx: np.ndarray, f: int):
    """``(lengths, rows)`` of field ``f`` of the messages ``idx`` (see :func:`_put_rows`)."""
    lengths, starts, values = column.field_arrays()
    lengths, starts = lengths[idx, f], starts[idx, f]

    def rows(c: int) -> np.ndarray:
        out = np.full(len(idx), np.nan)
        has = lengths > c
        out[has] = values[starts[has] + c]
        return out

    return lengths, rows


def _fill_drive(rec: Recording, columns: dict, orders: dict, taken: dict, period: int) -> None:
    """The reference, the plant's and the servos' signals of ``rec``: of each tick, the message the
    graph's readers took (:func:`_ticks_taken`)."""
    for topic, targets in (
        ("/cnc/reference", ((rec.reference_mm, 1e3), (rec.reference_velocity_mm_s, 1e3))),
        ("/drive/feedback", ((rec.feedback_position_mm, 1e3), (rec.feedback_velocity_rad_s, None))),
        (
            "/drive/true_state",
            ((rec.true_position_mm, 1e3), (rec.true_velocity_rad_s, None), (rec.disturbance_torque_nm, None)),
        ),
    ):
        ks, idx = taken[topic]
        for f, (target, scale) in enumerate(targets):
            lengths, rows = _joint_field(columns[topic], idx, f) if len(idx) else (np.array([], int), None)
            _put_rows(target, ks, rows, lengths, scale)
    for i, a in enumerate(rec.axes):
        # Each target is one column of the arrays (a view), filled in place.
        command = ((2, rec.command_v[:, i : i + 1], None),)
        _put_joint_fields(columns, orders, period, f"/axis_{a}/command", (a,), command)
        estimate = [
            (f, rec.estimate[:, i, f : f + 1], scale) for f, scale in ((0, 1e3), (1, None), (2, None))
        ]
        _put_joint_fields(columns, orders, period, f"/axis_{a}/estimate", (a,), estimate)


def _put_joint_fields(columns: dict, orders: dict, period: int, topic: str, names, targets) -> None:
    """Of each tick, the message of ``topic`` the graph's readers took (:func:`_ticks_taken`, usable
    in every field of ``targets``): each ``(field, target, scale)`` put by :func:`_put_rows`."""
    fields = tuple(f for f, _, _ in targets)
    ks, idx = _ticks_taken(columns.get(topic), orders.get(topic), period, names, fields)
    for f, target, scale in targets if len(idx) else ():
        lengths, rows = _joint_field(columns[topic], idx, f)
        _put_rows(target, ks, rows, lengths, scale)


def _fill_monitor(rec: Recording, columns: dict, orders: dict, period: int) -> None:
    """The monitor's outputs of ``rec`` from their messages."""
    contour = columns.get("/monitor/contour_error")
    if contour is not None and len(contour):
        order = orders["/monitor/contour_error"]
        xyz = contour.xyz()[order]
        _put_rows(
            rec.contour_error_mm,
            contour.ticks(period)[order],
            lambda c: xyz[:, c],
            np.full(len(order), 2),
            1e3,
        )
    tracks = columns.get("/monitor/tracking_error")
    if tracks is not None and len(tracks):
        order = orders["/monitor/tracking_error"]
        lengths, rows = _joint_field(tracks, order, 0)
        _put_rows(rec.tracking_error_mm, tracks.ticks(period)[order], rows, lengths, 1e3)
    diagnostics = columns.get("/diagnostics")
    for m in diagnostics.in_order() if diagnostics is not None else ():
        rec.diagnostics += [
            {
                "tick": _tick(m.header.stamp, period),
                "name": s.name,
                "level": s.level if isinstance(s.level, int) else ord(s.level),
                "message": s.message,
                "values": {kv.key: kv.value for kv in s.values},
            }
            for s in m.status
        ]
    statistics = columns.get("/monitor/statistics")
    for m in statistics.in_order() if statistics is not None else ():
        rec.statistics.append(
            {
                "tick": _tick(m.header.stamp, period),
                "status": {s.name: {kv.key: kv.value for kv in s.values} for s in m.status},
            }
        )


def metrics_from_arrays(*args, **kwargs) -> dict:
    """The engine's metrics from per-tick XY positions in mm (see :func:`errors_and_metrics`)."""
    return errors_and_metrics(*args, **kwargs)[0]


def errors_and_metrics(
    toolpath: Toolpath,
    reference_mm: np.ndarray,
    feedback_mm: np.ndarray,
    true_mm: np.ndarray,
    delay_steps: int,
    motion_start_tick: int,
    motion_end_tick: int,
    record_before_ticks: int | None = None,
    rest_window_ticks: int = REST_WINDOW_TICKS,
    axes: tuple[str, ...] = PATH_AXES,
) -> tuple[dict, np.ndarray, np.ndarray, np.ndarray]:
    """Per-tick errors and the metrics of a run, from per-tick XY positions in mm.

    Used by the in-process engine and by the analysis of a recording; the windows and statistics are
    :mod:`contour_monitor.windows`' (which the monitor node drives too, tick by tick, with the same
    cores). Returns the metrics dict (µm, :meth:`~contour_monitor.windows.WindowedMetrics.report`) and the
    signed contour error from the encoder and from the true position and the tracking error (ticks ×
    axes, NaN for the first ``delay_steps`` ticks), all in mm. ``record_before_ticks`` None: no Table 2
    window.
    """
    ref = np.asarray(reference_mm, dtype=float)
    fb = np.asarray(feedback_mm, dtype=float)
    tr = np.asarray(true_mm, dtype=float)
    n = len(fb)
    d = int(delay_steps)
    windows = MetricWindows(
        int(motion_start_tick), int(motion_end_tick), d, n, record_before_ticks, int(rest_window_ticks)
    )
    metrics = WindowedMetrics(axes, windows)
    contour = contour_estimator(toolpath)
    contour_true = contour_estimator(toolpath)
    tracking = TrackingErrorEstimator(axes, delay_steps=d)
    e_contour = np.empty(n)
    e_contour_true = np.empty(n)
    e_tracking = np.full((n, len(axes)), np.nan)
    fb_rows = fb.tolist()
    tr_rows = tr.tolist()
    ref_rows = ref.tolist()
    for k in range(n):
        e_contour[k] = c = contour.update(fb_rows[k])
        e_contour_true[k] = c_true = contour_true.update(tr_rows[k])
        e = tracking.update(ref_rows[k], fb_rows[k])
        if e is not None:
            e_tracking[k] = e
        metrics.update(k, c, c_true, e, ref_rows[k], fb_rows[k], tr_rows[k])
    return metrics.report(), e_contour, e_contour_true, e_tracking


def recording_metrics(
    path: str | os.PathLike[str] | Recording,
    toolpath: Toolpath,
    delay_steps: int,
    motion_start_tick: int | None = None,
    motion_end_tick: int | None = None,
    record_before_ticks: int | None = None,
    rest_window_ticks: int = REST_WINDOW_TICKS,
) -> dict:
    """Metrics of a recording, as `cnc sim` reports them (µm); see :func:`metrics_from_arrays`.

    ``path`` is a recording (file or bag directory) or a :class:`Recording`. The motion ticks default
    to the recording's ``/cnc/program_info``. Raises ``ValueError`` when they are unknown or when a
    tick of the program lacks its reference, feedback or true state.
    """
    rec = path if isinstance(path, Recording) else read_recording(path)
    info = rec.program_info or {}
    start = motion_start_tick if motion_start_tick is not None else info.get("motion_start_tick")
    end = motion_end_tick if motion_end_tick is not None else info.get("motion_end_tick")
    if start is None or end is None:
        raise ValueError("motion ticks unknown: pass them or record /cnc/program_info")
    n = rec.ticks
    xy = [rec.axes.index(a) for a in (PATH_AXES_XYZ if toolpath.dimension == 3 else PATH_AXES)]
    fb = rec.feedback_position_mm[:, xy]
    tr = rec.true_position_mm[:, xy]
    ref = rec.reference_mm[:n]
    for name, arr in (("reference", ref), ("feedback", fb), ("true state", tr)):
        missing = np.flatnonzero(np.isnan(arr).any(axis=1))
        if missing.size:
            raise ValueError(f"{missing.size} ticks have no {name} (first: tick {int(missing[0])})")
    return metrics_from_arrays(
        toolpath, ref, fb, tr, delay_steps, int(start), int(end), record_before_ticks, rest_window_ticks
    )
