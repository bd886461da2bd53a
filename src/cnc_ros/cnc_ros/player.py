"""Republishing recorded messages at their recorded times, as ``ros2 bag play`` does (`cnc replay`).

rclpy plumbing, no domain logic and no file format: :class:`Player` is given the topics of a recording
(name, message class, the QoS its publishers offered, see :func:`qos_from_recorded`) and the messages as
serialized CDR with their log times (ns), and publishes each payload unchanged
(``Publisher.publish(bytes)`` hands it to rmw as it is, never decoded) when the wall clock reaches
``start + (log_time - first_log_time) / rate``. A message whose time has passed (the machine could not
keep up) goes out at once and counts as late; nothing is skipped. With a clock publisher, ``/clock``
carries the log time of the next message whenever that time advances, before the message: a node on
``use_sim_time`` then reads, while handling a message, the time it was recorded at.

How rosbag2's player (rosbag2_transport/player.cpp, rosbag2_storage/qos.cpp) does the same, and where
this one differs: its publishers offer the recorded profile when every recorded publisher of a topic
offered the same one, else its default; it keeps its own history depth (10), where this one keeps the
recorded depth (the graph's publishers keep 10 s of ticks so that a slow reader loses nothing, and a
replay at a higher rate needs that more, not less). Its ``--clock`` publishes on a wall timer, its
``--clock-topics`` before each message; this one does the second for every message.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass

from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rosgraph_msgs.msg import Clock

from cnc_ros.peers import PEER_REPORT_PERIOD_S
from cnc_ros.wire import encode_clock

__all__ = ["PassReport", "Player", "ReplayTopic", "qos_from_recorded"]

#: rosbag2's history depth when the recording does not hold one (a profile discovered from DDS).
DEFAULT_DEPTH = 10
#: rmw's "infinite" duration, as recordings write it: (sec, nsec).
_INFINITE = (9223372036, 854775807)
#: What does not decide whether two recorded publishers offered "the same" profile (rosbag2's
#: ``all_profiles_effectively_same`` compares the rest): history and depth do not affect matching.
_NOT_MATCHING = frozenset({"history", "depth", "avoid_ros_namespace_conventions"})
_POLICIES = {
    "history": HistoryPolicy,
    "reliability": ReliabilityPolicy,
    "durability": DurabilityPolicy,
    "liveliness": LivelinessPolicy,
}
#: Seconds discovery gets to settle both ways once every publisher sees a subscriber (as the plant's gate).
SETTLE_S = 0.3


@dataclass(frozen=True)
class ReplayTopic:
    """One topic to republish: what its publisher is created with."""

    name: str
    msg_class: type
    qos: QoSProfile


@dataclass
class PassReport:
    """What one pass over the messages did. Times in seconds."""

    published: int = 0
    wall_s: float = 0.0
    recorded_s: float = 0.0  #: log time of the last message minus that of the first
    late_max_s: float = 0.0  #: the largest delay of a message past its due time
    late_count: int = 0  #: messages published more than 1 ms after their due time


def _policy(key: str, value: object):
    enum = _POLICIES[key]
    if isinstance(value, int) and not isinstance(value, bool):  # rosbag2 metadata before version 9
        return enum(value)
    if isinstance(value, str) and value.upper() in enum.__members__:
        return enum[value.upper()]
    raise ValueError(f"{key} {value!r} is not one of {', '.join(m.lower() for m in enum.__members__)}")


def _duration(value: object) -> Duration:
    if not isinstance(value, Mapping) or not {"sec", "nsec"} <= value.keys():
        raise ValueError(f"duration {value!r} is not a mapping of sec and nsec")
    sec, nsec = int(value["sec"]), int(value["nsec"])
    # Infinite (and 0, rmw's "default", which it makes infinite) as rclpy's default: 0.
    return Duration() if (sec, nsec) == _INFINITE else Duration(seconds=sec, nanoseconds=nsec)


def _profile(recorded: Mapping) -> QoSProfile:
    history = _policy("history", recorded.get("history", "keep_last"))
    depth = int(recorded.get("depth", 0))
    if history not in (HistoryPolicy.KEEP_LAST, HistoryPolicy.KEEP_ALL) or (
        history == HistoryPolicy.KEEP_LAST and depth <= 0
    ):
        # DDS discovery does not carry the history: a recorder that took the profile from it writes
        # "unknown" and 0.
        history, depth = HistoryPolicy.KEEP_LAST, DEFAULT_DEPTH
    qos = QoSProfile(history=history, depth=max(depth, 1))
    for key in ("reliability", "durability", "liveliness"):
        if key in recorded:
            setattr(qos, key, _policy(key, recorded[key]))
    for key in ("deadline", "lifespan", "liveliness_lease_duration"):
        if key in recorded:
            setattr(qos, key, _duration(recorded[key]))
    qos.avoid_ros_namespace_conventions = bool(recorded.get("avoid_ros_namespace_conventions", False))
    return qos


def qos_from_recorded(profiles: Sequence[Mapping]) -> tuple[QoSProfile, str | None]:
    """The profile to offer for a topic whose recorded publishers offered ``profiles`` (rosbag2's
    ``offered_qos_profiles``, as YAML-loaded mappings), and why it is not theirs (None if it is).

    All alike in the policies that decide matching: that profile, with the largest recorded depth.
    None recorded, or differing: rclpy's default (reliable, volatile, keep last 10), as rosbag2 does.
    Raises ``ValueError`` naming the policy a profile gets wrong.
    """
    if not profiles:
        return QoSProfile(depth=DEFAULT_DEPTH), "no QoS recorded: rclpy's default"
    matching = [{k: v for k, v in p.items() if k not in _NOT_MATCHING} for p in profiles]
    if any(m != matching[0] for m in matching[1:]):
        return QoSProfile(depth=DEFAULT_DEPTH), "its publishers offered different QoS: rclpy's default"
    deepest = max(profiles, key=lambda p: int(p.get("depth", 0) or 0))
    return _profile(deepest), None


class Player:
    """Publishers of ``topics`` (and of ``/clock`` if ``clock_qos``) on ``node``, and the timing loop."""

    def __init__(self, node: Node, topics: Sequence[ReplayTopic], clock_qos: QoSProfile | None) -> None:
        self.node = node
        self.publishers = {t.name: node.create_publisher(t.msg_class, t.name, t.qos) for t in topics}
        self.clock = node.create_publisher(Clock, "/clock", clock_qos) if clock_qos is not None else None

    def wait_for_subscribers(self, say: Callable[[str], None]) -> None:
        """Until every publisher sees a subscription (naming those that do not every few seconds), then
        :data:`SETTLE_S` more: a volatile reader matched after a message was sent never receives it."""
        next_report = time.monotonic() + PEER_REPORT_PERIOD_S
        while missing := [n for n, p in self.publishers.items() if p.get_subscription_count() == 0]:
            if time.monotonic() >= next_report:
                say(f"waiting for a subscriber of {', '.join(missing)}")
                next_report += PEER_REPORT_PERIOD_S
            time.sleep(0.05)
        time.sleep(SETTLE_S)

    def play(self, messages: Iterable[tuple[int, str, bytes]], rate: float) -> PassReport:
        """Publish ``(log time ns, topic, payload)`` in the given order, each at its due time (the first
        one at once); see the module docstring. Per-message hot path: one sleep until due, at most one
        clock, one publish."""
        report = PassReport()
        publish = {name: p.publish for name, p in self.publishers.items()}
        clock = self.clock.publish if self.clock is not None else None
        first_ns = last_clock_ns = log_ns = None
        ns_per_log_ns = 1.0 / rate
        start = time.perf_counter_ns()
        for log_ns, name, data in messages:
            if first_ns is None:
                first_ns, start = log_ns, time.perf_counter_ns()
            due = start + int((log_ns - first_ns) * ns_per_log_ns)
            now = time.perf_counter_ns()
            if due > now:
                time.sleep((due - now) * 1e-9)
                now = time.perf_counter_ns()
            # Late: the loop fell behind, or the sleep overslept (the scheduler of a loaded machine).
            late_s = max(0, now - due) * 1e-9
            report.late_max_s = max(report.late_max_s, late_s)
            report.late_count += late_s > 1e-3
            if clock is not None and log_ns != last_clock_ns:
                clock(encode_clock(log_ns // 1_000_000_000, log_ns % 1_000_000_000))
                last_clock_ns = log_ns
            publish[name](data)
            report.published += 1
        if first_ns is None:
            return report
        report.wall_s = (time.perf_counter_ns() - start) * 1e-9
        report.recorded_s = (log_ns - first_ns) * 1e-9
        return report

    def wait_for_acknowledgements(self, timeout_s: float) -> list[str]:
        """Wait until every reliable reader acknowledged what was sent (a volatile writer's unacknowledged
        samples die with it); the topics still unacknowledged after ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        pending = dict(self.publishers)
        if self.clock is not None:
            pending["/clock"] = self.clock
        late = []
        for name, pub in pending.items():
            left = max(0.0, deadline - time.monotonic())
            if not pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))):
                late.append(name)
        return late
