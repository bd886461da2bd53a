"""`cnc replay` (issue #10, point 4): a recording republished at its recorded times with its QoS.

Bags the refusals and the timing need are written here with the project's MCAP writer; the acceptance
test records the circle once with the graph (`cnc run`'s runner), replays its inputs of the monitor
with ``--clock`` into a freshly started monitor node (the shipped parameter file, ``use_sim_time``),
and compares the monitor's final statistics with those the recording holds. Replays are real
`cnc replay` processes, on ROS domains 116-118 of their own; each test stops what it started.
"""

from __future__ import annotations

import signal
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from mcap.reader import make_reader
from mcap.writer import Writer
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

from cnc_bringup import cli
from cnc_bringup.graph import GraphRunner
from cnc_bringup.replay import read_bag
from cnc_core.config import load_config
from cnc_ros.harness import NodeGraph, NodeProcess, domain_processes, find_executable
from cnc_ros.player import qos_from_recorded
from contour_monitor.mcap_writer import Ros2McapWriter, offered_qos_yaml, qos_profiles_yaml

from repository import REPO

REPLAY_DOMAIN, TIMING_DOMAIN, RECORD_DOMAIN = 116, 117, 118
MONITOR_INPUTS = ("/cnc/program_info", "/cnc/reference", "/drive/feedback", "/drive/true_state")
#: A transient-local topic with every duration set, and a best-effort one: two profiles unlike the default.
QOS_A = qos_profiles_yaml(depth=7, durability="transient_local", deadline=(2, 0), lifespan=(5, 250))
QOS_B = qos_profiles_yaml(depth=3, reliability="best_effort")


def _probe_bag(path: Path, n: int = 21, period_ns: int = 50_000_000) -> Path:
    """``/probe_a`` (QOS_A) and ``/probe_b`` (QOS_B), message i at log time ``i * period_ns``."""
    with Ros2McapWriter(path) as w:
        w.add_topic("/probe_a", "std_msgs/msg/String", QOS_A)
        w.add_topic("/probe_b", "std_msgs/msg/String", QOS_B)
        for i in range(n):
            for name in ("/probe_a", "/probe_b"):
                w.write(name, serialize_message(String(data=f"{name} {i}")), i * period_ns)
    return path


def _refusal(capsys, *argv: str) -> str:
    code = cli.main(["replay", *argv])
    err = capsys.readouterr().err
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("cnc replay: ") and "Traceback" not in err, err
    return lines[0]


def _other_tool_mcap(path: Path, profile: str, schema: tuple, encoding: str, data: bytes) -> None:
    """One channel ``/other`` of ``schema`` (name, encoding, data), one message, by the plain MCAP writer."""
    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile=profile, library="another tool")
        channel = w.register_channel("/other", encoding, w.register_schema(*schema))
        w.add_message(channel, log_time=0, data=data, publish_time=0)
        w.finish()


# -- refusals, before any node -------------------------------------------------------------------------
def test_a_missing_foreign_or_truncated_bag_gets_one_line_and_exit_2(tmp_path, capsys):
    good = _probe_bag(tmp_path / "good.mcap")
    assert "does not exist" in _refusal(capsys, str(tmp_path / "absent.mcap"))
    (tmp_path / "empty_dir").mkdir()
    assert "0 .mcap files" in _refusal(capsys, str(tmp_path / "empty_dir"))
    (tmp_path / "notes.mcap").write_text("not a recording\n")
    assert "not an MCAP file" in _refusal(capsys, str(tmp_path / "notes.mcap"))
    data = good.read_bytes()
    for cut in (len(data) // 3, len(data) - 10):
        (tmp_path / "cut.mcap").write_bytes(data[:cut])
        assert "truncated" in _refusal(capsys, str(tmp_path / "cut.mcap"))
    # Written by another tool: JSON messages, no ROS 2 profile; ROS 2 CDR of a type not installed here.
    _other_tool_mcap(tmp_path / "json.mcap", "", ("Point", "jsonschema", b"{}"), "json", b'{"x": 1}')
    assert "not ROS 2 CDR" in _refusal(capsys, str(tmp_path / "json.mcap"))
    cdr = serialize_message(String(data="x"))
    _other_tool_mcap(
        tmp_path / "alien.mcap", "ros2", ("xyz_msgs/msg/String", "ros2msg", b"string data"), "cdr", cdr
    )
    assert "'xyz_msgs/msg/String' is not installed" in _refusal(capsys, str(tmp_path / "alien.mcap"))


def test_a_bag_directory_reads_as_its_mcap_file(tmp_path, capsys):
    with Ros2McapWriter.for_bag_directory(tmp_path / "bag") as w:
        w.add_topic("/probe_a", "std_msgs/msg/String", QOS_A)
        for i in range(3):
            w.write("/probe_a", serialize_message(String(data=str(i))), (3 - i) * 1000)
    bag = read_bag(tmp_path / "bag")
    messages = list(bag.messages(bag.topics))
    assert [(t, n) for t, n, _ in messages] == [
        (1000, "/probe_a"),
        (2000, "/probe_a"),
        (3000, "/probe_a"),
    ]
    assert [deserialize_message(d, String).data for *_, d in messages] == ["2", "1", "0"]
    assert bag.topics["/probe_a"].qos_profiles == yaml.safe_load(QOS_A)
    _probe_bag(tmp_path / "bag" / "second.mcap")
    assert "2 .mcap files" in _refusal(capsys, str(tmp_path / "bag"))


@pytest.mark.parametrize("chunk_messages", [None, 7, 100])
def test_messages_come_in_log_time_order_ties_in_file_order_read_again_from_the_file(
    tmp_path, chunk_messages
):
    """Log times mostly rising with noise, some far out of place and many ties, on two topics (as a
    recording holds references sent ahead of the clock and monitor topics written after their ticks),
    in one chunk or many that overlap in time: the order is Python's stable sort of (log time, file
    position), for all topics and one."""
    rng = np.random.default_rng(7)
    times = (np.arange(3000) // 3 + rng.integers(-20, 20, size=3000)) * 1_000_000
    times[::97] = rng.integers(0, 1000, size=len(times[::97])) * 1_000_000  # far out of place
    times[1000:1060] = 333_000_000  # one time for many messages in a row: ties across chunks
    times = np.clip(times, 0, None)
    names = [("/probe_a", "/probe_b")[i % 3 == 0] for i in range(len(times))]
    with Ros2McapWriter(tmp_path / "shuffled.mcap", chunk_messages=chunk_messages) as w:
        w.add_topic("/probe_a", "std_msgs/msg/String", QOS_A)
        w.add_topic("/probe_b", "std_msgs/msg/String", QOS_B)
        for i, (t, name) in enumerate(zip(times.tolist(), names, strict=True)):
            w.write(name, serialize_message(String(data=str(i))), t)
    bag = read_bag(tmp_path / "shuffled.mcap")
    assert {t: bag.topics[t].count for t in bag.topics} == {"/probe_a": 2000, "/probe_b": 1000}
    for topics in (("/probe_a", "/probe_b"), ("/probe_b",)):
        expected = sorted(
            (t, i) for i, (t, n) in enumerate(zip(times.tolist(), names, strict=True)) if n in topics
        )
        got = list(bag.messages(topics))
        assert [(t, int(deserialize_message(d, String).data)) for t, _, d in got] == expected
        assert all(names[int(deserialize_message(d, String).data)] == n for _, n, d in got)


def test_reading_a_bag_keeps_no_message(tmp_path):
    """What read_bag holds of 100 000 messages of 200 bytes (20 MB): the chunk being read; the messages
    are read again as they are played."""
    import tracemalloc

    payload = serialize_message(String(data="x" * 190))
    with Ros2McapWriter(tmp_path / "big.mcap") as w:
        w.add_topic("/probe_a", "std_msgs/msg/String", QOS_A)
        for i in range(100_000):
            w.write("/probe_a", payload, i * 1_000_000)
    tracemalloc.start()
    bag = read_bag(tmp_path / "big.mcap")
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert bag.topics["/probe_a"].count == 100_000
    assert peak < 4_000_000, peak  # the writer's chunks are well under 2 MB


def test_an_unknown_topic_or_a_bad_rate_gets_one_line_and_exit_2(tmp_path, capsys):
    bag = str(_probe_bag(tmp_path / "probe.mcap"))
    line = _refusal(capsys, bag, "--topics", "/probe_a", "/nowhere")
    assert "/nowhere" in line and "/probe_a" in line.split("holds")[1]
    assert "--rate" in _refusal(capsys, bag, "--rate", "0")
    assert "--delay" in _refusal(capsys, bag, "--delay", "-1")


# -- the QoS a replay offers ----------------------------------------------------------------------------
def test_the_offered_profile_is_the_recorded_one_with_its_depth():
    qos, why = qos_from_recorded(yaml.safe_load(QOS_A))
    assert why is None
    assert (qos.history, qos.depth) == (HistoryPolicy.KEEP_LAST, 7)
    assert offered_qos_yaml([qos]) == QOS_A  # every policy and duration as recorded
    # Discovered profiles (no history in DDS discovery) get rosbag2's depth; mixed ones its default.
    discovered = yaml.safe_load(qos_profiles_yaml(history="unknown", depth=0, durability="transient_local"))
    qos, why = qos_from_recorded(discovered)
    assert (qos.depth, qos.durability, why) == (10, DurabilityPolicy.TRANSIENT_LOCAL, None)
    mixed = yaml.safe_load(QOS_A) + yaml.safe_load(QOS_B)
    qos, why = qos_from_recorded(mixed)
    assert qos == QoSProfile(depth=10) and "different" in why


# -- timing, filtering, loop, clock, Ctrl-C: real replays ------------------------------------------------
def _replay(domain: int, tmp_path: Path, *args: str) -> NodeProcess:
    cnc = find_executable("cnc", "cnc_bringup")
    return NodeProcess(
        [cnc, "replay", *args], domain, log_path=tmp_path / f"replay-{time.monotonic_ns()}.log"
    )


def _arrivals(graph: NodeGraph, name: str, msg_type=String, qos: QoSProfile | None = None) -> list:
    """``(perf_counter s, message)`` of every message of ``name`` the driver receives."""
    got: list = []
    qos = qos or QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    graph.node.create_subscription(msg_type, name, lambda m: got.append((time.perf_counter(), m)), qos)
    return got


@pytest.mark.slow
@pytest.mark.parametrize("rate", [0.5, 2.0])
def test_rate_scales_the_recorded_intervals(tmp_path, rate):
    bag = _probe_bag(tmp_path / "probe.mcap")  # 21 messages, 50 ms apart: 1 s recorded
    graph = NodeGraph(TIMING_DOMAIN, tmp_path)
    try:
        got = _arrivals(graph, "/probe_a")
        args = [str(bag), "--topics", "/probe_a", "--rate", str(rate), "--wait-for-subscribers"]
        replay = _replay(TIMING_DOMAIN, tmp_path, *args)
        assert graph.spin_until(lambda: len(got) == 21 or replay.poll() is not None, 60.0)
        assert graph.spin_until(lambda: len(got) == 21, 10.0), replay.tail()
        # The replay leaves before the driver does: a reader's participant deleted while the replay's
        # own was being deleted once kept the replay in FastDDS's deletion livelock for minutes.
        assert graph.spin_until(lambda: replay.poll() is not None, 30.0), replay.tail()
        assert replay.returncode == 0, replay.output()
    finally:
        graph.close()
    assert [m.data for _, m in got] == [f"/probe_a {i}" for i in range(21)]
    gaps = sorted(b[0] - a[0] for a, b in zip(got, got[1:], strict=False))
    expected_gap = 0.050 / rate
    span = got[-1][0] - got[0][0]
    # Arrival times carry the machine's scheduling noise: the span within 10 %, the median gap within 5 ms.
    assert abs(span - 1.0 / rate) < 0.1 / rate, f"span {span:.3f} s, expected {1.0 / rate:.3f} s"
    assert abs(gaps[len(gaps) // 2] - expected_gap) < 0.005, f"gaps {gaps}"


@pytest.mark.slow
def test_topics_loop_clock_and_qos_of_a_replay_and_ctrl_c(tmp_path):
    bag = _probe_bag(tmp_path / "probe.mcap", n=10, period_ns=20_000_000)
    graph = NodeGraph(REPLAY_DOMAIN, tmp_path)
    try:
        probe = _arrivals(
            graph, "/probe_a", qos=QoSProfile(depth=100, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        )
        other = _arrivals(
            graph, "/probe_b", qos=QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)
        )
        clock = _arrivals(graph, "/clock", Clock)
        replay = _replay(REPLAY_DOMAIN, tmp_path, str(bag), "--topics", "/probe_a", "--loop", "--clock")
        # The clock is volatile: what it sent before the driver matched is lost; 35 hold two whole passes.
        enough = lambda: (len(probe) >= 25 and len(clock) >= 35) or replay.poll() is not None  # noqa: E731
        assert graph.spin_until(enough, 60.0) and replay.poll() is None, replay.tail()
        publishers = graph.node.get_publishers_info_by_topic("/probe_a")
        assert graph.node.get_publishers_info_by_topic("/probe_b") == []
        replay.send_signal(signal.SIGINT)
        code = replay.wait(timeout=20.0)
    finally:
        graph.close()
    out = replay.output()
    assert code == 130 and "interrupted" in out and "Traceback" not in out, out
    assert "pass 2: 10 messages" in out, out
    assert other == []
    texts = [m.data for _, m in probe]
    # Two passes at least, each the recording in order (the first maybe partly missed before matching).
    first = texts.index("/probe_a 0")
    assert texts[first : first + 20] == [f"/probe_a {i}" for i in range(10)] * 2, texts
    stamps = [m.clock.sec * 1_000_000_000 + m.clock.nanosec for _, m in clock]
    first = stamps.index(0)
    assert stamps[first : first + 20] == [i * 20_000_000 for i in range(10)] * 2
    # What the graph reports of the replay's publisher: the recorded profile (history and depth aside,
    # which DDS discovery does not carry; the unit test above holds them).
    assert len(publishers) == 1
    assert _matching_policies(offered_qos_yaml([publishers[0].qos_profile])) == _matching_policies(QOS_A)


# -- acceptance: the monitor fed by a replay gives the recording's metrics -----------------------------
@pytest.fixture(scope="module")
def circle_recording(tmp_path_factory) -> tuple[Path, dict]:
    """The paper's circle through the graph, recorded once (as `cnc run --record`), and the metrics
    `cnc run` reports for it (computed from the recording by the engine's code)."""
    path = tmp_path_factory.mktemp("replay") / "circle.mcap"
    runner = GraphRunner(
        load_config(), "circle", "zpetc+ppc+dc+ffric", record=path, progress=False, domain_id=RECORD_DOMAIN
    )
    try:
        summary = runner.run().summary
    finally:
        runner.stop_all()
    return path, summary


def _as_statistics(summary: dict) -> dict[str, dict[str, float]]:
    """`cnc run`'s metrics under the monitor's status names and keys (µm)."""
    table2 = summary["table2_error_um"]
    stats = {
        "contour_error": summary["contour_error_um"],
        "contour_error_true": summary["contour_error_true_um"],
        "table2_contour_error": table2["contour_error_um"],
    }
    for axis in ("x", "y"):
        stats[f"tracking_error_{axis}"] = summary["tracking_error_um"][axis]
        stats[f"table2_tracking_error_{axis}"] = table2["tracking_error_um"][axis]
    out = {name: {"max_um": v["max"], "rms_um": v["rms"]} for name, v in stats.items()}
    out["monitor"] = {
        f"rest_{true}{when}_{axis}_um": summary[f"rest_error{true and '_true'}_um"][when][axis]
        for true in ("", "true_")
        for when in ("before", "after")
        for axis in ("x", "y")
    }
    return out


def _final_statistics(arrays: list[DiagnosticArray]) -> dict[str, dict[str, str]]:
    finals = [a for a in arrays if any(s.name == "monitor" and ("final", "true") in _kv(s) for s in a.status)]
    assert finals, "no final /monitor/statistics"
    return {s.name: dict(_kv(s)) for s in finals[-1].status}


def _kv(status) -> list[tuple[str, str]]:
    return [(v.key, v.value) for v in status.values]


@pytest.mark.slow
def test_the_monitor_fed_by_a_clocked_replay_gives_the_recorded_metrics(circle_recording, tmp_path):
    circle_recording, summary = circle_recording
    with open(circle_recording, "rb") as f:
        reader = make_reader(f)
        recorded = [
            deserialize_message(m.data, DiagnosticArray)
            for _, c, m in reader.iter_messages(topics=["/monitor/statistics"])
        ]
        recorded_qos = {
            c.topic: yaml.safe_load(c.metadata["offered_qos_profiles"])
            for c in reader.get_summary().channels.values()
        }
        last_log_ns = max(m.log_time for _, _, m in reader.iter_messages(topics=list(MONITOR_INPUTS)))
    graph = NodeGraph(REPLAY_DOMAIN, tmp_path)
    try:
        # A node on use_sim_time beside the monitor: its clock must follow the replay's /clock.
        sim_node = rclpy.create_node(
            "sim_time_reader",
            context=graph.context,
            parameter_overrides=[Parameter("use_sim_time", value=True)],
        )
        graph.executor.add_node(sim_node)
        statistics = _arrivals(graph, "/monitor/statistics", DiagnosticArray, QoSProfile(depth=1000))
        clock = _arrivals(graph, "/clock", Clock, QoSProfile(depth=20_000))
        monitor = graph.start(
            "monitor",
            "--params-file",
            str(REPO / "src/cnc_bringup/config/nodes.yaml"),
            "-p",
            "use_sim_time:=true",
        )
        args = [str(circle_recording), "--clock", "--wait-for-subscribers", "--topics", *MONITOR_INPUTS]
        replay = _replay(REPLAY_DOMAIN, tmp_path, *args)  # rate 1: as the machine ran
        done = lambda: replay.poll() is not None  # noqa: E731
        replaying = lambda: done() or all(_replay_publishers(graph, t) for t in MONITOR_INPUTS)  # noqa: E731
        assert graph.spin_until(replaying, 120.0) and not done(), replay.tail()
        offered = {t: [i.qos_profile for i in _replay_publishers(graph, t)] for t in MONITOR_INPUTS}
        assert graph.spin_until(done, 180.0), replay.tail()
        assert replay.returncode == 0, replay.output()
        final = lambda: any("final" in str(a.status) for _, a in statistics)  # noqa: E731
        graph.spin_until(final, 30.0)
        assert monitor.poll() is None, monitor.tail()
        assert graph.spin_until(lambda: sim_node.get_clock().now().nanoseconds == last_log_ns, 10.0)
        sim_node.destroy_node()
    finally:
        graph.close()
    # Every metric `cnc run` printed for the recording, bit for bit (the monitor prints repr()).
    replayed = _final_statistics([a for _, a in statistics])
    expected = _as_statistics(summary)
    got = {name: {key: float(replayed[name][key]) for key in keys} for name, keys in expected.items()}
    assert got == expected
    # The live monitor's statistics in the recording are not the reference: it can miss its program info
    # until after the first ticks under load (seen once: its windows then count 1057 of 1422 ticks).
    assert _final_statistics(recorded)["contour_error"].keys() == replayed["contour_error"].keys()
    # /clock from the recorded stamps, ending on the last message's.
    stamps = [m.clock.sec * 1_000_000_000 + m.clock.nanosec for _, m in clock]
    assert stamps == sorted(stamps) and stamps[-1] == last_log_ns
    for name, profiles in offered.items():
        assert _matching_policies(offered_qos_yaml(profiles)) == _matching_policies(recorded_qos[name]), name


def _replay_publishers(graph: NodeGraph, name: str) -> list:
    return [i for i in graph.node.get_publishers_info_by_topic(name) if i.node_name == "cnc_replay"]


def _matching_policies(profiles: str | list) -> list[dict]:
    """The profiles without history and depth, which DDS discovery does not carry."""
    loaded = yaml.safe_load(profiles) if isinstance(profiles, str) else profiles
    return [{k: v for k, v in p.items() if k not in ("history", "depth")} for p in loaded]


def test_no_replay_process_is_left(tmp_path):
    for domain in (REPLAY_DOMAIN, TIMING_DOMAIN, RECORD_DOMAIN):
        assert domain_processes(domain) == []
