"""The topic contract of the node graph: every topic's name, type, publisher QoS and cadence, once.

docs/node_graph.md describes this table; the nodes create their publishers and subscriptions from it,
the recorder writes its publisher QoS into a recording's metadata, and the graph runner derives the
message counts it expects from ``per_tick``.

Every topic is reliable: the lockstep cannot lose a tick. Publishers keep 10 000 samples, so that a
background reader (monitor, recorder) that falls behind loses nothing while it is less than 10 s behind
at 1 kHz; those readers keep up to 30 000. ``/cnc/reference`` is transient local, so that a servo that
matches late still receives every reference published before, and holds twice the interpolator's
largest lookahead. The per-tick topics are volatile: transient-local writers of 10 000 samples made
FastDDS crash in the plant's teardown (SIGSEGV destroying a publisher) in 2 of about 10 runs, against
none in 10 with volatile ones; a reader must therefore be matched before the first tick, which the
plant's start gate and the runner's start order see to.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from cnc_ros.wire import decode_string

__all__ = [
    "AMPLIFIERS_SERVICE",
    "INTERPOLATOR_AMPLIFIERS_SERVICE",
    "BACKGROUND_READER_DEPTH",
    "CONTRACT",
    "MAX_LOOKAHEAD_TICKS",
    "RecorderProgress",
    "TopicSpec",
    "axis_topic",
    "contract_topics",
    "decode_recorder_progress",
    "read_recorder_progress",
    "encode_recorder_progress",
    "matching_reader_qos",
    "reader_qos",
    "serialized_reader",
    "topic",
]

#: The interpolator's largest lookahead (ticks): the reference publisher keeps twice as many samples.
MAX_LOOKAHEAD_TICKS = 10_000
#: History depth of the per-tick publishers (10 s at 1 kHz).
PUBLISHER_DEPTH = 10_000
#: History depth of the readers off the critical path (monitor, recorder).
BACKGROUND_READER_DEPTH = 30_000


def _qos(depth: int, transient_local: bool = False) -> QoSProfile:
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if transient_local else DurabilityPolicy.VOLATILE,
    )


@dataclass(frozen=True)
class TopicSpec:
    """One topic of the contract. ``name`` holds ``{axis}`` for the per-axis topics."""

    name: str
    type_name: str  #: ``package/msg/Type``
    qos: QoSProfile  #: what its publisher offers
    per_tick: bool  #: exactly one message per tick of the run
    recorded: bool = True
    description: str = ""

    def for_axis(self, axis: str) -> str:
        return self.name.format(axis=axis)


_JS = "sensor_msgs/msg/JointState"

#: The contract, in publication order within a tick.
CONTRACT: tuple[TopicSpec, ...] = (
    TopicSpec(
        "/drive/feedback",
        _JS,
        _qos(PUBLISHER_DEPTH),
        True,
        description="encoder position [m], tachometer velocity [rad/s]",
    ),
    TopicSpec(
        "/clock",
        "rosgraph_msgs/msg/Clock",
        _qos(PUBLISHER_DEPTH),
        True,
        description="simulated time, one tick per servo period; one more at the end",
    ),
    TopicSpec(
        "/drive/true_state",
        _JS,
        _qos(PUBLISHER_DEPTH),
        True,
        description="true position [m], velocity [rad/s], disturbance torque [N·m]",
    ),
    TopicSpec(
        "/axis_{axis}/command",
        _JS,
        _qos(PUBLISHER_DEPTH),
        True,
        description="amplifier command [V] after DAC quantisation and saturation",
    ),
    TopicSpec(
        "/axis_{axis}/estimate",
        _JS,
        _qos(PUBLISHER_DEPTH),
        True,
        description="Kalman estimate x^ [m], w^ [rad/s], d^ [V]",
    ),
    TopicSpec(
        "/cnc/reference",
        _JS,
        _qos(2 * MAX_LOOKAHEAD_TICKS, transient_local=True),
        False,
        description="reference position [m] and feed velocity [m/s], ahead of /clock",
    ),
    TopicSpec(
        "/cnc/program_info",
        "std_msgs/msg/String",
        _qos(1, transient_local=True),
        False,
        description="the loaded program, JSON",
    ),
    TopicSpec(
        "/monitor/contour_error",
        "geometry_msgs/msg/Vector3Stamped",
        _qos(PUBLISHER_DEPTH),
        True,
        description="contour error [m]: x from the encoder, y from the true position",
    ),
    TopicSpec(
        "/monitor/tracking_error",
        _JS,
        _qos(PUBLISHER_DEPTH),
        True,
        description="reference(k - d) - encoder(k) [m]",
    ),
    TopicSpec(
        "/monitor/statistics",
        "diagnostic_msgs/msg/DiagnosticArray",
        _qos(PUBLISHER_DEPTH),
        False,
        description="running max, rms, count per metric; every 100 ticks and at the end",
    ),
    TopicSpec(
        "/diagnostics",
        "diagnostic_msgs/msg/DiagnosticArray",
        _qos(10, transient_local=True),
        False,
        description="faults and the run's timing",
    ),
    TopicSpec(
        "/recorder/progress",
        "std_msgs/msg/String",
        _qos(10),
        False,
        recorded=False,
        description="the recorder's message counts, for the runner",
    ),
)

_BY_NAME = {spec.name: spec for spec in CONTRACT}

#: The service (std_srvs/SetBool) by which the plant tells axis a's servo, between two ticks, that the
#: amplifiers are on (True) or off (False) from the tick it just took the commands of; served by the servo.
AMPLIFIERS_SERVICE = "/axis_{axis}/amplifiers"
#: The same, told to the interpolator (served by it): off, it abandons its program and holds
#: (``cnc_interpolator.lookahead``).
INTERPOLATOR_AMPLIFIERS_SERVICE = "/interpolator/amplifiers"


def topic(name: str) -> TopicSpec:
    """The contract entry of ``name`` (``/axis_{axis}/command`` for the per-axis ones)."""
    return _BY_NAME[name]


def axis_topic(template: str, axis: str) -> str:
    """``/axis_x/command`` from ``/axis_{axis}/command``."""
    return _BY_NAME[template].for_axis(axis)


def contract_topics(axes: tuple[str, ...] | list[str]) -> dict[str, TopicSpec]:
    """Every concrete topic of a graph with these axes, in contract order."""
    out: dict[str, TopicSpec] = {}
    for spec in CONTRACT:
        for axis in axes if "{axis}" in spec.name else (None,):
            out[spec.for_axis(axis) if axis else spec.name] = spec
    return out


def reader_qos(name: str, depth: int | None = None) -> QoSProfile:
    """A reader compatible with the publisher of ``name``: same reliability and durability."""
    spec = _BY_NAME[name]
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth if depth is not None else spec.qos.depth,
        reliability=spec.qos.reliability,
        durability=spec.qos.durability,
    )


def serialized_reader(
    node, msg_type: type, name: str, callback, depth: int | None = None, axis: str | None = None
):
    """``node``'s reader of the contract topic ``name`` (a per-axis template: of ``axis``) with
    :func:`reader_qos`, taking serialized messages (``raw=True``, read by :mod:`cnc_ros.wire`): rclpy's
    message conversions cost more than a node's work of a tick."""
    concrete = axis_topic(name, axis) if axis is not None else name
    return node.create_subscription(msg_type, concrete, callback, reader_qos(name, depth), raw=True)


def matching_reader_qos(offered: list[QoSProfile], depth: int) -> QoSProfile:
    """A reader of a topic outside the contract that matches every one of its publishers' ``offered``
    profiles: reliable and transient local only if all of them are."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE
        if all(q.reliability == ReliabilityPolicy.RELIABLE for q in offered)
        else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL
        if all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered)
        else DurabilityPolicy.VOLATILE,
    )


@dataclass(frozen=True)
class RecorderProgress:
    """What a ``/recorder/progress`` message says (std_msgs/String, JSON, every 0.2 s)."""

    counts: dict[str, int]  #: messages the recorder holds, by topic
    publishers: dict[str, int]  #: publishers its subscription has matched, by topic


def encode_recorder_progress(counts: Mapping[str, int], publishers: Mapping[str, int]) -> str:
    """The text of a ``/recorder/progress`` message (the recorder's side)."""
    return json.dumps({"counts": dict(counts), "publishers": dict(publishers)})


def decode_recorder_progress(text: str) -> RecorderProgress:
    """A ``/recorder/progress`` message's text read back (the plant's and the runner's side).

    Raises
    ------
    ValueError
        Not JSON, or not ``counts`` and ``publishers`` each mapping topic names to counts >= 0.
    """
    try:
        progress = json.loads(text)
    except ValueError as exc:
        raise ValueError(f"not the recorder's progress: not JSON ({exc})") from None
    maps = []
    for key in ("counts", "publishers"):
        value = progress.get(key) if isinstance(progress, dict) else None
        if not isinstance(value, dict) or not all(
            isinstance(t, str) and type(n) is int and n >= 0 for t, n in value.items()
        ):
            raise ValueError(f"not the recorder's progress: {key!r} is not a map of topic names to counts")
        maps.append(value)
    return RecorderProgress(*maps)


def read_recorder_progress(data: bytes) -> RecorderProgress:
    """A serialized ``/recorder/progress`` (std_msgs/String) read back, as its readers take it: raw, so
    that a String rclpy cannot convert (not UTF-8: seen once, the take then raising ``RuntimeError`` out
    of rclpy and ending the plant) is a ``ValueError`` like any other malformed report."""
    return decode_recorder_progress(decode_string(data))
