"""Ros2McapWriter: rosbag2-layout MCAP files, read back with mcap/mcap_ros2 and with rosbags."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from builtin_interfaces.msg import Time
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.duration import Duration, Infinite
from rclpy.qos import DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader
from rosbags.interfaces import QosDurability, QosHistory, QosReliability
from rosbags.rosbag2 import Reader as Rosbag2Reader
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from contour_monitor.mcap_writer import (
    INFINITE_DURATION,
    METADATA_VERSION,
    Ros2McapWriter,
    offered_qos_yaml,
    qos_profiles_yaml,
    read_rosbag2_metadata,
)
from contour_monitor.message_definitions import full_message_definition, type_description_hash

TS_NS = 1_000_000  # 1 ms servo period
T0_NS = 5 * 1_000_000_000  # recording starts at 5 s of simulated time
N_TICKS = 40
JS = "sensor_msgs/msg/JointState"
CLOCK = "rosgraph_msgs/msg/Clock"
JS_TOPICS = ["/cnc/reference", "/drive/feedback", "/axis_x/command", "/axis_y/command"]
COMMAND_TOPICS = {"/axis_x/command", "/axis_y/command"}  # effort only: position/velocity empty


def _stamp(t_ns: int) -> Time:
    return Time(sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)


def _make_messages() -> list[tuple[str, bytes, int, object]]:
    """(topic, cdr, log time, message) for N_TICKS ticks, each message stamped with its tick."""
    out = []
    for k in range(N_TICKS):
        t = T0_NS + k * TS_NS
        clock = Clock(clock=_stamp(t))
        out.append(("/clock", serialize_message(clock), t, clock))
        for i, topic in enumerate(JS_TOPICS):
            js = JointState(name=["x", "y"])
            js.header.stamp = _stamp(t)
            if topic in COMMAND_TOPICS:
                js.effort = [0.001 * k + i, -0.5 * k]
            else:
                js.position = [1e-6 * k + i, 2e-6 * k]
                js.velocity = [0.17 * k, -0.01 * i]
                js.effort = [0.25 * i, 0.5]
            out.append((topic, serialize_message(js), t, js))
    return out


MESSAGES = _make_messages()  # serialized once: identical payload bytes for every file in this module


def _record(writer: Ros2McapWriter, messages=MESSAGES) -> Ros2McapWriter:
    with writer as w:
        w.add_topic("/clock", CLOCK, qos_profiles_yaml(depth=1, reliability="best_effort"))
        for topic in JS_TOPICS:
            w.add_topic(topic, JS)
        for topic, cdr, t, _ in messages:
            w.write(topic, cdr, t)
    return writer


@pytest.fixture(scope="module")
def mcap_file(tmp_path_factory) -> Path:
    return _record(Ros2McapWriter(tmp_path_factory.mktemp("file") / "run.mcap")).path


@pytest.fixture(scope="module")
def bag_dir(tmp_path_factory) -> Path:
    directory = tmp_path_factory.mktemp("bags") / "run_bag"
    _record(Ros2McapWriter.for_bag_directory(directory))
    return directory


def _expected_counts() -> dict[str, int]:
    counts: dict[str, int] = {}
    for topic, *_ in MESSAGES:
        counts[topic] = counts.get(topic, 0) + 1
    return counts


# ------------------------------------------------------------------ mcap / mcap_ros2 reader


def test_mcap_reader_sees_rosbag2_layout(mcap_file):
    with mcap_file.open("rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        summary = reader.get_summary()
    assert header.profile == "ros2"
    assert header.library.startswith("contour_monitor/")
    schemas = {s.name: s for s in summary.schemas.values()}
    assert set(schemas) == {CLOCK, JS}  # one schema per type, not per topic
    for name, schema in schemas.items():
        assert schema.encoding == "ros2msg"
        assert schema.data.decode() == full_message_definition(name)
    channels = {c.topic: c for c in summary.channels.values()}
    assert list(channels) == ["/clock", *JS_TOPICS]
    for topic, channel in channels.items():
        assert channel.message_encoding == "cdr"
        assert schemas[CLOCK if topic == "/clock" else JS].id == channel.schema_id
        qos = yaml.safe_load(channel.metadata["offered_qos_profiles"])
        assert isinstance(qos, list) and qos[0]["history"] == "keep_last"
        assert channel.metadata["topic_type_hash"] == type_description_hash(
            CLOCK if topic == "/clock" else JS
        )
    assert yaml.safe_load(channels["/clock"].metadata["offered_qos_profiles"])[0]["reliability"] == (
        "best_effort"
    )
    stats = summary.statistics
    assert stats.message_count == len(MESSAGES)
    counts = {summary.channels[cid].topic: n for cid, n in stats.channel_message_counts.items()}
    assert counts == _expected_counts()
    assert stats.message_start_time == T0_NS
    assert stats.message_end_time == T0_NS + (N_TICKS - 1) * TS_NS


def test_mcap_ros2_decoded_fields_equal_written(mcap_file):
    with mcap_file.open("rb") as f:
        decoded = list(make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages())
    assert len(decoded) == len(MESSAGES)
    sequences: dict[str, int] = {}
    # Log-time order; within a tick the file order is kept, which is the order written.
    for (topic, cdr, t, original), (_, channel, message, msg) in zip(MESSAGES, decoded, strict=True):
        assert channel.topic == topic
        assert message.data == cdr
        assert message.log_time == t
        assert message.publish_time == t
        assert message.sequence == sequences.get(topic, 0)
        sequences[topic] = message.sequence + 1
        if topic == "/clock":
            assert (msg.clock.sec, msg.clock.nanosec) == (original.clock.sec, original.clock.nanosec)
        else:
            stamp = msg.header.stamp
            assert stamp.sec * 1_000_000_000 + stamp.nanosec == t  # log time == header stamp
            assert msg.name == list(original.name)
            assert list(msg.position) == list(original.position)
            assert list(msg.velocity) == list(original.velocity)
            assert list(msg.effort) == list(original.effort)


# ------------------------------------------------------------------ rosbag2 metadata record


def _check_bag_metadata(meta: dict, relative_file: str) -> None:
    assert meta["version"] == METADATA_VERSION == 9
    assert meta["storage_identifier"] == "mcap"
    assert meta["ros_distro"] == "jazzy"
    assert meta["message_count"] == len(MESSAGES)
    assert meta["starting_time"] == {"nanoseconds_since_epoch": T0_NS}
    assert meta["duration"] == {"nanoseconds": (N_TICKS - 1) * TS_NS}
    assert meta["compression_format"] == "" and meta["compression_mode"] == ""
    assert meta["relative_file_paths"] == [relative_file]
    assert meta["files"] == [
        {
            "path": relative_file,
            "starting_time": {"nanoseconds_since_epoch": T0_NS},
            "duration": {"nanoseconds": (N_TICKS - 1) * TS_NS},
            "message_count": len(MESSAGES),
        }
    ]
    topics = {t["topic_metadata"]["name"]: t for t in meta["topics_with_message_count"]}
    assert {name: t["message_count"] for name, t in topics.items()} == _expected_counts()
    for name, entry in topics.items():
        md = entry["topic_metadata"]
        type_name = CLOCK if name == "/clock" else JS
        assert md["type"] == type_name
        assert md["serialization_format"] == "cdr"
        assert md["type_description_hash"] == type_description_hash(type_name)
        assert isinstance(md["offered_qos_profiles"], list)  # v9: a YAML list, not a string
        assert md["offered_qos_profiles"][0]["durability"] == "volatile"


def test_rosbag2_metadata_record(mcap_file):
    with mcap_file.open("rb") as f:
        records = [m for m in make_reader(f).iter_metadata() if m.name == "rosbag2"]
    # Written at open (empty) and at close (final), as rosbag2 does; readers take the last.
    assert len(records) == 2
    assert all(set(r.metadata) == {"serialized_metadata"} for r in records)
    first = yaml.safe_load(records[0].metadata["serialized_metadata"])
    assert first["message_count"] == 0 and first["topics_with_message_count"] == []
    _check_bag_metadata(yaml.safe_load(records[-1].metadata["serialized_metadata"]), "run.mcap")
    _check_bag_metadata(read_rosbag2_metadata(mcap_file), "run.mcap")


def test_bag_directory_layout_and_metadata_yaml(bag_dir):
    assert sorted(p.name for p in bag_dir.iterdir()) == ["metadata.yaml", "run_bag_0.mcap"]
    info = yaml.safe_load((bag_dir / "metadata.yaml").read_text())
    assert list(info) == ["rosbag2_bagfile_information"]
    _check_bag_metadata(info["rosbag2_bagfile_information"], "run_bag_0.mcap")
    assert info["rosbag2_bagfile_information"] == read_rosbag2_metadata(bag_dir / "run_bag_0.mcap")


# ------------------------------------------------------------------ rosbags


@pytest.mark.parametrize("form", ["mcap_file", "bag_dir"])
def test_rosbags_reads_counts_times_and_payloads(form, request):
    path = request.getfixturevalue(form)
    with Rosbag2Reader(path) as reader:
        assert reader.message_count == len(MESSAGES)
        assert reader.start_time == T0_NS
        assert reader.end_time == T0_NS + (N_TICKS - 1) * TS_NS + 1  # rosbags: end is exclusive
        assert {c.topic: c.msgcount for c in reader.connections} == _expected_counts()
        assert {c.topic: c.msgtype for c in reader.connections} == {
            "/clock": CLOCK,
            **{t: JS for t in JS_TOPICS},
        }
        qos = {c.topic: c.ext.offered_qos_profiles[0] for c in reader.connections}
        assert qos["/clock"].reliability == QosReliability.BEST_EFFORT
        assert qos["/clock"].depth == 1
        assert qos["/cnc/reference"].reliability == QosReliability.RELIABLE
        assert qos["/cnc/reference"].durability == QosDurability.VOLATILE
        assert qos["/cnc/reference"].history == QosHistory.KEEP_LAST
        if form == "bag_dir":
            assert reader.ros_distro == "jazzy"
        got = [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()]
    assert sorted(got) == sorted((topic, t, cdr) for topic, cdr, t, _ in MESSAGES)


@pytest.mark.parametrize("form", ["mcap_file", "bag_dir"])
def test_rosbags_anyreader_deserializes_with_embedded_definitions(form, request):
    path = request.getfixturevalue(form)
    originals = {(topic, t): msg for topic, _, t, msg in MESSAGES}
    seen = 0
    with AnyReader([path]) as reader:
        for connection, t, raw in reader.messages():
            if connection.topic in COMMAND_TOPICS:
                # rclpy (rmw_fastrtps) pads CDR after empty float64[] fields by more than the 3 bytes
                # rosbags tolerates, so rosbags refuses these payloads (mcap_ros2 decodes them).
                continue
            msg = reader.deserialize(raw, connection.msgtype)
            original = originals[(connection.topic, t)]
            if connection.topic == "/clock":
                assert (msg.clock.sec, msg.clock.nanosec) == (original.clock.sec, original.clock.nanosec)
            else:
                assert msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec == t
                assert list(msg.name) == list(original.name)
                assert list(msg.position) == list(original.position)
                assert list(msg.velocity) == list(original.velocity)
                assert list(msg.effort) == list(original.effort)
            seen += 1
    assert seen == sum(n for topic, n in _expected_counts().items() if topic not in COMMAND_TOPICS)


# ------------------------------------------------------------------ determinism


def test_same_data_gives_byte_identical_files(tmp_path, mcap_file, bag_dir):
    again = _record(Ros2McapWriter(tmp_path / "run.mcap")).path
    assert again.read_bytes() == mcap_file.read_bytes()
    again_dir = tmp_path / "run_bag"
    _record(Ros2McapWriter.for_bag_directory(again_dir))
    for name in ("run_bag_0.mcap", "metadata.yaml"):
        assert (again_dir / name).read_bytes() == (bag_dir / name).read_bytes()


@pytest.mark.parametrize("compression", [None, "lz4", "zstd"])
def test_compression_options_round_trip(tmp_path, compression):
    messages = MESSAGES[:50]
    path = _record(
        Ros2McapWriter(tmp_path / "c.mcap", compression=compression, chunk_size=1024), messages
    ).path
    with path.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        got = [(c.topic, m.log_time, m.data) for _, c, m in reader.iter_messages()]
    expected_codec = {None: "", "lz4": "lz4", "zstd": "zstd"}[compression]
    assert len(summary.chunk_indexes) > 1
    assert {ci.compression for ci in summary.chunk_indexes} == {expected_codec}
    assert got == [(topic, t, cdr) for topic, cdr, t, _ in messages]


# ------------------------------------------------------------------ validation and failure safety


def _read_all(path: Path) -> list[tuple[str, int, bytes]]:
    with path.open("rb") as f:
        return [(c.topic, m.log_time, m.data) for _, c, m in make_reader(f).iter_messages()]


def test_rejected_calls_leave_recording_intact(tmp_path):
    clock_cdr = MESSAGES[0][1]
    path = tmp_path / "safe.mcap"
    with Ros2McapWriter(path) as w:
        w.add_topic("/clock", CLOCK)
        w.write("/clock", clock_cdr, T0_NS)
        with pytest.raises(ValueError, match="no_such_pkg/msg/Nope"):
            w.add_topic("/bad_type", "no_such_pkg/msg/Nope")
        with pytest.raises(ValueError, match="'bad topic'"):
            w.add_topic("bad topic", JS)
        with pytest.raises(ValueError, match="'/9axis'"):
            w.add_topic("/9axis", JS)
        with pytest.raises(ValueError, match="'not/a/type/name'"):
            w.add_topic("/fine", "not/a/type/name")
        with pytest.raises(ValueError, match="'/clock'.*already recorded"):
            w.add_topic("/clock", JS)
        with pytest.raises(ValueError, match="'/clock'"):
            w.add_topic("/clock", CLOCK, "this: [is not a list")
        assert w.add_topic("/clock", CLOCK) == w.add_topic("/clock", "rosgraph_msgs/Clock")
        with pytest.raises(ValueError, match="'/unknown'"):
            w.write("/unknown", clock_cdr, T0_NS)
        with pytest.raises(ValueError, match="'/clock'.*not CDR"):
            w.write("/clock", b"\x07\x07", T0_NS)
        with pytest.raises(TypeError, match="'/clock'"):
            w.write("/clock", "text", T0_NS)
        with pytest.raises(ValueError, match="log_time_ns.*'/clock'"):
            w.write("/clock", clock_cdr, -1)
        with pytest.raises(ValueError, match="log_time_ns.*'/clock'"):
            w.write("/clock", clock_cdr, 1.5)
        w.write("/clock", clock_cdr, T0_NS + TS_NS)
        assert w.topic_message_counts == {"/clock": 2}
    assert _read_all(path) == [("/clock", T0_NS, clock_cdr), ("/clock", T0_NS + TS_NS, clock_cdr)]
    assert read_rosbag2_metadata(path)["message_count"] == 2
    with pytest.raises(ValueError, match="closed"):
        w.write("/clock", clock_cdr, T0_NS)


def test_exception_inside_with_still_finishes_file(tmp_path):
    path = tmp_path / "crash.mcap"
    with pytest.raises(RuntimeError, match="controller blew up"), Ros2McapWriter(path) as w:
        w.add_topic("/clock", CLOCK)
        for topic, cdr, t, _ in MESSAGES[:20]:
            if topic == "/clock":
                w.write(topic, cdr, t)
        raise RuntimeError("controller blew up")
    assert len(_read_all(path)) == sum(1 for m in MESSAGES[:20] if m[0] == "/clock")
    with Rosbag2Reader(path) as reader:
        assert reader.message_count == len(_read_all(path))


def test_flush_writes_chunk_to_disk(tmp_path):
    path = tmp_path / "flush.mcap"
    with Ros2McapWriter(path) as w:
        w.add_topic("/clock", CLOCK)
        w.write("/clock", MESSAGES[0][1], T0_NS)
        # The first message of a channel closes its chunk at once (the channel's definition goes out).
        after_first = path.stat().st_size
        w.write("/clock", MESSAGES[0][1], T0_NS + 1)
        before = path.stat().st_size
        assert before == after_first  # the second stays in the chunk in progress
        w.flush(fsync=True)
        assert path.stat().st_size > before


def test_existing_outputs_are_not_overwritten(tmp_path, mcap_file):
    target = tmp_path / "exists.mcap"
    target.write_bytes(b"precious")
    with pytest.raises(FileExistsError):
        Ros2McapWriter(target)
    assert target.read_bytes() == b"precious"
    (tmp_path / "bag").mkdir()
    (tmp_path / "bag" / "other.txt").write_text("x")
    with pytest.raises(FileExistsError):
        Ros2McapWriter.for_bag_directory(tmp_path / "bag")
    with pytest.raises(ValueError, match="compression"):
        Ros2McapWriter(tmp_path / "c.mcap", compression="brotli")
    with pytest.raises(ValueError, match="chunk_size"):
        Ros2McapWriter(tmp_path / "c.mcap", chunk_size=0)
    assert not (tmp_path / "c.mcap").exists()


def test_empty_recording(tmp_path):
    directory = tmp_path / "empty"
    with Ros2McapWriter.for_bag_directory(directory) as w:
        w.add_topic("/clock", CLOCK)
    meta = read_rosbag2_metadata(directory / "empty_0.mcap")
    assert meta["message_count"] == 0
    assert meta["topics_with_message_count"][0]["message_count"] == 0
    with Rosbag2Reader(directory) as reader:
        assert reader.message_count == 0
        assert [c.topic for c in reader.connections] == ["/clock"]


def test_offered_qos_is_written_as_the_middleware_applies_it():
    # A publisher's own profile: system defaults and zero durations are what rmw_fastrtps makes of them
    # (automatic liveliness, infinite deadline, lifespan and lease), as discovery then reports them.
    own = QoSProfile(
        depth=10_000, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
    )
    discovered = QoSProfile(
        history=HistoryPolicy.UNKNOWN,
        depth=0,
        reliability=ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.VOLATILE,
        liveliness=LivelinessPolicy.AUTOMATIC,
        deadline=Infinite,
        lifespan=Duration(seconds=2, nanoseconds=5),
        liveliness_lease_duration=Infinite,
    )
    first, second = yaml.safe_load(offered_qos_yaml([own, discovered]))
    infinite = dict(zip(("sec", "nsec"), INFINITE_DURATION, strict=True))
    assert first == {
        "history": "keep_last",
        "depth": 10_000,
        "reliability": "reliable",
        "durability": "transient_local",
        "deadline": infinite,
        "lifespan": infinite,
        "liveliness": "automatic",
        "liveliness_lease_duration": infinite,
        "avoid_ros_namespace_conventions": False,
    }
    assert (second["history"], second["depth"], second["reliability"]) == ("unknown", 0, "best_effort")
    assert second["lifespan"] == {"sec": 2, "nsec": 5} and second["deadline"] == infinite
    assert offered_qos_yaml([]) == ""


def _live_recording(path: Path, ticks: int, plain_chunk_indexes: bool = False) -> None:
    """A live recording's chunking (LIVE_CHUNK_SIZE, LIVE_CHUNK_MESSAGES) over ``ticks`` ticks of the
    JointState topics; ``plain_chunk_indexes``: mcap's own list of ChunkIndex objects instead."""
    from cnc_ros.wire import JointStateEncoder
    from contour_monitor.mcap_writer import LIVE_CHUNK_MESSAGES, LIVE_CHUNK_SIZE

    # cnc_ros.wire's bytes, not rclpy's: rclpy leaves the CDR padding uninitialised
    payload = JointStateEncoder(["x", "y"], 2, 2, 0).encode(5, 0, (0.1, 0.2), (0.3, 0.4), ())
    with Ros2McapWriter(path, chunk_size=LIVE_CHUNK_SIZE, chunk_messages=LIVE_CHUNK_MESSAGES) as writer:
        if plain_chunk_indexes:
            writer._writer._Writer__chunk_indices = []
        for topic in JS_TOPICS:
            writer.add_topic(topic, JS)
        for k in range(ticks):
            for topic in JS_TOPICS:
                writer.write(topic, payload, T0_NS + k * TS_NS)


def test_packed_chunk_indexes_write_the_summary_mcap_itself_writes(tmp_path):
    """The chunk indexes kept packed (a long recording's memory stays flat) give the same file, byte for
    byte, as mcap's own ChunkIndex objects, and a reader finds every message through them."""
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    packed, plain = tmp_path / "a" / "run.mcap", tmp_path / "b" / "run.mcap"  # the name is in the file
    _live_recording(packed, 2000)
    _live_recording(plain, 2000, plain_chunk_indexes=True)
    assert packed.read_bytes() == plain.read_bytes()
    with open(packed, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert len(summary.chunk_indexes) >= 2000 // 25  # a chunk holds at most 25 ticks of a topic
        indexed = [set(index.message_index_offsets) for index in summary.chunk_indexes]
        assert set().union(*indexed) == set(summary.channels) and len(indexed[-2]) == len(JS_TOPICS)
        assert sum(1 for _ in reader.iter_messages()) == 2000 * len(JS_TOPICS)


def test_a_live_recordings_memory_grows_a_third_as_fast_with_packed_chunk_indexes(tmp_path):
    """What a recording holds in memory until it closes grows with its chunks: measured as the growth of
    the peak (tracemalloc) from 2 000 to 6 000 ticks, per chunk, with mcap's objects and packed."""
    import tracemalloc

    def peak_bytes(ticks: int, plain: bool) -> int:
        tracemalloc.start()
        try:
            _live_recording(tmp_path / f"{ticks}{plain}.mcap", ticks, plain_chunk_indexes=plain)
            return tracemalloc.get_traced_memory()[1]  # the peak: just before the file closed
        finally:
            tracemalloc.stop()

    chunks = 4000 // 25
    grown = {plain: peak_bytes(6000, plain) - peak_bytes(2000, plain) for plain in (True, False)}
    per_chunk = {plain: grown[plain] / chunks for plain in grown}
    assert per_chunk[True] > 300  # mcap's ChunkIndex objects, with a dict each (4 channels here)
    assert per_chunk[False] < per_chunk[True] / 3, per_chunk
