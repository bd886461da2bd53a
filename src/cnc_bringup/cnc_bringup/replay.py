"""`cnc replay BAG`: a recording's messages republished at their recorded times, as ``ros2 bag play``.

The bag (a ``.mcap`` file, or a rosbag2 bag directory holding one) is read through once before anything
is published (:func:`read_bag`, :class:`contour_monitor.bag_reader.BagStream`, CRCs checked): every
channel's topic, type (the schema name) and recorded QoS (rosbag2's ``offered_qos_profiles`` channel
metadata), each topic's message count and first and last log time; no message is kept. A file that
is missing, not MCAP, not ROS 2 (a channel of the selected topics that is not CDR of a ``ros2msg``
schema), damaged or cut short (no footer) is refused with one line (exit 2), as is a ``--topics``
name the bag does not hold. The messages are read again as they are played (:meth:`Bag.messages`,
in log-time order through the summary's chunk indexes): only the chunks whose times overlap the
current one are in memory.

The messages go out in log-time order (ties in file order) through :class:`cnc_ros.player.Player`:
one publisher per topic with the recorded QoS, each payload at ``(log time - first log time) / rate``
after the start, unchanged. ``--clock`` adds ``/clock`` = the log time of each message before it (the
bag's own ``/clock`` is then not replayed), so that a node on ``use_sim_time`` runs on the recording's
time. ``--loop`` plays the bag again until Ctrl-C; Ctrl-C ends a replay cleanly (exit 130).
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from mcap.records import Channel, Schema

from contour_monitor.bag_reader import BagError, BagStream, mcap_file_of, messages_in_log_time_order

from .preflight import InputError, check_run_environment

__all__ = ["Bag", "BagTopic", "read_bag", "run_command"]

#: Seconds the replay waits, after its last message, for reliable readers to acknowledge everything.
ACK_TIMEOUT_S = 10.0
_ROS2_SCHEMA_ENCODINGS = ("ros2msg", "ros2idl")


@dataclass
class BagTopic:
    """One recorded topic (one channel; a second channel of the same topic must agree on its type)."""

    name: str
    type_name: str  #: ``pkg/msg/Type``, the channel's schema name
    qos_profiles: list[dict]  #: rosbag2's ``offered_qos_profiles``, YAML-loaded
    message_encoding: str
    schema_encoding: str
    count: int = 0


@dataclass
class Bag:
    """What :func:`read_bag` reads: the topics, with their message counts and first and last log times;
    :meth:`messages` reads the messages."""

    path: Path
    file: Path  #: the ``.mcap`` file
    topics: dict[str, BagTopic] = field(default_factory=dict)
    times: dict[str, tuple[int, int]] = field(default_factory=dict)  #: topic -> first, last log time (ns)

    def span_ns(self, topics: Iterable[str]) -> tuple[int, int] | None:
        """The first and last log time of the messages of ``topics`` (None: they have none)."""
        spans = [self.times[t] for t in topics if t in self.times]
        return (min(a for a, _ in spans), max(b for _, b in spans)) if spans else None

    def messages(self, topics: Iterable[str]) -> Iterator[tuple[int, str, bytes]]:
        """``(log time ns, topic, CDR payload)`` of ``topics`` in log-time order, ties in file order, read
        from the file as they are taken (:func:`contour_monitor.bag_reader.messages_in_log_time_order`:
        only the chunks whose times overlap the one being played are in memory)."""
        for log_time, channel, data in messages_in_log_time_order(self.file, topics):
            yield log_time, channel.topic, data


def _mcap_file(path: Path) -> Path:
    """The bag's ``.mcap`` file, as every reader of a recording finds it (a refusal: one line)."""
    try:
        return mcap_file_of(path)
    except BagError as exc:
        raise InputError(str(exc)) from None


def _topic_of(channel: Channel, schemas: dict[int, Schema], path: Path) -> BagTopic:
    schema = schemas.get(channel.schema_id)
    text = channel.metadata.get("offered_qos_profiles", "")
    try:
        profiles = yaml.safe_load(text) if text.strip() else []
    except yaml.YAMLError as exc:
        raise InputError(
            f"{path}: {channel.topic}: offered_qos_profiles is not YAML ({exc})".replace("\n", " ")
        ) from None
    if not isinstance(profiles, list) or not all(isinstance(p, dict) for p in profiles):
        raise InputError(f"{path}: {channel.topic}: offered_qos_profiles is not a list of QoS profiles")
    return BagTopic(
        channel.topic,
        schema.name if schema is not None else "",
        profiles,
        channel.message_encoding,
        schema.encoding if schema is not None else "",
    )


def read_bag(path: str | os.PathLike[str]) -> Bag:
    """Every topic of the recording at ``path``, with its message count and first and last log time;
    :class:`InputError` (one line) if it cannot be replayed: missing, not MCAP, damaged (a CRC
    included) or cut short. Keeps no message.

    Reads the records front to back, so that a file cut short is told by its missing footer rather than
    by a summary that is not there.
    """
    file = _mcap_file(Path(path))
    bag = Bag(Path(path), file)
    times = bag.times
    try:
        stream = BagStream(file, validate_crcs=True)
        for channel, log_time, _, _ in stream:
            span = times.get(channel.topic)
            if span is None:
                times[channel.topic] = (log_time, log_time)
            elif log_time < span[0] or log_time > span[1]:
                times[channel.topic] = (min(span[0], log_time), max(span[1], log_time))
    except BagError as exc:
        raise InputError(str(exc)) from None
    except OSError as exc:
        raise InputError(f"{file}: {exc.strerror or exc}") from None
    contents = stream.contents
    if not contents.complete:
        read = sum(contents.counts.values())
        raise InputError(f"{file}: truncated or damaged after {read} messages: {contents.problem}")
    if contents.profile not in ("ros2", ""):
        raise InputError(f"{file}: an MCAP of profile {contents.profile!r}, not a ROS 2 recording")
    for channel in contents.channels.values():  # a topic's first channel (one without messages too)
        if channel.topic not in bag.topics:
            bag.topics[channel.topic] = _topic_of(channel, contents.schemas, file)
    for name, count in contents.counts.items():
        bag.topics[name].count = count
    return bag


def selected_topics(bag: Bag, topics: list[str] | None, clock: bool) -> dict[str, BagTopic]:
    """The topics to replay: ``topics`` (each must be in the bag), else all; without ``/clock`` when the
    replay drives it. :class:`InputError` for an unknown name or a topic that is not ROS 2 CDR."""
    if topics:
        unknown = [t for t in topics if t not in bag.topics]
        if unknown:
            raise InputError(
                f"--topics: {', '.join(unknown)} not in {bag.path} "
                f"(it holds {', '.join(bag.topics) or 'none'})"
            )
    chosen = {t: bag.topics[t] for t in (topics or bag.topics) if not (clock and t == "/clock")}
    for t in chosen.values():
        if t.message_encoding != "cdr" or t.schema_encoding not in _ROS2_SCHEMA_ENCODINGS:
            raise InputError(
                f"{bag.path}: {t.name} holds {t.message_encoding or 'no'} messages of a "
                f"{t.schema_encoding or 'missing'} schema, not ROS 2 CDR: cannot republish it"
            )
    return chosen


def _replay_topics(chosen: dict[str, BagTopic]) -> tuple[list, list[str]]:
    """The player's topics (message class, QoS from the recording) and a line for each topic."""
    from cnc_ros.canonical import message_class
    from cnc_ros.player import ReplayTopic, qos_from_recorded

    out, lines = [], []
    for t in chosen.values():
        try:
            msg_class = message_class(t.type_name)
            qos, why = qos_from_recorded(t.qos_profiles)
        except (ImportError, AttributeError) as exc:
            raise InputError(f"{t.name}: message type {t.type_name!r} is not installed ({exc})") from None
        except (ValueError, TypeError) as exc:
            raise InputError(f"{t.name}: recorded QoS: {exc}") from None
        out.append(ReplayTopic(t.name, msg_class, qos))
        lines.append(
            f"  {t.name}  {t.type_name}  {t.count} messages  {_qos_text(qos)}{f' ({why})' if why else ''}"
        )
    return out, lines


def _qos_text(qos) -> str:
    history = f"keep_last {qos.depth}" if qos.history.name == "KEEP_LAST" else "keep_all"
    return f"{qos.reliability.name.lower()} {qos.durability.name.lower()} {history}"


def _clock_qos(bag: Bag):
    """``/clock``'s QoS: the recorded one, else the graph's contract."""
    from cnc_ros.contract import topic
    from cnc_ros.player import qos_from_recorded

    recorded = bag.topics.get("/clock")
    return qos_from_recorded(recorded.qos_profiles)[0] if recorded else topic("/clock").qos


def _check_arguments(args) -> None:
    if not args.rate > 0:
        raise InputError(f"--rate {args.rate}: must be greater than 0")
    if not args.delay >= 0:
        raise InputError(f"--delay {args.delay}: must be 0 or more")


def run_command(args) -> int:
    """`cnc replay` from its parsed arguments; see the module docstring."""
    _check_arguments(args)
    check_run_environment(None)  # before rclpy loads: an unknown RMW would exit at once
    bag = read_bag(args.bag)
    chosen = selected_topics(bag, args.topics, args.clock)
    span = bag.span_ns(chosen)
    if span is None:
        raise InputError(f"{bag.path}: no message of {', '.join(chosen) or 'any topic'} to replay")
    topics, lines = _replay_topics(chosen)
    count = sum(t.count for t in chosen.values())
    clock = ", /clock from the log times" if args.clock else ""
    span_s = (span[1] - span[0]) * 1e-9
    print(
        f"replaying {bag.path}: {count} messages of {len(chosen)} topics over {span_s:.3f} s, "
        f"rate {args.rate:g}{clock}"
    )
    print("\n".join(lines), flush=True)
    return _play(args, topics, lambda: bag.messages(chosen), _clock_qos(bag) if args.clock else None)


def _play(args, topics: list, messages: Callable[[], Iterable[tuple[int, str, bytes]]], clock_qos) -> int:
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from cnc_ros.player import Player
    from cnc_ros.process import die_with_parent, end_node_process

    # Python's own SIGINT handler: Ctrl-C raises KeyboardInterrupt in the timing loop, and the finally
    # below destroys the publishers and the context before `cnc` says "interrupted".
    die_with_parent()  # started by a harness (a test): it ends with its starter
    rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("cnc_replay", start_parameter_services=False)
    try:
        player = Player(node, topics, clock_qos)
        if args.wait_for_subscribers:
            player.wait_for_subscribers(
                lambda line: print(f"cnc replay: {line}", file=sys.stderr, flush=True)
            )
        time.sleep(args.delay)
        passes = 0
        while True:
            passes += 1
            r = player.play(messages(), args.rate)
            pace = r.recorded_s / r.wall_s if r.wall_s > 0 else float("nan")
            print(
                f"pass {passes}: {r.published} messages in {r.wall_s:.3f} s ({pace:.2f}x the recorded pace), "
                f"{r.late_count} more than 1 ms late, at most {1e3 * r.late_max_s:.1f} ms",
                flush=True,
            )
            if not args.loop:
                break
        unacknowledged = player.wait_for_acknowledgements(ACK_TIMEOUT_S)
        if unacknowledged:
            print(
                f"cnc replay: not acknowledged by every reader: {', '.join(unacknowledged)}", file=sys.stderr
            )
    finally:
        # Everything is published and acknowledged: a FastDDS deletion livelock (cnc_ros.process) met
        # here while a reader's participant left at the same moment kept a replay busy for minutes.
        # Never a SIGALRM into a caller's process (cnc_bringup.cli.main).
        end_node_process(node, bounded=args.as_program)
    return 0
