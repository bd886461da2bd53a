"""A recording survives the end of its run: SIGKILL of the recorder, SIGINT and SIGTERM to `cnc run`.

Issue #9, point 5. Each test runs `cnc run` of the circle on its own ROS_DOMAIN_ID (205-212) with a
witness: a node of this test's own that reads what the plant publishes (``/clock``, one a tick), so that
what the recording lost is measured against what was published, not against what the recorder says.

- SIGKILL of the recorder at random moments (three seeds pick the tick): the witness kills the recorder
  the moment the recorder's own progress topic says it has received a given number of ticks. The file
  left behind has no footer, :func:`contour_monitor.analysis.read_recording` reads it and says it was cut
  short, it holds every tick from 0 on without a hole, and of the ticks the recorder had received it
  lacks at most 100 (100 ms of run at 1 kHz). How far the recorder lagged behind the plant then (what was
  published but still in the middleware's queues, not in the recorder) is printed, not asserted: on a
  quiet machine a few ticks, but with six test runs sharing two cores the niced recorder was once 600
  ticks behind, and pausing the plant to let it catch up stalls the delivery itself (FastDDS's reliable
  writer must run to deliver).
- SIGINT and SIGTERM to `cnc run` mid-run: exit code 130, and a complete MCAP (footer, summary) whose
  summary statistics count, topic by topic, exactly the messages in the file, with each of the plant's
  topics holding its ticks 0 .. K exactly once. The witness's count of ``/drive/feedback`` is printed
  beside the recording's, not asserted equal: a recorder that lags (starved of CPU) has not received
  what the plant published last when the runner stops the plant, and a reliable writer's undelivered
  samples end with its process (seen: 2934 recorded, 3113 published, with the machine's load at 16).
"""

from __future__ import annotations

import os
import random
import signal
import subprocess
import time

import numpy as np
import pytest

from node_harness import Witness, cnc_run, node_pid, wait_gone

pytestmark = pytest.mark.slow

#: 100 ms of run at the shipped 1 kHz sample rate: what a SIGKILL of the recorder may cost.
MAX_LOSS_TICKS = 100
CIRCLE = ("--path", "circle", "--strategy", "zpetc+ppc+dc+ffric")


def _wait_for_node(domain_id: int, proc: subprocess.Popen, executable: str, timeout_s: float = 120.0) -> int:
    deadline = time.monotonic() + timeout_s
    while True:
        pid = node_pid(domain_id, executable)
        if pid is not None:
            return pid
        assert proc.poll() is None and time.monotonic() < deadline, f"no {executable} started"
        time.sleep(0.1)


def _finish(proc: subprocess.Popen, timeout_s: float = 180.0) -> tuple[int, str]:
    try:
        _, err = proc.communicate(timeout=timeout_s)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    return proc.returncode, err


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_sigkill_of_the_recorder_loses_at_most_100_ms(tmp_path, monkeypatch, seed):
    from contour_monitor.analysis import read_recording

    domain = 205 + seed
    kill_at = random.Random(seed).randint(300, 2900)  # the circle runs 3200 ticks
    record = tmp_path / "killed.mcap"
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")  # as the graph's nodes
    witness = Witness(domain)
    proc = cnc_run(domain, *CIRCLE, "--record", str(record), tmpdir=tmp_path)
    try:
        witness.kill_recorder_when_it_holds(_wait_for_node(domain, proc, "recorder"), kill_at, proc)
        code, err = _finish(proc)
    finally:
        witness.close()
    counts, published = witness.at_kill
    received = counts["/drive/feedback"] - 1  # the last tick the recorder had received
    assert code == 1 and "recorder" in err, err
    assert wait_gone(domain, 30.0) == []

    rec = read_recording(record)
    assert not rec.complete
    assert rec.problems and rec.problems[0].startswith("cut short"), rec.problems
    present = np.flatnonzero(~np.isnan(rec.feedback_position_mm).any(axis=1))
    last = int(present[-1])
    assert present.tolist() == list(range(last + 1)), "the ticks kept are not 0 .. last without a hole"
    print(f"seed {seed}: plant at tick {published}, recorder had {received}, the file ends at {last}")
    assert received - last <= MAX_LOSS_TICKS, f"the recorder had tick {received}, the file ends at {last}"
    # What the recording keeps of each per-tick topic ends within 100 ms of what the recorder had of
    # that topic: a starved recorder receives its topics unevenly (seen: 3199 ticks of feedback, 3041
    # of the true state, in one progress report).
    # Counted per topic in the file: its per-tick arrays end with the feedback's last tick.
    for topic in ("/drive/true_state", "/clock", "/axis_x/command", "/axis_y/command"):
        had, kept = counts.get(topic, 0), rec.message_counts.get(topic, 0)
        assert had - kept <= MAX_LOSS_TICKS, (topic, had, kept)
    assert rec.run_metadata is not None and rec.run_metadata["program_path"] == "circle"


@pytest.mark.parametrize(("signum", "domain"), [(signal.SIGINT, 210), (signal.SIGTERM, 211)])
def test_sigint_and_sigterm_to_cnc_run_leave_a_complete_recording(tmp_path, monkeypatch, signum, domain):
    from contour_monitor.analysis import read_recording

    record = tmp_path / "stopped.mcap"
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    witness = Witness(domain)
    proc = cnc_run(domain, *CIRCLE, "--record", str(record), tmpdir=tmp_path)
    try:
        # Mid-run by the plant's own count (this reliable witness's): the recorder's may lag by seconds
        # on a loaded host (seen: its progress at tick 20 for 40 s while the plant ran on).
        seen_by = witness.wait_plant_published(random.Random(domain).randint(500, 1500))
        os.killpg(proc.pid, signum)
        code, err = _finish(proc)
        time.sleep(1.0)  # the witness takes what is still on its way
        witnessed = dict(witness.counts)
    finally:
        witness.close()
    assert code == 130, err
    assert wait_gone(domain, 30.0) == []

    rec = read_recording(record)
    assert rec.complete and rec.problems == [], rec.problems
    assert rec.summary_counts == rec.message_counts
    recorded = rec.message_counts["/drive/feedback"]
    print(
        f"{signal.Signals(signum).name} (mid-run by the {seen_by}): {recorded} ticks recorded, "
        f"{witnessed['/drive/feedback']} witnessed"
    )
    # On a quiet machine the plant may run its last ticks before the runner's signal reaches it: the
    # file must be complete either way.
    assert 0 < recorded <= 3200
    # The runner ended the ticks by the plant's lifecycle shutdown and let the recorder take what was
    # sent: the bag holds every message the plant published, ticks 0 .. T of its "run interrupted" (or
    # of "run finished", with the final /clock, when the run ended first).
    (end,) = [d for d in rec.diagnostics if d["name"] == "plant" and d["message"].startswith("run ")]
    last_tick = int(end["values"]["ticks"]) - (end["message"] == "run finished")
    assert rec.message_counts["/drive/feedback"] == last_tick + 1, (end, rec.message_counts)
    assert rec.message_counts["/drive/true_state"] == last_tick + 1
    assert rec.message_counts["/clock"] == last_tick + 1 + (end["message"] == "run finished")
    assert witnessed["/drive/feedback"] <= last_tick + 1  # nothing published beyond it
    # Each of the plant's topics holds its ticks 0 .. K once.
    for name, signal_ in (
        ("/drive/feedback", rec.feedback_position_mm),
        ("/drive/true_state", rec.true_position_mm),
    ):
        present = np.flatnonzero(~np.isnan(signal_).any(axis=1))
        assert present.tolist() == list(range(rec.message_counts[name])), name
