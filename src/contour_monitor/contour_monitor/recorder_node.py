"""The recorder node: every topic of the graph, as serialized messages, into one rosbag2-style MCAP.

Node ``recorder`` (docs/node_graph.md). Parameters (:mod:`cnc_core.parameters`, kind ``recorder``): every
machine key (``sample_period_s`` gives the reorder window its length) and ``output`` (the ``.mcap`` file,
or the bag directory with ``format: bag_directory``; it must not exist, a bag directory may exist if
empty), ``format``, ``topics`` (recorded in addition to the contract's, when they appear), ``discover``
(also record any other topic that appears, polled every ``discovery_period_s``, with the QoS its
publishers offer; ``/rosout``, ``/parameter_events``, ``/plant/transition_event`` and the contract's
unrecorded topics only when listed in ``topics``), ``queue_depth`` (every subscription's history),
``reorder_window_ticks`` and ``compression``; ``path``, ``seed`` and ``cutting`` say what the run is, for
the recording's own metadata record (:mod:`contour_monitor.run_metadata`, written with the header).

Crashes. A message goes to the file ``reorder_window_ticks`` + :data:`FLUSH_CHECK_TICKS` (20 + 10) ticks
after its tick at the latest (of /clock or a per-tick topic), in unbuffered chunks of at most 19 (16 KiB)
or 25 ticks of a topic: a SIGKILL loses at most 55 ms of what it had received; the rest stays readable.

Topics and QoS. Every recorded topic of :mod:`cnc_ros.contract` is subscribed at once (the plant waits
for the recorder's subscriptions) with the contract's reliability and durability (transient local
topics are recorded even when published before the recorder matched). The channel's
``offered_qos_profiles`` metadata is the contract's publisher profile (checked against a live graph by a
test), and for discovered topics the publishers' profiles as discovery reports them.

Log times and order: :class:`~contour_monitor.log_order.LogOrder` (sim time, never the wall clock).
Payloads: :class:`~cnc_ros.canonical.CdrCanonicalizer` (deterministic, and readable by rosbags).

Shutdown. SIGINT and SIGTERM stop the loop; the recorder takes every message still queued (until none
arrives for 0.1 s), writes them and closes the file (final metadata, summary, footer; ``metadata.yaml``
for a bag directory), and prints its message counts. It names a contract topic without publisher.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import Any

from rclpy.node import Node
from rclpy.qos import QoSProfile
from std_msgs.msg import String

from cnc_core.timebase import period_ns
from cnc_ros.canonical import CdrCanonicalizer, message_class, stamp_ns, starts_with_stamp
from cnc_ros.contract import contract_topics, encode_recorder_progress, matching_reader_qos, reader_qos, topic
from cnc_ros.parameters import ParameterError, declare_node_parameters
from cnc_ros.peers import report_missing_publishers
from cnc_ros.polled_spin import run_polled_node, take_all
from cnc_ros.process import init_node_process_with_stop_flag, node_main
from contour_monitor.log_order import LogOrder
from contour_monitor.mcap_writer import LIVE_CHUNK_MESSAGES, LIVE_CHUNK_SIZE, Ros2McapWriter, offered_qos_yaml
from contour_monitor.run_metadata import RUN_METADATA_NAME, run_metadata

__all__ = ["RecorderNode", "main"]

#: How often the recorder wakes to take what arrived (s).
POLL_PERIOD_S = 0.01
#: The reorder buffer is checked every this many ticks of /clock.
FLUSH_CHECK_TICKS = 10
_PROGRESS = "/recorder/progress"
#: Never recorded unless listed in ``topics``: wall-clock data.
_WALL_CLOCK_TOPICS = frozenset({"/rosout", "/parameter_events", "/plant/transition_event"})


class _Channel:
    """One recorded topic: its subscription, canonicaliser and how its log time is found."""

    __slots__ = ("topic", "order", "canonicalizer", "log", "stamped", "subscription", "received")

    def __init__(self, topic_name: str, msg_class: type, order: int, log_order: LogOrder, now: bool) -> None:
        self.topic = topic_name
        self.order = order
        self.canonicalizer = CdrCanonicalizer(msg_class)
        self.stamped = starts_with_stamp(msg_class)
        is_clock = topic_name == "/clock" and msg_class.__name__ == "Clock"
        # A topic published at its own tick (``now``) moves the recorder's clock as /clock does: when
        # /clock's delivery lags (a starved recorder), what did arrive is written all the same.
        self.log = log_order.clock if is_clock or now else log_order.stamped
        self.subscription = None
        self.received = 0


class RecorderNode(Node):
    """Records the graph's topics into an MCAP; see the module docstring."""

    def __init__(self, node_name: str = "recorder", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        config, run = declare_node_parameters(self, "recorder")
        options = {"compression": None if run["compression"] == "none" else run["compression"]}
        options.update(chunk_size=LIVE_CHUNK_SIZE, chunk_messages=LIVE_CHUNK_MESSAGES)
        if run["format"] == "bag_directory":
            self.writer = Ros2McapWriter.for_bag_directory(run["output"], **options)
        else:
            self.writer = Ros2McapWriter(run["output"], **options)
        strategy = config.default_strategy().name
        meta = run_metadata(config, run["path"], strategy, run["seed"], run["cutting"], "recorder node")
        self.writer.add_metadata(RUN_METADATA_NAME, meta)
        tick_ns = period_ns(config.sample_period_s)
        self._log_order = LogOrder(
            self.writer.write, run["reorder_window_ticks"] * tick_ns, FLUSH_CHECK_TICKS * tick_ns
        )
        self._depth = run["queue_depth"]
        self._wanted = set(run["topics"])
        self._discover = run["discover"]
        self.channels: dict[str, _Channel | None] = {}
        self.callback_seconds = 0.0  #: time spent storing messages (s)
        contract = contract_topics(config.axis_names)
        self._per_tick = {name for name, spec in contract.items() if spec.per_tick}
        self._not_discovered = _WALL_CLOCK_TOPICS | {
            name for name, spec in contract.items() if not spec.recorded
        }
        for name, spec in contract.items():
            if spec.recorded:
                self._add(
                    name,
                    spec.type_name,
                    offered_qos_yaml([spec.qos]),
                    reader_qos(spec.name, self._depth),
                )
        report_missing_publishers(self, [ch.subscription for ch in self.channels.values()])
        self.create_timer(run["discovery_period_s"], self._discover_topics)
        self._discover_topics()
        # How many messages of each topic arrived so far, for a runner that must not stop the publishers
        # before the recorder has what they sent (a reliable writer's unacknowledged samples die with it).
        self._progress = self.create_publisher(String, _PROGRESS, topic(_PROGRESS).qos)
        self.create_timer(0.2, self._publish_progress)
        self.started = (time.perf_counter(), time.process_time())  #: wall and CPU clocks, for the last line

    # -- subscriptions --------------------------------------------------------------------------------
    def _add(self, name: str, type_name: str, qos_text: str, qos: QoSProfile) -> None:
        msg_class = message_class(type_name)
        ch = _Channel(name, msg_class, len(self.channels), self._log_order, name in self._per_tick)
        self.writer.add_topic(name, type_name, qos_text)
        ch.subscription = self.create_subscription(msg_class, name, self._make_callback(ch), qos, raw=True)
        self.channels[name] = ch
        if not ch.canonicalizer.supported:
            self.get_logger().warning(
                f"{name}: {type_name} payloads are recorded as received (not canonical)"
            )

    def _discover_topics(self) -> None:
        for name, types in self.get_topic_names_and_types():
            if name in self.channels or (
                name not in self._wanted and (not self._discover or name in self._not_discovered)
            ):
                continue
            type_name = types[0]
            profiles = [
                p.qos_profile for p in self.get_publishers_info_by_topic(name) if p.topic_type == type_name
            ]
            if not profiles:
                continue
            if len(types) > 1:
                self.get_logger().warning(f"{name} has several types {types}; recording {type_name}")
            try:
                self._add(
                    name, type_name, offered_qos_yaml(profiles), matching_reader_qos(profiles, self._depth)
                )
            except (ValueError, LookupError, ModuleNotFoundError, AttributeError) as exc:
                self.get_logger().warning(f"cannot record {name} ({type_name}): {exc}")
                self.channels[name] = None  # do not retry
                continue
            self.get_logger().info(f"recording {name} ({type_name})")

    def _make_callback(self, ch: _Channel) -> Callable[[bytes], None]:
        unstamped = self._log_order.unstamped
        canonical = ch.canonicalizer.canonical

        def store(raw: bytes) -> None:
            """Canonicalise one payload and hand it to the log order (per-message hot path)."""
            t0 = time.perf_counter()
            data = canonical(raw)
            ch.received += 1  # the MCAP sequence: the order of arrival, which tells a stray apart
            if ch.stamped:
                ch.log(stamp_ns(data), ch.order, ch.topic, data, ch.received - 1)
            else:
                unstamped(ch.order, ch.topic, data, ch.received - 1)
            self.callback_seconds += time.perf_counter() - t0

        return store

    def _publish_progress(self) -> None:
        publishers = {
            t: ch.subscription.get_publisher_count() for t, ch in self.channels.items() if ch is not None
        }
        self._progress.publish(String(data=encode_recorder_progress(self.counts(), publishers)))

    # -- shutdown -------------------------------------------------------------------------------------
    def drain(self, quiet_s: float = 0.1) -> int:
        """Take every message still queued (until none arrives for ``quiet_s``); return how many."""
        taken_total = 0
        last = time.monotonic()
        while time.monotonic() - last < quiet_s:
            taken = take_all(self)
            if taken:
                taken_total += taken
                last = time.monotonic()
            else:
                time.sleep(0.005)
        return taken_total

    def close(self) -> None:
        """Write everything buffered and close the recording (idempotent)."""
        if not self.writer.closed:
            self._log_order.flush()
            self.writer.close()

    def counts(self) -> dict[str, int]:
        """Messages received so far, per topic."""
        return {t: ch.received for t, ch in self.channels.items() if ch is not None}


def finish_recording(node: RecorderNode) -> None:
    """After the loop: take what is still queued, close the file, and say what it holds."""
    drained = node.drain()
    node.close()
    counts = node.counts()
    total = sum(counts.values())
    t0, cpu0 = node.started
    wall, cpu = time.perf_counter() - t0, time.process_time() - cpu0
    per_msg = 1e6 * node.callback_seconds / total if total else 0.0
    print(
        f"recorder: wrote {total} messages to {node.writer.path} ({drained} drained at shutdown; "
        f"{per_msg:.1f} us per message in callbacks; {cpu:.2f} s CPU in {wall:.1f} s) {counts}",
        flush=True,
    )


@node_main
def main(args: list[str] | None = None) -> int:
    """``recorder --ros-args -p output:=run.mcap``: record until SIGINT/SIGTERM, then close cleanly."""
    stop = init_node_process_with_stop_flag(args)
    refusals = (ParameterError, ValueError, FileExistsError, FileNotFoundError)
    return run_polled_node(
        "recorder",
        RecorderNode,
        POLL_PERIOD_S,
        refusals,
        stop=lambda: bool(stop),
        finish=finish_recording,
        teardown=RecorderNode.close,
    )


if __name__ == "__main__":
    sys.exit(main())
