"""`cnc run --compose`: every node in one process on one thread, against the engine and its faults.

The composed graph (:mod:`cnc_bringup.container`) runs the same node classes as the process-per-node
graph, over the same middleware, so what holds of that graph must hold of this one: the recording
equals the engine's run bit for bit, every tick is recorded once, a following-error trip is the
engine's trip (``tests/test_graph_trip.py``, composed too), and the process killed mid-run is named
within 2 s with the recording read up to the kill. Own ROS_DOMAIN_IDs (220, 222-225), localhost
discovery; no process may be left.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from mcap.reader import make_reader
from test_graph import PER_TICK_TOPICS, cnc_run_to_the_end

from cnc_bringup.engine import Engine
from cnc_bringup.graph import COMPOSED, GraphRunner
from cnc_core.config import load_config
from cnc_ros.harness import domain_processes
from contour_monitor.analysis import read_recording

from node_harness import Witness, cnc_run, node_pid, wait_gone

pytestmark = pytest.mark.slow

STRATEGY = "zpetc+ppc+dc+ffric"
SEED = 3
#: Issue #9: `cnc run` exits non-zero within 2 s of any node's death.
DETECTION_BOUND_S = 2.0


@pytest.fixture(scope="module")
def composed(tmp_path_factory):
    """One composed, recorded run of the circle, its runner, and the engine's run of the same."""
    config = load_config()
    out = tmp_path_factory.mktemp("composed")
    record = out / "run.mcap"
    options = {"seed": SEED, "record": record, "progress": False, "domain_id": 220, "compose": True}
    runner = GraphRunner(config, "circle", STRATEGY, **options)
    try:
        run = runner.run()
    finally:
        runner.stop_all()
    assert wait_gone(220) == []
    return runner, run, Engine(config, "circle", STRATEGY, seed=SEED).run()


def test_a_composed_run_reports_the_engine_metrics_to_the_last_digit(composed):
    _, run, engine = composed
    summary = run.summary
    for key, value in engine.summary().items():
        assert summary[key] == value, key
    assert summary["composed"] is True and summary["dropped_ticks"] == 0
    assert list(summary["cpu_us_per_tick"]) == [COMPOSED]  # one process did all the work
    assert summary["forced_shutdown"] == {} and summary["teardown_cut"] == []
    assert list(summary["node_stop_s"]) == [COMPOSED]


def test_a_composed_run_records_the_engine_bit_for_bit_and_every_tick_once(composed):
    runner, run, engine = composed
    rec = read_recording(run.recording)
    assert rec.complete, rec.problems
    np.testing.assert_array_equal(rec.feedback_position_mm, engine.record.feedback_position_mm)
    np.testing.assert_array_equal(rec.feedback_velocity_rad_s, engine.record.feedback_velocity_rad_s)
    np.testing.assert_array_equal(rec.command_v, engine.record.command_v)
    np.testing.assert_array_equal(rec.true_position_mm, engine.record.true_position_mm)
    stamps: dict[str, list[int]] = {}
    with open(run.recording, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages(log_time_order=True):
            stamps.setdefault(channel.topic, []).append(message.log_time)
    for topic in PER_TICK_TOPICS:
        assert stamps[topic] == [k * 1_000_000 for k in range(engine.ticks)], topic
    for topic, count in runner.expected_counts().items():
        assert len(stamps.get(topic, [])) == count, topic


def test_compose_with_the_wall_clock_is_refused_before_any_node_starts():
    domain = 222
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    done = subprocess.run(
        [sys.executable, "-m", "cnc_bringup.cli", "run", "--compose", "--clock", "wall", "--no-progress"],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 2, done.stderr
    refusal = "cnc run: --compose: a composed graph runs in lockstep only (drop --clock wall)"
    assert done.stderr.strip() == refusal
    assert domain_processes(domain) == []


def _signal_and_wait(domain: int, proc, witness: Witness | None, send) -> tuple[str, float]:
    """Once the composed process runs (and the witness has seen tick 800, if given; else 1 s later, during
    start-up), ``send(pid)``; returns `cnc run`'s stderr and the seconds from the signal to its exit."""
    try:
        deadline = time.monotonic() + 120.0
        while (pid := node_pid(domain, "composed_graph")) is None or (witness and witness.latest_tick < 800):
            assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()[1]
            time.sleep(0.002)
        if witness is None:
            time.sleep(1.0)
        send(pid)
        sent_at = time.monotonic()
        _, err = proc.communicate(timeout=60)
        return err, time.monotonic() - sent_at
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        if witness is not None:
            witness.close()


def test_the_composed_process_killed_mid_run_is_named_within_2_s(tmp_path):
    domain = 223
    record = tmp_path / "run.mcap"
    witness = Witness(domain)
    proc = cnc_run(domain, "--path", "circle", "--compose", "--record", str(record))
    err, detection_s = _signal_and_wait(domain, proc, witness, lambda pid: os.kill(pid, signal.SIGKILL))
    assert proc.returncode == 1, err
    assert f"{COMPOSED} exited early with -9" in err, err
    assert detection_s <= DETECTION_BOUND_S, err
    assert wait_gone(domain) == []
    # The recorder died with the rest: its file lacks the footer and reads so, from tick 0 without a hole.
    recording = read_recording(record)
    n = len(recording.clock_ticks)
    assert 0 < n < 3200 and not recording.complete
    assert any("cut short" in p for p in recording.problems)
    np.testing.assert_array_equal(recording.clock_ticks, np.arange(n))


@pytest.mark.parametrize("moment", ["start-up", "mid-run"])
def test_ctrl_c_stops_the_composed_graph_and_keeps_a_complete_recording(tmp_path, moment):
    """Start-up: 1 s after the process appears, between the plant's activation and its first tick (the
    runner once waited its whole drain timeout there for a "run interrupted" that never comes)."""
    domain = 224
    scratch = tmp_path / "scratch"
    scratch.mkdir()
    record = tmp_path / "run.mcap"
    witness = Witness(domain) if moment == "mid-run" else None
    proc = cnc_run(domain, "--path", "circle", "--compose", "--record", str(record), tmpdir=scratch)
    err, stop_s = _signal_and_wait(domain, proc, witness, lambda _pid: os.killpg(proc.pid, signal.SIGINT))
    assert proc.returncode == 130, err
    assert "interrupted" in err
    assert stop_s < 10.0, err
    assert wait_gone(domain) == []
    assert list(scratch.iterdir()) == [], "an interrupted run left its temporary directory"
    recording = read_recording(record)
    assert recording.complete, recording.problems
    n = len(recording.clock_ticks)
    np.testing.assert_array_equal(recording.clock_ticks, np.arange(n))
    if moment == "mid-run":
        assert 800 <= n < 3200 and f"the plant ended its ticks at tick {n - 1};" in err, err


def test_cnc_run_compose_json_reports_its_mode():
    args = ("--path", "diamond", "--strategy", "ppc+dc", "--compose", "--json")
    code, out, err = cnc_run_to_the_end(225, *args)
    assert code == 0, err
    assert '"composed": true' in out
    assert wait_gone(225) == []
