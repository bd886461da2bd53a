"""Write CDR-serialized ROS 2 messages to MCAP in the layout rosbag2 (Jazzy) uses.

What a file holds (as rosbag2's MCAP storage plugin writes it):

- header profile ``ros2``; the library string names this project;
- one schema per message type: name ``pkg/msg/Type``, encoding ``ros2msg``, data the full message
  definition (see :mod:`contour_monitor.message_definitions`);
- one channel per topic: message encoding ``cdr``, metadata ``offered_qos_profiles`` (the YAML text
  of the offered QoS profiles) and ``topic_type_hash`` (the ``RIHS01_...`` type hash);
- messages with the log time the caller gives (the simulated tick, never the wall clock), a publish
  time (defaults to the log time) and a sequence number counting the messages of each channel
  from 0;
- a metadata record named ``rosbag2`` with key ``serialized_metadata``: the YAML of rosbag2's
  ``BagMetadata`` (version 9, ``ros_distro`` included). As rosbag2 does, one is written when the file
  is opened and one, with the final counts, when it is closed; readers take the last.

:meth:`Ros2McapWriter.for_bag_directory` also lays out a rosbag2 bag directory: ``<dir>/<dir
name>_0.mcap`` plus ``metadata.yaml`` written on close, so tools that expect a bag directory (e.g.
``rosbags`` directory readers, ``ros2 bag info <dir>``) can open it.

No wall-clock time goes into the file: writing the same messages twice gives byte-identical files.

Failure behaviour: every argument is validated before anything touches the file, so a rejected
``add_topic`` or ``write`` (``ValueError``/``TypeError`` naming the topic or type) leaves the
recording intact and the writer usable. Leaving the ``with`` block by an exception still closes the
file properly.

What survives a hard crash (SIGKILL, power loss of the process). The file is written unbuffered: every
record the MCAP writer emits is in the operating system's hands at once. The header and the opening
rosbag2 metadata record (and any :meth:`Ros2McapWriter.add_metadata` record) are written when the file
is opened; a channel's schema and channel records go out with the chunk that closes after its first
message (this writer closes that chunk at once: the Python MCAP writer keeps schemas and channels in
the chunk in progress, and writes no chunk without a message). Messages are buffered in the chunk in
progress until it exceeds ``chunk_size`` bytes (uncompressed) or holds ``chunk_messages`` of one channel,
so a crash loses at most that chunk:
no footer, no summary, no statistics, which :mod:`contour_monitor.bag_reader` reads sequentially.
:meth:`Ros2McapWriter.flush` closes the chunk in progress at any time.
"""

from __future__ import annotations

import os
import re
from array import array
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from importlib import metadata as importlib_metadata
from pathlib import Path
from types import TracebackType
from typing import Any

import yaml
from mcap.reader import make_reader
from mcap.records import ChunkIndex
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter

from .message_definitions import (
    full_message_definition,
    normalize_type_name,
    type_description_hash,
)

__all__ = [
    "DEFAULT_CHUNK_SIZE",
    "LIVE_CHUNK_MESSAGES",
    "LIVE_CHUNK_SIZE",
    "INFINITE_DURATION",
    "METADATA_VERSION",
    "Ros2McapWriter",
    "default_qos_profiles_yaml",
    "offered_qos_yaml",
    "qos_profiles_yaml",
    "read_rosbag2_metadata",
    "validate_topic_name",
]

#: rosbag2 ``BagMetadata`` version written by Jazzy (QoS profiles as a YAML list, enum names).
METADATA_VERSION = 9
#: Default chunk size of the MCAP C++ writer that rosbag2 uses (768 KiB).
DEFAULT_CHUNK_SIZE = 768 * 1024
#: Chunk size of a recording of a running graph (bytes, uncompressed): at most 100 ms of run in one chunk,
#: the most a SIGKILL of the recorder can lose from the file. A tick of the two-axis graph carries at
#: least 855 bytes of message records (31 bytes of record header each, plus the payloads: /drive/feedback
#: 88, /clock 12, /drive/true_state 108, /axis_*/command 52 and /axis_*/estimate 76 twice, the monitor's
#: 44 and 68), so 16 KiB hold at most 16384 / 855 = 19.2 ticks (19 ms at 1 kHz); the plant's three topics
#: alone (301 bytes a tick) would fill it in 54 ticks.
LIVE_CHUNK_SIZE = 16 * 1024
#: And at most this many messages of one channel (25 ticks of a per-tick topic), for a recorder that
#: receives its topics unevenly (one topic's backlog at a time: 16 KiB would hold 137 ticks of feedback).
LIVE_CHUNK_MESSAGES = 25
#: The ``(sec, nsec)`` that rmw reports for an infinite QoS duration.
INFINITE_DURATION = (9223372036, 854775807)

_MAX_U64 = 2**64 - 1
#: A message record's bytes beside its payload: opcode, length, channel, sequence, log and publish time.
_MESSAGE_RECORD_BYTES = 1 + 8 + 2 + 4 + 8 + 8
_CDR_ENCAPSULATION_KINDS = frozenset(range(0x0C))  # CDR/PL_CDR/CDR2/... big and little endian
_COMPRESSION = {
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
    None: CompressionType.NONE,
    "none": CompressionType.NONE,
    "": CompressionType.NONE,
}
_TOPIC_TOKEN_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_QOS_KEYS = (
    "history",
    "depth",
    "reliability",
    "durability",
    "deadline",
    "lifespan",
    "liveliness",
    "liveliness_lease_duration",
    "avoid_ros_namespace_conventions",
)


def _library_string() -> str:
    try:
        ours = importlib_metadata.version("contour_monitor")
    except importlib_metadata.PackageNotFoundError:
        ours = "0.0.0"
    try:
        theirs = importlib_metadata.version("mcap")
    except importlib_metadata.PackageNotFoundError:
        theirs = "unknown"
    return f"contour_monitor/{ours} (CNC feed-drive emulator recorder); mcap-python/{theirs}"


def validate_topic_name(topic: str) -> str:
    """Return ``topic`` if it is a fully qualified ROS 2 topic name, else raise ``ValueError``."""
    if not isinstance(topic, str):
        raise ValueError(f"topic name must be a str, got {topic!r}")
    tokens = topic[1:].split("/")
    if not topic.startswith("/") or topic == "/" or not all(_TOPIC_TOKEN_RE.match(t) for t in tokens):
        raise ValueError(
            f"invalid topic name {topic!r}: expected a fully qualified ROS 2 name such as '/axis_x/command'"
        )
    if "__" in topic:
        raise ValueError(f"invalid topic name {topic!r}: '__' is not allowed in ROS 2 names")
    return topic


def _duration(value: tuple[int, int] | None) -> dict[str, int]:
    sec, nsec = INFINITE_DURATION if value is None else value
    return {"sec": int(sec), "nsec": int(nsec)}


def _dump_yaml(data: Any) -> str:
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=False, allow_unicode=True)


def qos_profiles_yaml(
    *,
    history: str = "keep_last",
    depth: int = 10,
    reliability: str = "reliable",
    durability: str = "volatile",
    liveliness: str = "automatic",
    deadline: tuple[int, int] | None = None,
    lifespan: tuple[int, int] | None = None,
    liveliness_lease_duration: tuple[int, int] | None = None,
    avoid_ros_namespace_conventions: bool = False,
    count: int = 1,
) -> str:
    """YAML text of ``count`` identical offered QoS profiles in rosbag2's (metadata v9) form.

    Durations are ``(sec, nsec)``; ``None`` means infinite, as rmw reports an unset deadline,
    lifespan or lease duration of a discovered publisher.
    """
    profile = {
        "history": history,
        "depth": int(depth),
        "reliability": reliability,
        "durability": durability,
        "deadline": _duration(deadline),
        "lifespan": _duration(lifespan),
        "liveliness": liveliness,
        "liveliness_lease_duration": _duration(liveliness_lease_duration),
        "avoid_ros_namespace_conventions": bool(avoid_ros_namespace_conventions),
    }
    return _dump_yaml([dict(profile) for _ in range(count)]).rstrip("\n")


def default_qos_profiles_yaml() -> str:
    """The profile used when :meth:`Ros2McapWriter.add_topic` is given none: one reliable, volatile,
    keep-last-10 publisher (rclpy's default publisher QoS)."""
    return qos_profiles_yaml()


def _policy(policy: Any, default: str) -> str:
    name = policy.name.lower()
    return default if name == "system_default" else name


def _offered_duration(duration: Any) -> tuple[int, int] | None:
    """``(sec, nsec)`` of a QoS duration; None (infinite) for 0, the default that rmw makes infinite."""
    ns = duration.nanoseconds
    return None if ns == 0 else (ns // 1_000_000_000, ns % 1_000_000_000)


def offered_qos_yaml(profiles: Sequence[Any]) -> str:
    """``offered_qos_profiles`` YAML text of publishers with these QoS profiles (rclpy ``QoSProfile``
    objects: their attributes are read, rclpy is not imported).

    A profile is written as the middleware applies it: a system-default policy as rmw_fastrtps's
    default (reliable, volatile, automatic liveliness), a zero duration as infinite, so that a
    publisher's own profile and the one discovery reports for it give the same text.
    """
    texts = [
        qos_profiles_yaml(
            history=_policy(q.history, "keep_last"),
            depth=q.depth,
            reliability=_policy(q.reliability, "reliable"),
            durability=_policy(q.durability, "volatile"),
            liveliness=_policy(q.liveliness, "automatic"),
            deadline=_offered_duration(q.deadline),
            lifespan=_offered_duration(q.lifespan),
            liveliness_lease_duration=_offered_duration(q.liveliness_lease_duration),
            avoid_ros_namespace_conventions=q.avoid_ros_namespace_conventions,
        )
        for q in profiles
    ]
    return "\n".join(texts)


def _parse_qos_yaml(topic: str, text: str) -> list[dict[str, Any]]:
    if not isinstance(text, str):
        raise ValueError(f"offered QoS profiles for topic {topic!r} must be YAML text, got {text!r}")
    if not text.strip():
        return []
    try:
        profiles = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ValueError(f"offered QoS profiles for topic {topic!r} are not valid YAML: {exc}") from None
    if profiles is None:
        return []
    if not isinstance(profiles, list) or not all(isinstance(p, dict) for p in profiles):
        raise ValueError(f"offered QoS profiles for topic {topic!r} must be a YAML list of mappings")
    for profile in profiles:
        missing = [k for k in _QOS_KEYS if k not in profile]
        if missing:
            raise ValueError(f"offered QoS profile for topic {topic!r} lacks {', '.join(missing)}")
    return profiles


class _WriteThrough:
    """A file every ``write`` of which reaches the operating system before it returns (no buffer in this
    process, partial writes completed), so that what the MCAP writer emitted survives a SIGKILL. Not an
    ``io.RawIOBase``: the MCAP writer would wrap that in a buffer of its own."""

    def __init__(self, path: Path, overwrite: bool) -> None:
        self._raw = open(path, "wb" if overwrite else "xb", buffering=0)  # noqa: SIM115 - closed by close()

    def write(self, data: bytes | bytearray | memoryview) -> int:
        view = memoryview(data)
        while view:
            view = view[self._raw.write(view) :]
        return len(data)

    def tell(self) -> int:
        return self._raw.tell()

    def flush(self) -> None:
        """Nothing to flush: every write went out."""

    def fileno(self) -> int:
        return self._raw.fileno()

    def close(self) -> None:
        self._raw.close()


@dataclass
class _Topic:
    name: str
    type_name: str
    channel_id: int
    qos_yaml: str
    qos: list[dict[str, Any]]
    type_hash: str
    message_count: int = 0
    announced: bool = False  #: its schema and channel records are in the file


class _ChunkIndexes:
    """The chunk indexes an MCAP writer keeps for its summary, as packed integers.

    mcap's writer keeps one ``ChunkIndex`` object per chunk, each with a dict of its channels' message
    index offsets, until the file is closed: about 1.4 KB a chunk, 6.5 MB per minute of a live
    recording's chunks of at most 25 ticks (``LIVE_CHUNK_MESSAGES``), so the recorder's memory grew
    with the length of the run. Here a chunk takes 8 integers plus 2 per channel (about 0.2 KB), and
    the same ``ChunkIndex`` records come back, in order, when the summary is written. Only ``append``
    and iteration are used by the writer (mcap 1.6's ``Writer.finish``).
    """

    _FIELDS = (
        "message_start_time",
        "message_end_time",
        "chunk_start_offset",
        "chunk_length",
        "message_index_length",
        "compressed_size",
        "uncompressed_size",
    )

    def __init__(self) -> None:
        self._numbers = array("Q")  #: per chunk: the _FIELDS, the channel count, then (id, offset) pairs
        self._compressions: list[str] = []

    def append(self, index: ChunkIndex) -> None:
        self._numbers.extend(getattr(index, name) for name in self._FIELDS)
        self._numbers.append(len(index.message_index_offsets))
        for channel_id, offset in index.message_index_offsets.items():
            self._numbers.extend((channel_id, offset))
        self._compressions.append(index.compression)

    def __len__(self) -> int:
        return len(self._compressions)

    def __iter__(self) -> Iterator[ChunkIndex]:
        numbers, at = self._numbers, 0
        fixed = len(self._FIELDS)
        for compression in self._compressions:
            values = dict(zip(self._FIELDS, numbers[at : at + fixed], strict=True))
            count = numbers[at + fixed]
            pairs = numbers[at + fixed + 1 : at + fixed + 1 + 2 * count]
            at += fixed + 1 + 2 * count
            offsets = dict(zip(pairs[0::2], pairs[1::2], strict=True))
            yield ChunkIndex(compression=compression, message_index_offsets=offsets, **values)


class Ros2McapWriter:
    """Writer of one rosbag2-compatible MCAP file. Use as a context manager.

    ``path`` is the ``.mcap`` file to create (it must not exist unless ``overwrite``).
    ``compression`` is ``"zstd"`` (default), ``"lz4"`` or ``None`` (chunk compression; rosbag2
    records this in the storage layer, so ``compression_format``/``compression_mode`` stay ``""``).
    ``chunk_size`` is the uncompressed chunk size in bytes; ``chunk_messages`` (None: no limit) closes a
    chunk also once it holds that many messages of one channel. ``ros_distro`` goes into the metadata.
    ``custom_data`` is rosbag2's free ``str -> str`` map.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        compression: str | None = "zstd",
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        chunk_messages: int | None = None,
        ros_distro: str = "jazzy",
        custom_data: Mapping[str, str] | None = None,
        overwrite: bool = False,
        _metadata_yaml_path: Path | None = None,
    ) -> None:
        path = Path(path)
        key = compression.lower() if isinstance(compression, str) else compression
        if key not in _COMPRESSION:
            raise ValueError(f"unsupported compression {compression!r}: use 'zstd', 'lz4' or None")
        self._compression = _COMPRESSION[key]
        self._check_compression_available(compression)
        if isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size <= 0:
            raise ValueError(f"chunk_size must be a positive int, got {chunk_size!r}")
        if custom_data is not None and not all(
            isinstance(k, str) and isinstance(v, str) for k, v in custom_data.items()
        ):
            raise ValueError("custom_data must map str to str")
        if not path.parent.is_dir():
            raise FileNotFoundError(f"directory of the recording {str(path)!r} does not exist")

        self._path = path
        self._chunk_limits = (chunk_size, chunk_messages or _MAX_U64)
        self._chunk_bytes = 0
        self._chunk_counts: dict[int, int] = {}
        self._metadata_yaml_path = _metadata_yaml_path
        self._ros_distro = str(ros_distro)
        self._custom_data = dict(custom_data) if custom_data else None
        self._topics: dict[str, _Topic] = {}
        self._schema_ids: dict[str, int] = {}
        self._message_count = 0
        self._start_ns: int | None = None
        self._end_ns: int | None = None
        self._closed = False

        self._stream = _WriteThrough(path, overwrite)
        try:
            self._writer = McapWriter(
                self._stream,
                chunk_size=_MAX_U64,  # chunks are closed here (write), by bytes and messages
                compression=self._compression,
            )
            self._writer._Writer__chunk_indices = _ChunkIndexes()  # flat memory for a long recording
            self._writer.start(profile="ros2", library=_library_string())
            # rosbag2 writes the metadata once when it opens the file and again when it closes it.
            self._write_metadata_record()
        except BaseException:
            self._stream.close()
            raise

    @staticmethod
    def _check_compression_available(compression: str | None) -> None:
        if compression == "zstd":
            try:
                import zstandard  # noqa: F401
            except ImportError:
                raise ValueError("zstd compression needs the 'zstandard' package") from None
        elif compression == "lz4":
            try:
                import lz4.frame  # noqa: F401
            except ImportError:
                raise ValueError("lz4 compression needs the 'lz4' package") from None

    @classmethod
    def for_bag_directory(
        cls,
        directory: str | os.PathLike[str],
        **kwargs: Any,
    ) -> Ros2McapWriter:
        """A writer that lays out a rosbag2 bag directory, as ``ros2 bag record -s mcap -o <dir>``.

        Creates ``directory`` (it must not exist, or be empty), writes ``<name>_0.mcap`` into it and,
        on close, ``metadata.yaml``. Keyword arguments are those of the constructor.
        """
        directory = Path(directory)
        if directory.exists() and (not directory.is_dir() or any(directory.iterdir())):
            raise FileExistsError(f"bag directory {str(directory)!r} already exists and is not empty")
        if "_metadata_yaml_path" in kwargs:
            raise TypeError("unexpected keyword argument '_metadata_yaml_path'")
        directory.mkdir(parents=True, exist_ok=True)
        return cls(
            directory / f"{directory.name}_0.mcap",
            _metadata_yaml_path=directory / "metadata.yaml",
            **kwargs,
        )

    # ----------------------------------------------------------------- properties

    @property
    def path(self) -> Path:
        """The ``.mcap`` file being written."""
        return self._path

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def message_count(self) -> int:
        return self._message_count

    @property
    def topic_message_counts(self) -> dict[str, int]:
        """Messages written so far, per topic, in the order the topics were added."""
        return {name: t.message_count for name, t in self._topics.items()}

    @property
    def topics(self) -> dict[str, str]:
        """Topic name -> message type (``pkg/msg/Type``), in the order the topics were added."""
        return {name: t.type_name for name, t in self._topics.items()}

    # ----------------------------------------------------------------- writing

    def _check_open(self) -> None:
        if self._closed:
            raise ValueError(f"recording {str(self._path)!r} is closed")

    def add_topic(
        self,
        topic: str,
        type_name: str,
        qos_profiles_yaml: str | None = None,
        *,
        type_hash: str | None = None,
    ) -> int:
        """Register ``topic`` carrying ``type_name`` (``pkg/msg/Type``); return its channel id.

        ``qos_profiles_yaml`` is the YAML text of the offered QoS profiles (see
        :func:`qos_profiles_yaml`); ``None`` means :func:`default_qos_profiles_yaml`. ``type_hash``
        defaults to the installed type description's ``RIHS01_...`` hash. Adding a topic again with
        the same type and QoS returns the same channel id; with a different type or QoS it raises
        ``ValueError``. The schema of a type is written once, with the full message definition.
        """
        self._check_open()
        validate_topic_name(topic)
        try:
            normalized = normalize_type_name(type_name)
        except ValueError as exc:
            raise ValueError(f"topic {topic!r}: {exc}") from None
        qos_yaml = default_qos_profiles_yaml() if qos_profiles_yaml is None else qos_profiles_yaml
        qos = _parse_qos_yaml(topic, qos_yaml)
        if type_hash is not None and not isinstance(type_hash, str):
            raise ValueError(f"type_hash for topic {topic!r} must be a str, got {type_hash!r}")

        existing = self._topics.get(topic)
        if existing is not None:
            if existing.type_name != normalized:
                raise ValueError(
                    f"topic {topic!r} is already recorded with type {existing.type_name!r}, "
                    f"not {normalized!r}"
                )
            if existing.qos_yaml != qos_yaml:
                raise ValueError(f"topic {topic!r} is already recorded with other offered QoS profiles")
            return existing.channel_id

        # Everything that can fail is done before the file is touched.
        definition = None
        if normalized not in self._schema_ids:
            definition = full_message_definition(normalized).encode("utf-8")
        hash_string = type_description_hash(normalized) if type_hash is None else type_hash

        if definition is not None:
            self._schema_ids[normalized] = self._writer.register_schema(
                name=normalized, encoding="ros2msg", data=definition
            )
        channel_id = self._writer.register_channel(
            topic=topic,
            message_encoding="cdr",
            schema_id=self._schema_ids[normalized],
            metadata={"offered_qos_profiles": qos_yaml, "topic_type_hash": hash_string},
        )
        self._topics[topic] = _Topic(topic, normalized, channel_id, qos_yaml, qos, hash_string)
        return channel_id

    def write(
        self,
        topic: str,
        serialized_cdr: bytes | bytearray | memoryview,
        log_time_ns: int,
        publish_time_ns: int | None = None,
        sequence: int | None = None,
    ) -> None:
        """Write one CDR-serialized message on a registered ``topic``.

        ``log_time_ns`` is the MCAP log time (the design writes the message's header stamp / tick
        time here); ``publish_time_ns`` defaults to it; ``sequence`` to the count of the topic's
        messages written before (the recorder gives the order of arrival instead). Raises
        ``ValueError`` naming the topic for an unknown topic, a payload that is not CDR, or a time
        outside ``[0, 2**64)``, and ``TypeError`` for a payload that is not bytes-like; the file is
        unchanged then.
        """
        self._check_open()
        entry = self._topics.get(topic)
        if entry is None:
            raise ValueError(f"topic {topic!r} was not added to the recording (call add_topic first)")
        if not isinstance(serialized_cdr, bytes | bytearray | memoryview):
            raise TypeError(
                f"message on topic {topic!r} must be CDR bytes, got {type(serialized_cdr).__name__}"
            )
        data = bytes(serialized_cdr)
        if len(data) < 4 or data[0] != 0 or data[1] not in _CDR_ENCAPSULATION_KINDS:
            raise ValueError(
                f"message on topic {topic!r} is not CDR: it must start with a 4-byte encapsulation header"
            )
        log_time = self._check_time(topic, "log_time_ns", log_time_ns)
        publish_time = (
            log_time
            if publish_time_ns is None
            else self._check_time(topic, "publish_time_ns", publish_time_ns)
        )

        self._writer.add_message(
            channel_id=entry.channel_id,
            log_time=log_time,
            data=data,
            publish_time=publish_time,
            sequence=entry.message_count if sequence is None else sequence,
        )
        self._chunk_bytes += len(data) + _MESSAGE_RECORD_BYTES
        in_chunk = self._chunk_counts[entry.channel_id] = self._chunk_counts.get(entry.channel_id, 0) + 1
        max_bytes, max_messages = self._chunk_limits
        # The chunk holding a channel's definition goes out with its first message, not once it is full.
        if not entry.announced or self._chunk_bytes > max_bytes or in_chunk >= max_messages:
            self._writer.flush()
            self._chunk_bytes, self._chunk_counts = 0, {}
            entry.announced = True
        entry.message_count += 1
        self._message_count += 1
        self._start_ns = log_time if self._start_ns is None else min(self._start_ns, log_time)
        self._end_ns = log_time if self._end_ns is None else max(self._end_ns, log_time)

    @staticmethod
    def _check_time(topic: str, name: str, value: int) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            try:
                import numpy as np  # numpy integers are fine

                if isinstance(value, np.integer):
                    value = int(value)
            except ImportError:  # pragma: no cover
                pass
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"{name} for topic {topic!r} must be an int of nanoseconds, got {value!r}")
        if not 0 <= value <= _MAX_U64:
            raise ValueError(f"{name} for topic {topic!r} is outside [0, 2**64): {value}")
        return value

    def flush(self, *, fsync: bool = False) -> None:
        """Write the chunk in progress and everything buffered to the file (optionally fsync)."""
        self._check_open()
        self._writer.flush()
        self._chunk_bytes, self._chunk_counts = 0, {}
        if fsync:
            os.fsync(self._stream.fileno())

    # ----------------------------------------------------------------- metadata

    def add_metadata(self, name: str, values: Mapping[str, str]) -> None:
        """Write an MCAP metadata record ``name`` (a ``str -> str`` map) into the file, at once.

        rosbag2's own record is named ``rosbag2``; that name is refused here.
        """
        self._check_open()
        if not isinstance(name, str) or not name or name == "rosbag2":
            raise ValueError(
                f"metadata record name must be a non-empty str other than 'rosbag2', got {name!r}"
            )
        if not all(isinstance(k, str) and isinstance(v, str) for k, v in values.items()):
            raise ValueError(f"metadata record {name!r} must map str to str")
        self._writer.add_metadata(name, dict(values))

    @property
    def starting_time_ns(self) -> int:
        """Earliest log time written (0 while nothing is written)."""
        return self._start_ns if self._start_ns is not None else 0

    @property
    def duration_ns(self) -> int:
        """Latest minus earliest log time written, as rosbag2 computes the bag duration."""
        if self._start_ns is None or self._end_ns is None:
            return 0
        return self._end_ns - self._start_ns

    def bag_metadata(self) -> dict[str, Any]:
        """rosbag2's ``BagMetadata`` for what is written so far, as a plain dict (version 9)."""
        start = {"nanoseconds_since_epoch": self.starting_time_ns}
        duration = {"nanoseconds": self.duration_ns}
        return {
            "version": METADATA_VERSION,
            "storage_identifier": "mcap",
            "duration": dict(duration),
            "starting_time": dict(start),
            "message_count": self._message_count,
            "topics_with_message_count": [
                {
                    "topic_metadata": {
                        "name": t.name,
                        "type": t.type_name,
                        "serialization_format": "cdr",
                        "offered_qos_profiles": t.qos,
                        "type_description_hash": t.type_hash,
                    },
                    "message_count": t.message_count,
                }
                for t in self._topics.values()
            ],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [self._path.name],
            "files": [
                {
                    "path": self._path.name,
                    "starting_time": dict(start),
                    "duration": dict(duration),
                    "message_count": self._message_count,
                }
            ],
            "custom_data": dict(self._custom_data) if self._custom_data else None,
            "ros_distro": self._ros_distro,
        }

    def _write_metadata_record(self) -> None:
        self._writer.add_metadata("rosbag2", {"serialized_metadata": _dump_yaml(self.bag_metadata())})

    def close(self) -> None:
        """Write the final rosbag2 metadata record, the MCAP summary and footer; close the file.

        For a bag-directory writer, then write ``metadata.yaml`` (atomically). Idempotent.
        """
        if self._closed:
            return
        self._closed = True
        try:
            self._write_metadata_record()
            self._writer.finish()
        finally:
            self._stream.close()
        if self._metadata_yaml_path is not None:
            text = _dump_yaml({"rosbag2_bagfile_information": self.bag_metadata()})
            tmp = self._metadata_yaml_path.with_name(self._metadata_yaml_path.name + ".tmp")
            tmp.write_text(text, encoding="utf-8")
            os.replace(tmp, self._metadata_yaml_path)

    def __enter__(self) -> Ros2McapWriter:
        return self

    def __exit__(
        self,
        _exc_type: type[BaseException] | None,
        _exc: BaseException | None,
        _tb: TracebackType | None,
    ) -> None:
        self.close()

    def __del__(self) -> None:  # pragma: no cover - best effort only
        try:
            if not self._closed:
                self.close()
        except Exception:
            pass


def read_rosbag2_metadata(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Parse the last ``rosbag2`` metadata record of an MCAP file (rosbag2's ``BagMetadata``)."""
    found: dict[str, str] | None = None
    with open(path, "rb") as f:
        for record in make_reader(f).iter_metadata():
            if record.name == "rosbag2":
                found = record.metadata
    if found is None or "serialized_metadata" not in found:
        raise ValueError(f"{str(path)!r} has no rosbag2 metadata record")
    return yaml.safe_load(found["serialized_metadata"])
