"""The whole node graph over DDS, against the in-process engine, recorded to MCAP.

Each test runs on its own ROS_DOMAIN_ID (80-99) with localhost discovery. Processes are found by that
domain id in their environment, so a test can check that nothing it started is left running.
"""

import json
import os
import signal
import tempfile
import time
from pathlib import Path
from unittest import mock

import numpy as np
import pytest
from mcap.reader import make_reader

from cnc_bringup.engine import Engine
from cnc_bringup.graph import GraphRunner
from cnc_core.config import load_config
from cnc_ros.harness import domain_processes

from node_harness import cnc_run, wait_gone

pytestmark = pytest.mark.slow

PER_TICK_TOPICS = (
    "/drive/feedback",
    "/drive/true_state",
    "/axis_x/command",
    "/axis_x/estimate",
    "/axis_y/command",
    "/axis_y/estimate",
    "/monitor/contour_error",
)


@pytest.fixture(scope="module")
def circle_runs(tmp_path_factory):
    """Two recorded runs of the circle with the same seed, and the engine's run of the same."""
    config = load_config()
    out = tmp_path_factory.mktemp("graph")
    runs = []
    for i, domain in enumerate((80, 81)):
        # The runner's temporary directory (node logs, parameter file) goes away after a good run.
        scratch = out / f"scratch{i}"
        scratch.mkdir()
        runner = GraphRunner(
            config,
            "circle",
            "zpetc+ppc+dc+ffric",
            seed=3,
            record=out / f"run{i}.mcap",
            progress=False,
            domain_id=domain,
        )
        with mock.patch.object(tempfile, "tempdir", str(scratch)):
            try:
                runs.append(runner.run())
            finally:
                runner.stop_all()
        # Every node ended on the runner's SIGINT: none had to be terminated or killed (issue #9.7).
        assert runs[-1].summary["forced_shutdown"] == {}
        assert runs[-1].summary["teardown_cut"] == []  # none needed its teardown deadline either
        assert wait_gone(domain) == []
        left = list(scratch.iterdir())
        stops = runs[-1].summary["node_stop_s"]
        if max(stops.values()) > GraphRunner.SLOW_STOP_S:
            # Unless a node was slow to stop after its SIGINT: then the logs are kept, and said to be.
            assert len(left) == 1 and any(left[0].glob("*.log")), (stops, left)
        else:
            assert left == [], f"the runner left its temporary directory behind (node stops {stops})"
    engine = Engine(config, "circle", "zpetc+ppc+dc+ffric", seed=3).run()
    return runs, engine


def _messages(path: Path) -> dict[str, list[tuple[int, bytes]]]:
    out: dict[str, list[tuple[int, bytes]]] = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        for _, channel, message in reader.iter_messages(log_time_order=True):
            out.setdefault(channel.topic, []).append((message.log_time, message.data))
    return out


def test_graph_reports_the_engine_metrics(circle_runs):
    runs, engine = circle_runs
    graph = runs[0].summary
    expected = engine.summary()
    for key in ("ticks", "duration_s", "delay_steps"):
        assert graph[key] == expected[key]
    for key in ("contour_error_um", "contour_error_true_um"):
        for stat in ("max", "rms"):
            assert graph[key][stat] == pytest.approx(expected[key][stat], abs=0.01)
    for axis in ("x", "y"):
        for stat in ("max", "rms"):
            got, want = graph["tracking_error_um"][axis][stat], expected["tracking_error_um"][axis][stat]
            assert got == pytest.approx(want, abs=0.01)
    assert graph["dropped_ticks"] == 0
    assert (
        graph["rtf"] > 0 and graph["wall_s"] > 0 and graph["sim_s"] == pytest.approx(expected["ticks"] * 1e-3)
    )


def test_graph_feedback_equals_the_engine_bit_for_bit(circle_runs):
    from contour_monitor.analysis import read_recording

    runs, engine = circle_runs
    rec = read_recording(runs[0].recording)
    np.testing.assert_array_equal(rec.feedback_position_mm, engine.record.feedback_position_mm)
    np.testing.assert_array_equal(rec.feedback_velocity_rad_s, engine.record.feedback_velocity_rad_s)
    np.testing.assert_array_equal(rec.command_v, engine.record.command_v)


def test_every_tick_recorded_exactly_once(circle_runs):
    runs, engine = circle_runs
    messages = _messages(runs[0].recording)
    expected_stamps = [k * 1_000_000 for k in range(engine.ticks)]
    for topic in PER_TICK_TOPICS:
        stamps = [t for t, _ in messages[topic]]
        assert stamps == expected_stamps, topic
    clock = [t for t, _ in messages["/clock"]]
    assert clock == [k * 1_000_000 for k in range(engine.ticks + 1)]  # plus the final clock = ticks·Ts


def test_same_seed_same_payloads(circle_runs):
    runs, _ = circle_runs
    a, b = _messages(runs[0].recording), _messages(runs[1].recording)
    for topic in (*PER_TICK_TOPICS, "/clock", "/cnc/reference", "/monitor/tracking_error"):
        assert a[topic] == b[topic], topic


def test_recording_is_readable_by_rosbags(circle_runs):
    from rosbags.highlevel import AnyReader

    runs, engine = circle_runs
    path = runs[0].recording
    with AnyReader([path]) as reader:
        connections = [c for c in reader.connections if c.topic == "/drive/feedback"]
        positions = [
            reader.deserialize(raw, c.msgtype).position for c, _, raw in reader.messages(connections)
        ]
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert len(positions) == engine.ticks
    np.testing.assert_array_equal(np.array(positions) * 1e3, engine.record.feedback_position_mm)
    assert counts["/axis_x/command"] == engine.ticks


def test_recording_is_readable_by_mcap_ros2(circle_runs):
    from mcap_ros2.decoder import DecoderFactory

    runs, engine = circle_runs
    with open(runs[0].recording, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        commands = [m.effort[0] for _, _, _, m in reader.iter_decoded_messages(topics=["/axis_y/command"])]
        summary = reader.get_summary()
        metadata = [r for r in reader.iter_metadata()]
    np.testing.assert_array_equal(commands, engine.record.command_v[:, 1])
    assert summary.statistics.channel_message_counts
    assert any(m.name == "rosbag2" for m in metadata)


def cnc_run_to_the_end(domain_id: int, *args: str, timeout_s: float = 300.0) -> tuple[int, str, str]:
    """`cnc run ARGS` on ``domain_id``: (exit code, stdout, stderr); its process group is killed if it
    outlives ``timeout_s``."""
    proc = cnc_run(domain_id, *args)
    try:
        out, err = proc.communicate(timeout=timeout_s)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    return proc.returncode, out, err


def test_cnc_run_json_and_no_process_left(tmp_path):
    domain = 82
    started = time.monotonic()
    code, out, err = cnc_run_to_the_end(
        domain, "--path", "diamond", "--strategy", "ppc+dc", "--json", "--record", str(tmp_path / "d.mcap")
    )
    elapsed_s = time.monotonic() - started
    assert code == 0, err
    summary = json.loads(out)
    assert {"wall_s", "sim_s", "rtf", "dropped_ticks", "contour_error_um", "tracking_error_um"} <= set(
        summary
    )
    # Start-up (launch to the first tick), the ticks and shut-down (last tick to every node gone) fit in
    # what this test measured of the whole command, by at most the 0.2 s the progress lags each.
    assert summary["startup_s"] > 0 and summary["shutdown_s"] > 0
    assert summary["startup_s"] + summary["wall_s"] + summary["shutdown_s"] < elapsed_s + 0.4
    assert summary["forced_shutdown"] == {}, err
    assert summary["teardown_cut"] == [], err
    # Every node stopped, one at a time, the plant first and the recorder last, within the shutdown.
    stops = summary["node_stop_s"]
    assert list(stops)[0] == "plant" and list(stops)[-1] == "recorder" and len(stops) == 6
    assert 0 < sum(stops.values()) < summary["shutdown_s"] + 0.2
    assert "tick_period" not in summary  # a lockstep run has no wall-clock periods
    assert (tmp_path / "d.mcap").is_file()
    assert wait_gone(domain) == []


def test_ctrl_c_stops_every_process(tmp_path):
    domain = 83
    scratch = tmp_path / "scratch"
    scratch.mkdir()
    proc = cnc_run(domain, "--path", "circle", "--strategy", "ppc", tmpdir=scratch)
    try:
        deadline = time.monotonic() + 60
        while len(domain_processes(domain)) < 7 and time.monotonic() < deadline:  # runner + 6 nodes
            time.sleep(0.2)
        # Every node runs (the plant, started last, waits for its peers or ticks): interrupt now.
        assert len(domain_processes(domain)) >= 7, "the graph did not start"
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, err
    assert "interrupted" in err
    assert wait_gone(domain) == []
    assert list(scratch.iterdir()) == [], "an interrupted run left its temporary directory"


def test_wall_clock_mode_reports_its_deadline_misses():
    runner = GraphRunner(load_config(), "circle", "ppc+dc", clock_mode="wall", progress=False, domain_id=84)
    try:
        summary = runner.run().summary
    finally:
        runner.stop_all()
    period = summary["tick_period"]
    for key in ("p50_ms", "p99_ms", "p99.9_ms", "max_ms", "deadline_misses"):
        assert isinstance(period[key], int | float) and not isinstance(period[key], bool), key
    # Percentiles of one set of periods are ordered whatever the machine's speed.
    assert 0 < period["p50_ms"] <= period["p99_ms"] <= period["p99.9_ms"] <= period["max_ms"]
    assert isinstance(period["deadline_misses"], int) and 0 <= period["deadline_misses"] <= summary["ticks"]
    assert summary["clock"] == "wall" and summary["dropped_ticks"] == 0
    assert all(period[f"longest_silence_ms_{a}"] > 0 for a in ("x", "y"))
    assert isinstance(summary["realtime_scheduling"], bool)
    if os.geteuid() == 0:  # CAP_SYS_NICE: SCHED_RR for the plant and servos is granted
        assert summary["realtime_scheduling"] is True
    assert wait_gone(84) == []
