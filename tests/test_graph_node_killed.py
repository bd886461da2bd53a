"""Each node SIGKILLed during start-up and mid-run: `cnc run` names it and stops within 2 s (issue #9).

One `cnc run` of the circle per case, recorded, on a ROS domain of its own node (213-217). The node is
found among the run's processes by its command line and killed

- during start-up: 0.5 s after its process appears, while it is still importing or building (for the
  plant: before its first tick);
- mid-run: once this test's own witness (``node_harness.Witness``) has received the plant's ``/clock``
  of tick 800 of the circle's 3 200, in lockstep and in wall-clock mode (``--clock wall``).

Measured and asserted: `cnc run` exits with 1 at most 2 s after the SIGKILL, its error line names the
node (`<node> exited early with -9`), no process is left on the domain, and the recording reads back
(`contour_monitor.analysis.read_recording`) with the plant's ticks from 0 on without a hole; killed
during start-up before the recorder opened its file, `cnc run` says that no recording was written.
Killed mid-run, a node other than the recorder leaves a complete MCAP (footer, summary): the recorder
writes everything it had received and closes the file, unless its close outlasts the runner's bounded
stop (GraphRunner.FAILING_RECORDER_KILL_AFTER_S, after a SIGKILL the others' DDS teardown can stall):
then the runner says the recording is cut short, and it reads so, without a hole. What the recorder
had not yet received when the graph stopped (niced, it lags the plant by up to a few hundred ticks on
a loaded host) is not waited for: the run is failing, and `cnc run` must exit within 2 s; the test
prints that lag.
The recorder killed mid-run leaves a file without a footer that reads as cut short (how much it may
lose: test_recording_survives).
"""

from __future__ import annotations

import os
import re
import signal
import time
from pathlib import Path

import numpy as np
import pytest

from contour_monitor.analysis import read_recording

from node_harness import Witness, cnc_run, node_pid, wait_gone

pytestmark = pytest.mark.slow

#: How the runner names each node, and how its process is told from the others on the command line.
NODES = {
    "servo_x": ("servo", "__ns:=/axis_x"),
    "plant": ("plant", ""),
    "interpolator": ("interpolator", ""),
    "monitor": ("monitor", ""),
    "recorder": ("recorder", ""),
}
DOMAINS = {name: 213 + i for i, name in enumerate(NODES)}
STARTUP_DELAY_S = 0.5
MID_RUN_TICK = 800
#: Issue #9: `cnc run` exits non-zero within 2 s of any node's death.
DETECTION_BOUND_S = 2.0
#: Issue #9, wall clock: the plant disables the amplifiers within 20 ms of the servo's last command.
AMPLIFIER_OFF_BOUND_MS = 20.0


@pytest.mark.parametrize("moment", ["start-up", "mid-run", "mid-run-wall"])
@pytest.mark.parametrize("name", list(NODES))
def test_a_node_killed_is_named_within_2_s_and_nothing_recorded_is_lost(tmp_path, name, moment):
    domain = DOMAINS[name]
    record = tmp_path / "run.mcap"
    witness = Witness(domain) if moment.startswith("mid-run") else None
    clock = ["--clock", "wall"] if moment.endswith("wall") else []
    proc = cnc_run(domain, "--path", "circle", *clock, "--record", str(record))
    try:
        deadline = time.monotonic() + 120.0
        while (pid := node_pid(domain, *NODES[name])) is None:
            assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()[1]
            time.sleep(0.02)
        if witness is None:
            time.sleep(STARTUP_DELAY_S)
        else:
            while witness.latest_tick < MID_RUN_TICK:
                assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()[1]
                time.sleep(0.002)
        seen_tick = witness.latest_tick if witness is not None else -1
        os.kill(pid, signal.SIGKILL)
        killed_at = time.monotonic()
        _, err = proc.communicate(timeout=60)
        detection_s = time.monotonic() - killed_at
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        if witness is not None:
            witness.close()
    print(f"{name} killed {moment} (witness at tick {seen_tick}): cnc run exited {detection_s:.2f} s later")
    assert proc.returncode == 1, err
    assert f"{name} exited early with -9" in err, err
    assert detection_s <= DETECTION_BOUND_S, err
    assert wait_gone(domain) == [], "a process of the run is still running"
    if moment == "mid-run-wall" and name == "servo_x":
        silence_ms = _amplifiers_off_after_the_last_command_ms(err)
        print(f"  the plant's amplifiers off {silence_ms} ms after servo_x's last command came")
        assert silence_ms <= AMPLIFIER_OFF_BOUND_MS, err
    if moment == "start-up" and not record.exists():  # the recorder had not yet opened it
        assert f"no recording: the run ended before the recorder opened {record}" in err, err
        return
    assert f"recording up to the fault kept in {record}" in err, err
    recording = read_recording(record)
    n = len(recording.clock_ticks)
    np.testing.assert_array_equal(recording.clock_ticks, np.arange(n))  # ticks 0 .. n-1, no hole
    if moment == "start-up":
        assert n < 3200, "the run went on after the kill"
    elif name == "recorder":
        assert not recording.complete and any("cut short" in p for p in recording.problems)
        assert n > 0
    elif "the recording is cut short" in err:  # the recorder's own close outlasted the bounded stop
        assert not recording.complete and any("cut short" in p for p in recording.problems)
        print(f"  the recorder was killed before it closed the file: ticks 0..{n - 1} kept")
    else:
        assert recording.complete, recording.problems
        # What the recorder had not yet received when the graph was stopped is not in the bag: printed,
        # not asserted (an orderly interrupt drains it; a death does not wait for it).
        print(f"  recorded ticks 0..{n - 1}; the witness had seen tick {seen_tick} at the kill")


def _amplifiers_off_after_the_last_command_ms(err: str) -> float:
    """How long after servo x's last command (its arrival at the plant) the plant's amplifiers went off,
    from the plant's log that the failed run kept: its command watchdog's fault, or, when the runner's
    stop for the dead servo came first, the line of the stop (ticks and amplifiers end there)."""
    logs = re.search(r"node logs kept in (\S+)\)", err)
    assert logs, err
    log = (Path(logs.group(1)) / "plant.log").read_text()
    watchdog = re.search(r"FAULT at tick \d+: no command on /axis_x/command \(axis x\) for ([0-9.]+) ms", log)
    stop = re.search(
        r"amplifiers disabled at tick \d+ \(stop\): "
        r"/axis_x/command \(axis x\) last for tick \d+, ([0-9.]+) ms",
        log,
    )
    found = watchdog or stop
    assert found, log
    return float(found.group(1))


def test_a_recording_path_refused_before_the_run_is_not_called_its_recording(tmp_path):
    from cnc_bringup.graph import GraphError, GraphRunner
    from cnc_core.config import load_config

    existing = tmp_path / "kept.mcap"
    existing.write_bytes(b"someone else's")
    with pytest.raises(GraphError) as refused:
        GraphRunner(load_config(), "circle", "ppc", record=existing, progress=False, domain_id=218).run()
    assert "exists: refusing to overwrite a recording" in str(refused.value)
    assert "recording up to the fault" not in str(refused.value)
    assert existing.read_bytes() == b"someone else's"
