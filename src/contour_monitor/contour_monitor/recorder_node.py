"""The recorder node: every topic of the graph, as serialized messages, into one rosbag2-style MCAP.

Node ``recorder`` (docs/node_graph.md). Parameters:

``output`` (string, default ``run.mcap``, read-only)
    The ``.mcap`` file, or the bag directory with ``format: bag_directory``. It must not exist (a bag
    directory may exist if empty).
``format`` (string ``file`` | ``bag_directory``, default ``file``, read-only)
    A single MCAP file, or a rosbag2 bag directory (``<dir>/<dir>_0.mcap`` + ``metadata.yaml``).
``topics`` (string array, read-only)
    Topics to record from the start; default :data:`DEFAULT_TOPICS` (every topic of the contract plus
    ``/diagnostics``). Contract topics are subscribed at once with the contract's QoS (so the plant, which
    waits for the recorder's subscriptions, sees them), other listed topics when they appear in the graph.
``discover`` (bool, default true, read-only)
    Also record any other topic that appears in the graph (``get_topic_names_and_types``, polled every
    ``discovery_period_s``), with the QoS its publishers offer. ``/rosout`` and ``/parameter_events``
    are recorded only when listed in ``topics`` (they carry wall-clock data).
``queue_depth`` (int, default 10000, read-only)
    History depth of every subscription: how far the recorder may fall behind without losing a message.
``reorder_window_ticks`` (int, default 2000, read-only)
    Messages are written in order of (log time, topic, arrival) once the clock is this many ticks past
    their log time (and all at close), so two runs that publish the same messages give the same file.
``compression`` (string ``zstd`` | ``lz4`` | ``none``, default ``zstd``, read-only)
``executor`` (string ``single`` | ``events``, default ``single``, read-only)
    rclpy SingleThreadedExecutor, or the experimental C++ EventsExecutor.

Log times. A message whose first field is a ``std_msgs/Header`` is logged at its header stamp (sim
time); ``/clock`` (rosgraph_msgs/Clock) at its clock value; any other message (``/cnc/program_info``,
``/rosout``...) at the latest ``/clock`` value seen (0 before the first). The publish time is the log
time. No wall-clock time goes into the file.

Payloads. Each payload is *canonicalised* before it is written (:class:`CdrCanonicalizer`): the CDR
stream is walked with the message's layout, every alignment padding byte is set to zero and the
trailing bytes beyond the last field are cut (the encapsulation options are zeroed too). rmw_fastrtps
leaves padding uninitialised and allocates the serialized size with padding for empty sequences, so a
raw payload can differ between two identical runs and carry more than 3 trailing bytes, which
``rosbags`` rejects ("CDR message size mismatch"). The canonical payload holds the same field values
(rclpy, mcap_ros2 and rosbags decode it to the same message) and is deterministic.

QoS. Contract topics: reliable, transient_local for ``/cnc/reference`` and ``/cnc/program_info`` (so the
first lookahead burst and the latched program info are recorded even when they were published before
the recorder matched), volatile otherwise; depth ``queue_depth``. The channel's
``offered_qos_profiles`` metadata is the contract's publisher profile for those, and the publishers'
offered profiles (from the graph) for discovered topics.

Shutdown. SIGINT and SIGTERM stop the loop; the recorder then takes every message still queued in its
subscriptions (until none arrives for 0.1 s), writes them, and closes the file (final metadata,
summary, footer; ``metadata.yaml`` for a bag directory). It prints one line with the message counts.
"""

from __future__ import annotations

import heapq
import importlib
import json
import signal
import struct
import sys
import time
from collections.abc import Callable
from pathlib import Path

import rclpy
import rosidl_parser.definition as rdef
from rcl_interfaces.msg import IntegerRange, ParameterDescriptor, ParameterType
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import String

from cnc_core.timebase import period_ns
from cnc_ros.polled_spin import spin_polled
from contour_monitor.mcap_writer import Ros2McapWriter, qos_profiles_yaml

#: How often the recorder wakes to take what arrived (s).
POLL_PERIOD_S = 0.01

__all__ = [
    "CONTRACT_TOPICS",
    "DEFAULT_TOPICS",
    "CdrCanonicalizer",
    "RecorderNode",
    "main",
    "message_class",
]

_JS = "sensor_msgs/msg/JointState"
# topic -> (type, publisher's durability, publisher's depth), from docs/node_graph.md.
CONTRACT_TOPICS: dict[str, tuple[str, str, int]] = {
    "/clock": ("rosgraph_msgs/msg/Clock", "volatile", 100),
    "/cnc/reference": (_JS, "transient_local", 100),
    "/cnc/program_info": ("std_msgs/msg/String", "transient_local", 1),
    "/drive/feedback": (_JS, "volatile", 100),
    "/drive/true_state": (_JS, "volatile", 1000),
    "/axis_x/command": (_JS, "volatile", 100),
    "/axis_x/estimate": (_JS, "volatile", 1000),
    "/axis_y/command": (_JS, "volatile", 100),
    "/axis_y/estimate": (_JS, "volatile", 1000),
    "/monitor/contour_error": ("geometry_msgs/msg/Vector3Stamped", "volatile", 1000),
    "/monitor/tracking_error": (_JS, "volatile", 1000),
    "/monitor/statistics": ("diagnostic_msgs/msg/DiagnosticArray", "volatile", 1000),
}
#: Recorded from the start unless the ``topics`` parameter says otherwise.
DEFAULT_TOPICS = (*CONTRACT_TOPICS, "/diagnostics")
_NEVER_DISCOVERED = frozenset({"/rosout", "/parameter_events", "/recorder/progress"})


def message_class(type_name: str) -> type:
    """The rclpy message class of ``pkg/msg/Type`` (or ``pkg/Type``)."""
    parts = type_name.split("/")
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    if len(parts) != 3:
        raise ValueError(f"not a message type name: {type_name!r}")
    return getattr(importlib.import_module(f"{parts[0]}.{parts[1]}"), parts[2])


# ----------------------------------------------------------------------------------------- CDR canon
_SIZES = {
    "boolean": 1,
    "octet": 1,
    "char": 1,
    "uint8": 1,
    "int8": 1,
    "int16": 2,
    "uint16": 2,
    "wchar": 2,
    "int32": 4,
    "uint32": 4,
    "float": 4,
    "int64": 8,
    "uint64": 8,
    "double": 8,
}
_P, _S, _SP, _SX, _AX = range(5)  # op kinds: primitives, string, sequence of primitives/complex, array
_ZEROS = tuple(bytes(n) for n in range(9))


class CdrCanonicalizer:
    """Deterministic form of a CDR (XCDR1, plain) payload of one message type.

    :meth:`canonical` returns the payload with every alignment padding byte zeroed, nothing after the
    last field, and zero encapsulation options. The field bytes are untouched, so every decoder reads
    the same values. Alignment follows rmw_fastrtps: a primitive aligns to its size relative to the end
    of the 4-byte encapsulation header; a sequence's length is a uint32; its elements align only when
    there is at least one. Types with ``wstring`` or ``long double`` fields, and payloads in another
    encapsulation (e.g. XCDR2), are not canonicalised (``canonical`` returns them unchanged and
    :attr:`supported` is False or :attr:`passed_through` counts them).
    """

    def __init__(self, msg_class: type) -> None:
        self.msg_class = msg_class
        try:
            self._ops = self._compile(msg_class)
            self.supported = True
        except NotImplementedError:
            self._ops = ()
            self.supported = False
        self.passed_through = 0

    # -- plan -----------------------------------------------------------------------------------------
    @classmethod
    def _compile(cls, msg_class: type) -> tuple:
        ops: list = []
        for slot in msg_class.SLOT_TYPES:
            cls._compile_type(slot, ops)
        return cls._merge(ops)

    @classmethod
    def _compile_type(cls, t, ops: list) -> None:
        if isinstance(t, rdef.BasicType):
            size = _SIZES.get(t.typename)
            if size is None:
                raise NotImplementedError(t.typename)
            ops.append((_P, size, size))
        elif isinstance(t, rdef.AbstractWString):
            raise NotImplementedError("wstring")
        elif isinstance(t, rdef.AbstractString):
            ops.append((_S,))
        elif isinstance(t, rdef.NamespacedType):
            nested = getattr(importlib.import_module(".".join(t.namespaces)), t.name)
            for slot in nested.SLOT_TYPES:
                cls._compile_type(slot, ops)
        elif isinstance(t, rdef.Array):
            sub: list = []
            cls._compile_type(t.value_type, sub)
            if len(sub) == 1 and sub[0][0] == _P and sub[0][1] == sub[0][2]:
                size = sub[0][1]
                ops.append((_P, size, size * t.size))
            else:
                ops.append((_AX, t.size, cls._merge(sub)))
        elif isinstance(t, rdef.AbstractSequence):
            sub = []
            cls._compile_type(t.value_type, sub)
            if len(sub) == 1 and sub[0][0] == _P and sub[0][1] == sub[0][2]:
                ops.append((_SP, sub[0][1]))
            else:
                ops.append((_SX, cls._merge(sub)))
        else:
            raise NotImplementedError(type(t).__name__)

    @staticmethod
    def _merge(ops: list) -> tuple:
        """Join runs of primitives that need no padding between them."""
        out: list = []
        for op in ops:
            if out and op[0] == _P and out[-1][0] == _P and out[-1][1] == op[1]:
                out[-1] = (_P, op[1], out[-1][2] + op[2])
            else:
                out.append(op)
        return tuple(out)

    # -- walk -----------------------------------------------------------------------------------------
    @staticmethod
    def _walk(ops: tuple, buf: bytearray, pos: int, u32: Callable) -> int:
        for op in ops:
            kind = op[0]
            if kind == _P:
                pad = (4 - pos) % op[1]
                if pad:
                    buf[pos : pos + pad] = _ZEROS[pad]
                    pos += pad
                pos += op[2]
            elif kind == _S:
                pad = (4 - pos) % 4
                if pad:
                    buf[pos : pos + pad] = _ZEROS[pad]
                    pos += pad
                pos += 4 + u32(buf, pos)[0]
            elif kind == _SP:
                pad = (4 - pos) % 4
                if pad:
                    buf[pos : pos + pad] = _ZEROS[pad]
                    pos += pad
                n = u32(buf, pos)[0]
                pos += 4
                if n:
                    size = op[1]
                    pad = (4 - pos) % size
                    if pad:
                        buf[pos : pos + pad] = _ZEROS[pad]
                        pos += pad
                    pos += n * size
            elif kind == _SX:
                pad = (4 - pos) % 4
                if pad:
                    buf[pos : pos + pad] = _ZEROS[pad]
                    pos += pad
                n = u32(buf, pos)[0]
                pos += 4
                sub = op[1]
                for _ in range(n):
                    pos = CdrCanonicalizer._walk(sub, buf, pos, u32)
            else:  # _AX
                sub = op[2]
                for _ in range(op[1]):
                    pos = CdrCanonicalizer._walk(sub, buf, pos, u32)
        return pos

    def canonical(self, payload: bytes | bytearray | memoryview) -> bytes:
        """The canonical payload; raises ``ValueError`` if it is shorter than its own fields."""
        if not self.supported or len(payload) < 4 or payload[0] != 0 or payload[1] > 1:
            self.passed_through += 1
            return bytes(payload)
        buf = bytearray(payload)
        u32 = _U32_LE if buf[1] else _U32_BE
        try:
            end = self._walk(self._ops, buf, 4, u32)
        except struct.error:
            raise ValueError(f"truncated {self.msg_class.__name__} payload ({len(payload)} bytes)") from None
        if end > len(buf):
            raise ValueError(f"truncated {self.msg_class.__name__} payload ({len(payload)} bytes)")
        buf[2] = buf[3] = 0
        del buf[end:]
        return bytes(buf)


_U32_LE = struct.Struct("<I").unpack_from
_U32_BE = struct.Struct(">I").unpack_from
_STAMP_LE = struct.Struct("<iI").unpack_from
_STAMP_BE = struct.Struct(">iI").unpack_from


def _stamp_kind(msg_class: type) -> bool:
    """True if the first field is a std_msgs/Header or the type is rosgraph_msgs/Clock (a time first)."""
    fields = list(msg_class.get_fields_and_field_types().items())
    if not fields:
        return False
    name, ftype = fields[0]
    return (name == "header" and ftype == "std_msgs/Header") or (
        msg_class.__module__.startswith("rosgraph_msgs") and msg_class.__name__ == "Clock"
    )


# ------------------------------------------------------------------------------------------ QoS text
def _duration_tuple(d) -> tuple[int, int]:
    ns = d.nanoseconds
    return ns // 1_000_000_000, ns % 1_000_000_000


def offered_qos_yaml(profiles: list[QoSProfile]) -> str:
    """rosbag2's ``offered_qos_profiles`` YAML text for the QoS of the publishers of a topic."""
    if not profiles:
        return ""
    texts = []
    for q in profiles:
        texts.append(
            qos_profiles_yaml(
                history=q.history.name.lower(),
                depth=q.depth,
                reliability=q.reliability.name.lower(),
                durability=q.durability.name.lower(),
                liveliness=q.liveliness.name.lower(),
                deadline=_duration_tuple(q.deadline),
                lifespan=_duration_tuple(q.lifespan),
                liveliness_lease_duration=_duration_tuple(q.liveliness_lease_duration),
                avoid_ros_namespace_conventions=q.avoid_ros_namespace_conventions,
            )
        )
    return "\n".join(texts)


def _str_descriptor(description: str, read_only: bool = True) -> ParameterDescriptor:
    return ParameterDescriptor(
        type=ParameterType.PARAMETER_STRING, description=description, read_only=read_only
    )


def _int_descriptor(description: str, low: int, high: int) -> ParameterDescriptor:
    return ParameterDescriptor(
        type=ParameterType.PARAMETER_INTEGER,
        description=description,
        read_only=True,
        integer_range=[IntegerRange(from_value=low, to_value=high, step=1)],
    )


class _Channel:
    __slots__ = ("topic", "type_name", "order", "canon", "stamped", "clock", "subscription", "received")

    def __init__(self, topic: str, type_name: str, order: int) -> None:
        self.topic = topic
        self.type_name = type_name
        self.order = order
        cls = message_class(type_name)
        self.canon = CdrCanonicalizer(cls)
        self.stamped = _stamp_kind(cls)
        self.clock = topic == "/clock" and type_name == "rosgraph_msgs/msg/Clock"
        self.subscription = None
        self.received = 0


class RecorderNode(Node):
    """Records the graph's topics into an MCAP; see the module docstring."""

    def __init__(self, node_name: str = "recorder", **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        self.declare_parameter(
            "output", "run.mcap", _str_descriptor("the .mcap file or bag directory to write")
        )
        self.declare_parameter("format", "file", _str_descriptor("'file' (one .mcap) or 'bag_directory'"))
        self.declare_parameter(
            "topics",
            list(DEFAULT_TOPICS),
            ParameterDescriptor(
                type=ParameterType.PARAMETER_STRING_ARRAY,
                description="topics recorded from the start (contract topics are subscribed at once)",
                read_only=True,
            ),
        )
        self.declare_parameter(
            "discover",
            True,
            ParameterDescriptor(
                type=ParameterType.PARAMETER_BOOL,
                description="also record every other topic that appears in the graph",
                read_only=True,
            ),
        )
        self.declare_parameter(
            "discovery_period_s",
            0.5,
            ParameterDescriptor(
                type=ParameterType.PARAMETER_DOUBLE, description="graph polling period (s)", read_only=True
            ),
        )
        self.declare_parameter(
            "queue_depth", 30000, _int_descriptor("history depth of every subscription", 1, 10_000_000)
        )
        self.declare_parameter(
            "reorder_window_ticks",
            2000,
            _int_descriptor("messages are written once /clock is this many ticks past them", 0, 10_000_000),
        )
        self.declare_parameter(
            "sample_period_s",
            0.001,
            ParameterDescriptor(
                type=ParameterType.PARAMETER_DOUBLE,
                description="Ts (s), for the reorder window only",
                read_only=True,
            ),
        )
        self.declare_parameter("compression", "zstd", _str_descriptor("chunk compression: zstd, lz4 or none"))
        self.declare_parameter("executor", "single", _str_descriptor("'single' or 'events' (experimental)"))

        output = str(self.get_parameter("output").value)
        fmt = str(self.get_parameter("format").value)
        compression = str(self.get_parameter("compression").value).lower()
        compression = None if compression in ("none", "") else compression
        if fmt == "file":
            self.writer = Ros2McapWriter(output, compression=compression)
        elif fmt == "bag_directory":
            self.writer = Ros2McapWriter.for_bag_directory(output, compression=compression)
        else:
            raise ValueError(f"format must be 'file' or 'bag_directory', got {fmt!r}")
        self.output = Path(output)
        self._depth = int(self.get_parameter("queue_depth").value)
        period = period_ns(float(self.get_parameter("sample_period_s").value))
        self._window_ns = int(self.get_parameter("reorder_window_ticks").value) * period
        self._flush_every = period * 100  # check the reorder buffer every 100 ticks
        self._next_flush_ns = 0
        self.latest_clock_ns = 0
        self._heap: list = []
        self._seq = 0
        self.channels: dict[str, _Channel] = {}
        self._wanted = [str(t) for t in self.get_parameter("topics").value]
        self._discover = bool(self.get_parameter("discover").value)
        self.callback_seconds = 0.0  #: time spent in the subscription callbacks (s)
        for topic in self._wanted:
            if topic in CONTRACT_TOPICS:
                type_name, durability, depth = CONTRACT_TOPICS[topic]
                qos_text = qos_profiles_yaml(depth=depth, durability=durability)
                self._add(topic, type_name, qos_text, durability == "transient_local", True)
        self._discovery_timer = self.create_timer(
            float(self.get_parameter("discovery_period_s").value), self._discover_topics
        )
        self._discover_topics()
        # How many messages of each topic arrived so far, for a runner that must not stop the publishers
        # before the recorder has what they sent (a reliable writer's unacknowledged samples die with it).
        self._progress = self.create_publisher(String, "~/progress", 10)
        self._progress_timer = self.create_timer(0.2, self._publish_progress)

    def _publish_progress(self) -> None:
        publishers = {
            t: ch.subscription.get_publisher_count()
            for t, ch in self.channels.items()
            if ch is not None and ch.subscription is not None
        }
        self._progress.publish(String(data=json.dumps({"counts": self.counts(), "publishers": publishers})))

    # -- subscriptions --------------------------------------------------------------------------------
    def _add(self, topic: str, type_name: str, qos_text: str, transient_local: bool, reliable: bool) -> None:
        ch = _Channel(topic, type_name, len(self.channels))
        self.writer.add_topic(topic, type_name, qos_text)
        qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=self._depth,
            reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if transient_local else DurabilityPolicy.VOLATILE,
        )
        msg_class = message_class(type_name)
        ch.subscription = self.create_subscription(msg_class, topic, self._make_callback(ch), qos, raw=True)
        self.channels[topic] = ch
        if not ch.canon.supported:
            self.get_logger().warning(
                f"{topic}: {type_name} payloads are recorded as received (not canonical)"
            )

    def _discover_topics(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if topic in self.channels:
                continue
            if topic not in self._wanted and (not self._discover or topic in _NEVER_DISCOVERED):
                continue
            pubs = self.get_publishers_info_by_topic(topic)
            if not pubs:
                continue
            type_name = types[0]
            if len(types) > 1:
                self.get_logger().warning(f"{topic} has several types {types}; recording {type_name}")
            profiles = [p.qos_profile for p in pubs if p.topic_type == type_name]
            reliable = all(q.reliability == ReliabilityPolicy.RELIABLE for q in profiles)
            transient = all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in profiles)
            try:
                self._add(topic, type_name, offered_qos_yaml(profiles), transient, reliable)
            except (ValueError, LookupError, ModuleNotFoundError, AttributeError) as exc:
                self.get_logger().warning(f"cannot record {topic} ({type_name}): {exc}")
                self._wanted.append(topic)  # do not retry
                self.channels[topic] = None  # type: ignore[assignment]
                continue
            self.get_logger().info(f"recording {topic} ({type_name})")

    def _make_callback(self, ch: _Channel) -> Callable[[bytes], None]:
        store = self._store

        def callback(raw: bytes) -> None:
            t0 = time.perf_counter()
            store(ch, raw)
            # Take whatever else is queued on this subscription now: one executor round per batch.
            sub = ch.subscription
            try:
                with sub.handle:
                    take = sub.handle.take_message
                    msg_type = sub.msg_type
                    while True:
                        taken = take(msg_type, True)
                        if taken is None:
                            break
                        store(ch, taken[0])
            except Exception:  # noqa: BLE001 - a destroyed handle during shutdown: nothing more to take
                pass
            self.callback_seconds += time.perf_counter() - t0

        return callback

    def _store(self, ch: _Channel, raw: bytes) -> None:
        data = ch.canon.canonical(raw)
        if ch.stamped:
            sec, nsec = (_STAMP_LE if data[1] else _STAMP_BE)(data, 4)
            t = sec * 1_000_000_000 + nsec
            if t < 0:
                t = self.latest_clock_ns
            if ch.clock:
                if t > self.latest_clock_ns:
                    self.latest_clock_ns = t
                if t >= self._next_flush_ns:
                    self._next_flush_ns = t + self._flush_every
                    self._flush(t - self._window_ns)
        else:
            t = self.latest_clock_ns
        ch.received += 1
        self._seq += 1
        heapq.heappush(self._heap, (t, ch.order, self._seq, ch.topic, data))

    def _flush(self, up_to_ns: int | None = None) -> None:
        """Write the buffered messages logged at or before ``up_to_ns`` (all when None), in order."""
        heap = self._heap
        write = self.writer.write
        pop = heapq.heappop
        while heap and (up_to_ns is None or heap[0][0] <= up_to_ns):
            t, _, _, topic, data = pop(heap)
            write(topic, data, t)

    # -- shutdown -------------------------------------------------------------------------------------
    def drain(self, quiet_s: float = 0.1) -> int:
        """Take every message still queued (until none arrives for ``quiet_s``); return how many."""
        taken_total = 0
        last = time.monotonic()
        while time.monotonic() - last < quiet_s:
            taken = 0
            for ch in list(self.channels.values()):
                if ch is None or ch.subscription is None:
                    continue
                sub = ch.subscription
                with sub.handle:
                    while True:
                        item = sub.handle.take_message(sub.msg_type, True)
                        if item is None:
                            break
                        self._store(ch, item[0])
                        taken += 1
            if taken:
                taken_total += taken
                last = time.monotonic()
            else:
                time.sleep(0.005)
        return taken_total

    def close(self) -> None:
        """Write everything buffered and close the recording (idempotent)."""
        if not self.writer.closed:
            self._flush(None)
            self.writer.close()

    def counts(self) -> dict[str, int]:
        return {t: ch.received for t, ch in self.channels.items() if ch is not None}


def main(args: list[str] | None = None) -> int:
    """``recorder --ros-args -p output:=run.mcap``: record until SIGINT/SIGTERM, then close cleanly."""
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = []

    def on_signal(signum, frame):  # noqa: ARG001
        stop.append(signum)

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    node = None
    try:
        node = RecorderNode()
        kind = str(node.get_parameter("executor").value)
        if kind == "events":
            from rclpy.experimental import EventsExecutor

            executor = EventsExecutor()
        else:
            executor = SingleThreadedExecutor()
        executor.add_node(node)
        t0 = time.perf_counter()
        cpu0 = time.process_time()
        spin_polled(node, executor, POLL_PERIOD_S, stop=lambda: bool(stop))
        drained = node.drain()
        node.close()
        counts = node.counts()
        total = sum(counts.values())
        wall = time.perf_counter() - t0
        cpu = time.process_time() - cpu0
        per_msg = 1e6 * node.callback_seconds / total if total else 0.0
        print(
            f"recorder: wrote {total} messages to {node.writer.path} ({drained} drained at shutdown; "
            f"{per_msg:.1f} us per message in callbacks; {cpu:.2f} s CPU in {wall:.1f} s) {counts}",
            flush=True,
        )
    except (ValueError, FileExistsError, FileNotFoundError) as exc:
        print(f"recorder: {exc}", file=sys.stderr)
        return 2
    finally:
        if node is not None:
            node.close()
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
