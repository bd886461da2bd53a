"""A recording cut short is read as far as it goes, and says so (issue #9, point 5).

- A writer whose process is SIGKILLed (it kills itself here, after a known number of ticks of the
  two-axis graph's messages) leaves a file without footer that :func:`read_bag` reads: every tick but
  those of the chunk in progress, at most ``LIVE_CHUNK_SIZE`` bytes, i.e. at most 19 of the graph's
  ticks, well inside the 100 ms the issue allows.
- A file cut at any byte (random offsets, several seeds) gives a prefix of the messages written, with a
  one-line ``problem`` that starts with "cut short", never an exception; a whole file is ``complete``
  and its summary's counts are the messages read.
- What is not a recording (missing, empty, not an MCAP) is one :class:`BagError` line.
"""

from __future__ import annotations

import random
import signal
import subprocess
import sys
import textwrap

import pytest

from contour_monitor.bag_reader import BagError, read_bag
from contour_monitor.mcap_writer import LIVE_CHUNK_SIZE

# One tick of the graph's per-tick messages, the payload sizes the recorder writes (bytes of CDR).
TICK_PAYLOADS = {
    "/drive/feedback": 88,
    "/clock": 12,
    "/drive/true_state": 108,
    "/axis_x/command": 52,
    "/axis_y/command": 52,
    "/axis_x/estimate": 76,
    "/axis_y/estimate": 76,
    "/monitor/contour_error": 44,
    "/monitor/tracking_error": 68,
}
RECORD_HEADER_BYTES = 31  # MCAP message record: opcode, length, channel, sequence, two times

_WRITER = textwrap.dedent(
    """
    import os, signal, sys
    from contour_monitor.mcap_writer import LIVE_CHUNK_SIZE, Ros2McapWriter
    payloads = {payloads!r}
    w = Ros2McapWriter(sys.argv[1], chunk_size=LIVE_CHUNK_SIZE)
    for topic in payloads:
        w.add_topic(topic, "rosgraph_msgs/msg/Clock" if topic == "/clock" else "std_msgs/msg/String")
    for k in range(int(sys.argv[2])):
        for topic, size in payloads.items():
            w.write(topic, b"\\x00\\x01\\x00\\x00" + bytes(size - 4), k * 1_000_000)
    os.kill(os.getpid(), signal.SIGKILL)
    """
)


def _killed_writer(path, ticks: int) -> int:
    code = _WRITER.format(payloads=TICK_PAYLOADS)
    done = subprocess.run([sys.executable, "-c", code, str(path), str(ticks)], check=False)
    return done.returncode


def test_the_chunk_size_holds_at_most_19_ticks_of_the_graph():
    per_tick = sum(size + RECORD_HEADER_BYTES for size in TICK_PAYLOADS.values())
    assert per_tick == 855
    assert LIVE_CHUNK_SIZE / per_tick < 20  # 19.2 ticks: 19 ms of run at 1 kHz, well under 100 ms


@pytest.mark.parametrize("ticks", [1, 57, 400, 1234])
def test_a_writer_killed_mid_run_loses_at_most_its_chunk_in_progress(tmp_path, ticks):
    path = tmp_path / "killed.mcap"
    assert _killed_writer(path, ticks) == -signal.SIGKILL
    bag = read_bag(path)
    assert not bag.complete and bag.problem.startswith("cut short")
    counts = bag.message_counts()
    per_tick = sum(size + RECORD_HEADER_BYTES for size in TICK_PAYLOADS.values())
    lost_bytes = sum((ticks - counts.get(t, 0)) * (s + RECORD_HEADER_BYTES) for t, s in TICK_PAYLOADS.items())
    assert 0 <= lost_bytes <= LIVE_CHUNK_SIZE + per_tick
    kept = [m.log_time // 1_000_000 for c, m in bag.messages if c.topic == "/drive/feedback"]
    assert kept == list(range(len(kept)))  # every tick from 0, in order, no hole
    assert ticks - len(kept) <= 20


@pytest.fixture(scope="module")
def whole_file(tmp_path_factory):
    from contour_monitor.mcap_writer import Ros2McapWriter

    path = tmp_path_factory.mktemp("whole") / "whole.mcap"
    with Ros2McapWriter(path, chunk_size=LIVE_CHUNK_SIZE) as w:
        for topic in TICK_PAYLOADS:
            w.add_topic(topic, "std_msgs/msg/String")
        for k in range(600):
            for topic, size in TICK_PAYLOADS.items():
                w.write(topic, b"\x00\x01\x00\x00" + bytes([k % 256]) * (size - 4), k * 1_000_000)
    return path


def test_a_whole_file_is_complete_and_its_summary_counts_what_is_read(whole_file):
    bag = read_bag(whole_file)
    assert bag.complete and bag.problem is None
    assert bag.summary_counts == bag.message_counts() == dict.fromkeys(TICK_PAYLOADS, 600)
    assert bag.last_metadata("rosbag2") is not None


@pytest.mark.parametrize("seed", range(5))
def test_a_file_cut_anywhere_reads_as_a_prefix(tmp_path, whole_file, seed):
    data = whole_file.read_bytes()
    whole = [(c.topic, m.log_time, m.data) for c, m in read_bag(whole_file).messages]
    for cut in random.Random(seed).sample(range(300, len(data)), 20):  # past the header
        path = tmp_path / f"cut{cut}.mcap"
        path.write_bytes(data[:cut])
        bag = read_bag(path)
        got = [(c.topic, m.log_time, m.data) for c, m in bag.messages]
        assert got == whole[: len(got)], cut
        if not bag.complete:
            assert bag.problem.startswith("cut short"), bag.problem


def test_what_is_not_a_recording_is_one_line(tmp_path):
    (tmp_path / "empty.mcap").write_bytes(b"")
    (tmp_path / "text.mcap").write_text("hello, not an MCAP\n")
    (tmp_path / "bag").mkdir()
    for path, words in (
        (tmp_path / "missing.mcap", "does not exist"),
        (tmp_path / "empty.mcap", "empty"),
        (tmp_path / "text.mcap", "not an MCAP"),
        (tmp_path / "bag", "0 .mcap files"),
    ):
        with pytest.raises(BagError, match=words) as info:
            read_bag(path)
        assert "\n" not in str(info.value)


def _one_chunk_file(path) -> None:
    """A whole file, uncompressed, whose one chunk holds a JointState schema, its channel and a message."""
    from mcap.writer import CompressionType, Writer

    with open(path, "wb") as stream:
        w = Writer(stream, compression=CompressionType.NONE)
        w.start(profile="ros2", library="test")
        sid = w.register_schema("sensor_msgs/msg/JointState", "ros2msg", b"string[] name\n")
        cid = w.register_channel("/drive/feedback", "cdr", sid)
        w.add_message(cid, log_time=1, data=b"\x00\x01\x00\x00", publish_time=1, sequence=0)
        w.finish()


def test_an_exception_of_on_message_is_the_caller_s_not_a_damaged_file(tmp_path):
    path = tmp_path / "whole.mcap"
    _one_chunk_file(path)

    def refuse(bag, channel, log_time, sequence, data):
        raise KeyError("the caller's own")

    with pytest.raises(KeyError, match="the caller's own"):
        read_bag(path, refuse)


def test_a_damaged_schema_record_inside_a_chunk_is_named(tmp_path):
    path = tmp_path / "whole.mcap"
    _one_chunk_file(path)
    data = path.read_bytes()
    name = b"sensor_msgs/msg/JointState"
    at = data.index(len(name).to_bytes(4, "little") + name)  # the first: the schema inside the chunk
    path.write_bytes(data[:at] + b"\xff\xff\x00\x00" + data[at + 4 :])  # its name runs past its record
    bag = read_bag(path)
    assert not bag.complete and not bag.messages
    assert "a schema record of a chunk is damaged" in bag.problem, bag.problem
