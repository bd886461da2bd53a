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
import math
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


def _put(target: np.ndarray, k: int, values) -> None:
    if 0 <= k < len(target):
        n = min(len(values), target.shape[1])
        target[k, :n] = [float(v) for v in values[:n]]


def _expected_type(topic: str) -> str | None:
    if topic in EXPECTED_TYPES:
        return EXPECTED_TYPES[topic]
    head, _, tail = topic[1:].partition("/")
    return _AXIS_TOPIC_TYPES.get(tail) if head.startswith("axis_") else None


def _decoded_by_topic(bag: BagContents, problems: list[str]) -> dict[str, list]:
    """Every message of a topic this analysis reads, decoded, in log-time order (file order on ties)."""
    types = bag.topic_types()
    wanted = {}
    for t, type_name in types.items():
        expected = _expected_type(t)
        if expected is None:
            continue
        if type_name != expected:
            problems.append(f"{t} is recorded as {type_name or 'untyped'}, not {expected}: left out")
            continue
        wanted[t] = True
    factory = DecoderFactory()
    by_topic: dict[str, list] = {}
    sequences: dict[str, list[int]] = {}
    failed: dict[str, int] = {}
    for channel, message in sorted(bag.messages, key=lambda cm: cm[1].log_time):
        if channel.topic not in wanted:
            continue
        try:
            decoder = factory.decoder_for(channel.message_encoding, bag.schemas.get(channel.schema_id))
            if decoder is None:
                raise ValueError("no CDR decoder for its encoding")
            decoded = decoder(message.data)
        except Exception:  # noqa: BLE001 - a malformed message of any kind is counted, never raised
            failed[channel.topic] = failed.get(channel.topic, 0) + 1
            continue
        by_topic.setdefault(channel.topic, []).append(decoded)
        sequences.setdefault(channel.topic, []).append(message.sequence)
    problems.extend(f"{t}: {n} messages could not be decoded: left out" for t, n in failed.items())
    # The emulator's recorder writes the order of arrival on each topic as the sequence: distinct
    # numbers put the topic's messages back in the order its readers saw them (see _ticks_taken).
    for t, seq in sequences.items():
        if len(set(seq)) == len(seq) and seq != sorted(seq):
            order = sorted(range(len(seq)), key=seq.__getitem__)
            by_topic[t] = [by_topic[t][i] for i in order]
    return by_topic


def _usable(m, names: tuple[str, ...] | None, fields: tuple[str, ...]) -> bool:
    """A JointState the graph's nodes would take (:mod:`cnc_ros.guard`): the joint names expected
    (when known), one finite value per name in each of ``fields``."""
    if names and tuple(m.name) != names:
        return False
    width = len(names) if names else len(m.name) or None
    for f in fields:
        values = getattr(m, f)
        if width is not None and len(values) != width or not all(map(math.isfinite, values)):
            return False
    return True


def _ticks_taken(messages, period: int, usable) -> list[tuple[int, object]]:
    """``(tick, message)`` of the message of each tick the graph's readers took, in order of arrival.

    A per-tick topic has one publisher sending its ticks in order (the plant, a servo, the
    interpolator). A stray message (another publisher on the topic, as ``tests/test_graph_bad_input.py``
    injects) must not stand in for the real one here either: as the nodes do, the first usable message
    of a tick wins, and one stamped more than :data:`cnc_core.timebase.MAX_TICK_JUMP` after the newest
    taken (a far-future stamp that arrived before its tick's real message) is left out. Without the
    recorder's order of arrival (another recorder's file), log-time order stands in for it."""
    taken: dict[int, object] = {}
    newest = None
    for m in messages:
        k = _tick(m.header.stamp, period)
        if k < 0 or k in taken or not usable(m):
            continue
        if newest is not None and k > newest + MAX_TICK_JUMP:
            continue
        taken[k] = m
        newest = k if newest is None else max(newest, k)
    return sorted(taken.items(), key=lambda km: km[0])


def _common(values, default):
    """The value most of ``values`` share (the real publisher's, beside a few strays), else ``default``."""
    found = Counter(values).most_common(1)
    return found[0][0] if found else default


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


def _program_info(by_topic: dict[str, list], problems: list[str]) -> dict | None:
    """The last ``/cnc/program_info``, decoded (None, said in ``problems`` if it is not JSON)."""
    if not by_topic.get("/cnc/program_info"):
        return None
    try:
        return json.loads(by_topic["/cnc/program_info"][-1].data)
    except ValueError:
        problems.append("/cnc/program_info is not JSON: left out")
        return None


def read_recording(path: str | os.PathLike[str], sample_period_s: float | None = None) -> Recording:
    """Decode a recording, whole or cut short (:mod:`contour_monitor.bag_reader`), into per-tick arrays.

    ``sample_period_s`` defaults to the recording's metadata, else ``/cnc/program_info``, else 0.001 s;
    the ticks run to the last feedback (or reference) tick. :attr:`Recording.problems` lists what is
    missing. Raises ``BagError`` for a path that is not a recording, ``ValueError`` for stamps that are
    not simulated ticks.
    """
    bag = read_bag(path)
    problems = [bag.problem] if bag.problem else []
    by_topic = _decoded_by_topic(bag, problems)
    meta_record = bag.last_metadata(RUN_METADATA_NAME)
    meta = parse_run_metadata(meta_record) if meta_record is not None else None
    info = _program_info(by_topic, problems)
    from_meta = (meta or {}).get("sample_period_s")
    Ts = sample_period_s or (
        from_meta if isinstance(from_meta, float) else (info or {}).get("sample_period_s")
    )
    Ts = Ts or 0.001
    period = period_ns(Ts)
    fb_msgs = by_topic.get("/drive/feedback", [])
    axes: tuple[str, ...] = _common((tuple(m.name) for m in fb_msgs if m.name), PATH_AXES)
    # The reference and the tracking error are of the path axes: x, y (and z on a machine with z).
    tracks = by_topic.get("/monitor/tracking_error")
    ref_names = _common((tuple(m.name) for m in by_topic.get("/cnc/reference", [])), None)
    taken = _path_and_plant_ticks(by_topic, axes, ref_names, period)
    source = taken["/drive/feedback"] or taken["/cnc/reference"]
    n = source[-1][0] + 1 if source else 0
    if n > MAX_TICKS:
        raise ValueError(
            f"{str(bag.path)!r}: stamps reach tick {n - 1}, past 1 h: not the emulator's sim time"
        )
    path_widths = (len(ref_names) if ref_names else 2, len(tracks[0].position) if tracks else 2)
    rec = Recording(
        sample_period_s=Ts,
        axes=axes,
        ticks=n,
        **_no_samples(n, len(axes), *path_widths),
        clock_ticks=np.array(
            [stamp_to_tick(m.clock.sec, m.clock.nanosec, period) for m in by_topic.get("/clock", [])],
            dtype=np.int64,
        ),
        program_info=info,
        message_counts=bag.message_counts(),
        complete=bag.complete,
        problems=problems,
        run_metadata=meta,
        topic_types=bag.topic_types(),
        summary_counts=bag.summary_counts,
    )
    _fill_drive(rec, by_topic, taken, period)
    _fill_monitor(rec, by_topic, period)
    return rec


def _path_and_plant_ticks(by_topic: dict[str, list], axes, ref_names, period: int) -> dict[str, list]:
    """The reference's and the plant's messages the graph's readers took, by topic (:func:`_ticks_taken`)."""
    # The position only: a recording may leave the other fields empty (the analysis reads them as given).
    fields = dict.fromkeys(("/cnc/reference", "/drive/feedback", "/drive/true_state"), ("position",))
    return {
        t: _ticks_taken(
            by_topic.get(t, []),
            period,
            lambda m, names=(ref_names if t == "/cnc/reference" else axes), f=f: _usable(m, names, f),
        )
        for t, f in fields.items()
    }


def _fill_drive(rec: Recording, by_topic: dict[str, list], taken: dict[str, list], period: int) -> None:
    """The reference, the plant's and the servos' signals of ``rec``: of each tick, the message the
    graph's readers took (:func:`_ticks_taken`)."""
    for k, m in taken["/cnc/reference"]:
        _put(rec.reference_mm, k, [v * 1e3 for v in m.position])
        _put(rec.reference_velocity_mm_s, k, [v * 1e3 for v in m.velocity])
    for k, m in taken["/drive/feedback"]:
        _put(rec.feedback_position_mm, k, [v * 1e3 for v in m.position])
        _put(rec.feedback_velocity_rad_s, k, m.velocity)
    for k, m in taken["/drive/true_state"]:
        _put(rec.true_position_mm, k, [v * 1e3 for v in m.position])
        _put(rec.true_velocity_rad_s, k, m.velocity)
        _put(rec.disturbance_torque_nm, k, m.effort)
    n = rec.ticks
    for i, a in enumerate(rec.axes):
        joint = (a,)
        commands = by_topic.get(f"/axis_{a}/command", [])
        for k, m in _ticks_taken(commands, period, lambda m, j=joint: _usable(m, j, ("effort",))):
            if k < n:
                rec.command_v[k, i] = float(m.effort[0])
        estimates = by_topic.get(f"/axis_{a}/estimate", [])
        fields = ("position", "velocity", "effort")
        for k, m in _ticks_taken(estimates, period, lambda m, j=joint, f=fields: _usable(m, j, f)):
            if k < n:
                rec.estimate[k, i] = (m.position[0] * 1e3, m.velocity[0], m.effort[0])


def _fill_monitor(rec: Recording, by_topic: dict[str, list], period: int) -> None:
    """The monitor's outputs of ``rec`` from their messages."""
    for m in by_topic.get("/monitor/contour_error", []):
        k = _tick(m.header.stamp, period)
        _put(rec.contour_error_mm, k, (m.vector.x * 1e3, m.vector.y * 1e3))
    for m in by_topic.get("/monitor/tracking_error", []):
        k = _tick(m.header.stamp, period)
        _put(rec.tracking_error_mm, k, [v * 1e3 for v in m.position])
    for m in by_topic.get("/diagnostics", []):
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
    for m in by_topic.get("/monitor/statistics", []):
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
