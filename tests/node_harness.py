"""What the topic-level node tests share on top of ``cnc_ros.harness``, and the graph tests' witness.

The node tests of cnc_interpolator and contour_monitor (``src/*/test/test_*_node.py``) and
tests/test_contour_bound_engine.py drive their node through a :class:`~cnc_ros.harness.NodeGraph` on a
ROS domain of their own block, 60-79 (each file its own ids), so that they never see another test's
nodes; and they stand in for the node's peers with publishers offering the contract's QoS, as the
peers do. The graph tests start `cnc run` with :func:`cnc_run`, find its nodes with :func:`node_pid`,
check with :func:`wait_gone` that none is left, and watch the plant through a :class:`Witness`.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

from sensor_msgs.msg import JointState
from std_msgs.msg import String

from cnc_ros.contract import read_recorder_progress, topic
from cnc_ros.harness import NodeGraph, domain_processes

#: The ROS domain ids of the node tests; the other graph tests take theirs outside this block.
NODE_TEST_DOMAINS = range(60, 80)


@contextlib.contextmanager
def node_graph(domain_id: int, tmp_path: Path) -> Iterator[NodeGraph]:
    """The shared harness on one of the node tests' domains; every process it started is stopped after."""
    assert domain_id in NODE_TEST_DOMAINS, f"domain {domain_id} is outside the node tests' 60-79"
    graph = NodeGraph(domain_id, tmp_path)
    try:
        yield graph
    finally:
        graph.close()


def contract_publishers(graph: NodeGraph, *topics: tuple[type, str]) -> list:
    """A publisher of each ``(message type, topic)``, offering the QoS of the contract's publisher."""
    return [graph.node.create_publisher(msg_type, name, topic(name).qos) for msg_type, name in topics]


def monitor_input_publishers(graph: NodeGraph) -> list:
    """What the monitor node reads, as the interpolator and the plant publish it: program info,
    reference, encoder feedback and true state, in that order."""
    return contract_publishers(
        graph,
        (String, "/cnc/program_info"),
        (JointState, "/cnc/reference"),
        (JointState, "/drive/feedback"),
        (JointState, "/drive/true_state"),
    )


class Witness:
    """This test's own node on the graph's domain, counting what the plant publishes on /clock and
    /drive/feedback (reliable readers, as the recorder's), in a thread of its own."""

    def __init__(self, domain_id: int) -> None:
        import rclpy
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState
        from std_msgs.msg import String

        from cnc_ros.contract import BACKGROUND_READER_DEPTH, reader_qos
        from cnc_ros.wire import decode_stamp

        self.latest_tick = -1
        self.counts = {"/clock": 0, "/drive/feedback": 0}
        self.recorder_counts: dict[str, int] = {}  #: what the recorder says it holds
        self.kill_when: tuple[int, int] | None = None  #: (recorder pid, feedback count) to kill it at
        self.at_kill: tuple[dict[str, int], int] | None = None  #: recorder's counts, plant's tick then
        self._decode = decode_stamp
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node("survival_witness", context=self.context)
        for msg_type, name in ((Clock, "/clock"), (JointState, "/drive/feedback")):
            self.node.create_subscription(
                msg_type,
                name,
                lambda data, name=name: self._on(name, data),
                reader_qos(name, BACKGROUND_READER_DEPTH),
                raw=True,
            )
        self.node.create_subscription(
            String, "/recorder/progress", self._on_progress, reader_qos("/recorder/progress"), raw=True
        )
        self._stop = False
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _on(self, name: str, data: bytes) -> None:
        self.counts[name] += 1
        if name == "/clock":
            sec, nanosec = self._decode(data)
            self.latest_tick = max(self.latest_tick, round((sec * 1_000_000_000 + nanosec) / 1_000_000))

    def _on_progress(self, data: bytes) -> None:
        self.recorder_counts = read_recorder_progress(data).counts
        armed = self.kill_when
        if armed is not None and self.recorder_counts.get("/drive/feedback", 0) >= armed[1]:
            os.kill(armed[0], signal.SIGKILL)
            self.kill_when = None
            self.at_kill = (dict(self.recorder_counts), self.latest_tick)

    def kill_recorder_when_it_holds(
        self, pid: int, feedback: int, run: subprocess.Popen, timeout_s: float = 240.0
    ) -> None:
        """SIGKILL ``pid`` on the first progress report of at least ``feedback`` /drive/feedback messages;
        fail with its stderr should the ``cnc run`` process ``run`` end first."""
        self.kill_when = (pid, feedback)
        deadline = time.monotonic() + timeout_s
        while self.at_kill is None:
            if run.poll() is not None:
                self.kill_when = None
                _, err = run.communicate()
                raise AssertionError(
                    f"cnc run exited {run.returncode} before the recorder held {feedback} "
                    f"ticks (it said {self.recorder_counts}):\n{err}"
                )
            assert time.monotonic() < deadline, (
                f"the recorder never held {feedback} ticks in {timeout_s:.0f} s "
                f"(it said {self.recorder_counts}; this witness saw {self.counts})"
            )
            time.sleep(0.01)

    def wait_plant_published(self, feedback: int, timeout_s: float = 240.0) -> str:
        """Wait until the plant has published ``feedback`` /drive/feedback messages, as seen first by
        this witness or by the recorder's progress report (two readers in two processes: either may be
        starved of CPU for seconds on a loaded host); returns which saw it."""
        deadline = time.monotonic() + timeout_s
        while True:
            if self.counts["/drive/feedback"] >= feedback:
                return "witness"
            if self.recorder_counts.get("/drive/feedback", 0) >= feedback:
                return "recorder"
            assert time.monotonic() < deadline, f"neither this witness nor the recorder saw {feedback} ticks"
            time.sleep(0.005)

    def _spin(self) -> None:
        # Every queued message of every subscription each millisecond (cnc_ros.polled_spin.take_all), as
        # the recorder takes them: rclpy's executor takes one message per spin, and at two per tick a
        # witness spun that way fell so far behind on a loaded host that a run ended before it had seen
        # tick 1 000.
        from cnc_ros.polled_spin import take_all

        while not self._stop:
            if not take_all(self.node):
                time.sleep(0.001)

    def close(self) -> None:
        import rclpy

        self._stop = True
        self.thread.join(timeout=5)
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


def cnc_run(domain_id: int, *args: str, tmpdir: Path | None = None) -> subprocess.Popen:
    """`cnc run --no-progress ARGS` on ``domain_id`` (discovery on localhost), in a session of its own,
    stdout and stderr piped as text; ``tmpdir`` its TMPDIR (where the runner keeps the node logs)."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    if tmpdir is not None:
        env["TMPDIR"] = str(tmpdir)
    return subprocess.Popen(
        [sys.executable, "-m", "cnc_bringup.cli", "run", "--no-progress", *args],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


def node_pid(domain_id: int, executable: str, marker: str = "") -> int | None:
    """The pid of a node process on ``domain_id``: the one running ``executable`` whose command line
    holds ``marker`` (a servo's ``__ns:=/axis_x``); None when there is none."""
    for pid in domain_processes(domain_id):
        try:
            argv = Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace").split("\0")
        except OSError:
            continue
        if any(Path(a).name == executable for a in argv[:2]) and marker in " ".join(argv):
            return pid
    return None


def wait_gone(domain_id: int, timeout_s: float = 20.0) -> list[int]:
    """Wait until no process runs on ``domain_id``; the pids still running after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while (left := domain_processes(domain_id)) and time.monotonic() < deadline:
        time.sleep(0.1)
    return left


def kill_what_is_left(domain_id: int, timeout_s: float = 10.0) -> list[int]:
    """After a failed test: wait up to ``timeout_s`` for the processes on ``domain_id`` to end (a runner
    killed outright SIGTERMs its nodes), then SIGKILL those left; returns their pids. A node left
    running would load the machine for every later test."""
    left = wait_gone(domain_id, timeout_s)
    for pid in left:
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGCONT)
            os.kill(pid, signal.SIGKILL)
    return left
