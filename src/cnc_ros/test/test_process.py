"""cnc_ros.process: a node process discovers on this host only, unless its environment opts in.

Observed from outside, on the sockets a real node executable opens: FastDDS listens for multicast
discovery on port 7400 + 250 * domain (RTPS's well-known port PB + DG * domain, d0 = 0) only when
discovery reaches the subnet. The interpolator is the node started: it comes up quickly and waits
for its peers, so its sockets can be read while it runs.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cnc_ros.harness import find_executable

DOMAIN_ID = 66  # this package's node tests use 60-79
MULTICAST_DISCOVERY_PORT = 7400 + 250 * DOMAIN_ID
PARAMS = Path(__file__).resolve().parents[3] / "src" / "cnc_bringup" / "config" / "nodes.yaml"


def _udp_ports(pid: int) -> set[int]:
    inodes = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            target = os.readlink(f"/proc/{pid}/fd/{fd}")
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[len("socket:[") : -1])
    ports = set()
    for line in Path("/proc/net/udp").read_text().splitlines()[1:]:
        fields = line.split()
        if fields[9] in inodes:
            ports.add(int(fields[1].split(":")[1], 16))
    return ports


def _ports_of_a_started_node(discovery_range: str | None) -> set[int]:
    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN_ID))
    env.pop("ROS_AUTOMATIC_DISCOVERY_RANGE", None)
    if discovery_range is not None:
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = discovery_range
    args = [find_executable("interpolator"), "--ros-args", "--params-file", str(PARAMS)]
    proc = subprocess.Popen(args, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, process_group=0)
    try:
        deadline = time.monotonic() + 60.0
        ports: set[int] = set()
        # The participant exists once the node logs that it waits for its peers (its first line).
        while time.monotonic() < deadline and proc.poll() is None:
            ports = _udp_ports(proc.pid)
            if len(ports) >= 3:
                time.sleep(0.5)  # every transport opened
                return _udp_ports(proc.pid)
            time.sleep(0.1)
        pytest.fail(f"the interpolator opened no DDS sockets in 60 s (exit {proc.poll()})")
    finally:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    return ports


def test_a_node_started_with_no_discovery_range_set_does_not_listen_for_multicast_discovery():
    assert MULTICAST_DISCOVERY_PORT not in _ports_of_a_started_node(None)


def test_discovery_on_the_subnet_is_an_explicit_opt_in():
    # The same observation can fail: with the opt-in the multicast discovery port is open.
    assert MULTICAST_DISCOVERY_PORT in _ports_of_a_started_node("SUBNET")


#: A parent started here: it starts the interpolator through the harness, prints its pid and sleeps.
_PARENT = """
import sys, time
from pathlib import Path
from cnc_ros.harness import NodeProcess, find_executable
node = NodeProcess([find_executable("interpolator", "cnc_interpolator"), "--ros-args", "--params-file",
                    sys.argv[1]], 67, log_path=Path(sys.argv[2]))
print(node.pid, flush=True)
time.sleep(600)
"""


def test_a_node_started_by_the_harness_ends_when_its_starter_is_killed_outright(tmp_path):
    # SIGKILL leaves the starter no chance to stop its nodes: Linux's parent-death signal does it.
    parent = subprocess.Popen(
        [sys.executable, "-c", _PARENT, str(PARAMS), str(tmp_path / "interpolator.log")],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        node_pid = int(parent.stdout.readline())
        time.sleep(1.0)  # into rclpy: the signal must reach a running node, not only a starting one
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait(10)
        deadline = time.monotonic() + 20.0
        while time.monotonic() < deadline and Path(f"/proc/{node_pid}").exists():
            time.sleep(0.1)
        assert not Path(f"/proc/{node_pid}").exists(), "the node outlived its starter"
    finally:
        if parent.poll() is None:
            parent.kill()
        with contextlib.suppress(ProcessLookupError, UnboundLocalError):
            os.kill(node_pid, signal.SIGKILL)


def test_a_node_whose_starter_is_already_gone_does_not_start():
    env = dict(os.environ, CNC_PARENT_PID="1")  # not this child's parent: as if the starter had died
    code = "from cnc_ros.process import die_with_parent; die_with_parent(); print('started')"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=30)
    assert out.returncode == 1 and "started" not in out.stdout
    assert "parent process 1 is gone" in out.stderr


# A process that ignores SIGINT and SIGTERM while sleeping in native code, as a node blocked in DDS's
# teardown does; it says when its handlers are in place.
_DEAF = (
    "import signal, time\n"
    "signal.signal(signal.SIGINT, signal.SIG_IGN)\n"
    "signal.signal(signal.SIGTERM, signal.SIG_IGN)\n"
    "print('deaf', flush=True)\n"
    "def blocked_in_teardown():\n"
    "    time.sleep(120)\n"
    "blocked_in_teardown()\n"
)


def _started(proc, text: str, timeout_s: float = 20.0) -> None:
    deadline = time.monotonic() + timeout_s
    while text not in proc.output():
        assert proc.poll() is None and time.monotonic() < deadline, proc.output()
        time.sleep(0.05)


def test_a_process_deaf_to_sigint_and_sigterm_has_its_stacks_in_its_log_before_it_is_killed():
    from cnc_ros.harness import NodeProcess, stop_processes

    proc = NodeProcess([sys.executable, "-c", _DEAF], DOMAIN_ID, name="deaf")
    _started(proc, "deaf")
    stop_processes([[proc]], grace_s=0.3, term_grace_s=0.3)
    assert proc.ended_by == "SIGKILL" and proc.returncode == -signal.SIGKILL
    report = proc.stack_report()
    assert "ignored SIGINT and SIGTERM" in report and "(deaf, py-spy dump --native)" in report
    # The dump names where the main thread is blocked (py-spy may trace processes of its own user here).
    assert "blocked_in_teardown" in report, report


def _teardown(on_sigint: str) -> str:
    """A process that prints "up", and on SIGINT runs the expression ``on_sigint``."""
    return (
        "import signal, sys, time\n"
        f"signal.signal(signal.SIGINT, lambda *_: {on_sigint})\n"
        "print('up', flush=True)\n"
        "time.sleep(120)\n"
    )


@contextlib.contextmanager
def _processes(scripts):
    from cnc_ros.harness import NodeProcess, stop_processes

    procs = [NodeProcess([sys.executable, "-c", s], DOMAIN_ID, name=f"p{i}") for i, s in enumerate(scripts)]
    try:
        for proc in procs:
            _started(proc, "up")
        yield procs
    finally:
        stop_processes([procs], first_signal=signal.SIGKILL, grace_s=5.0)


def test_a_slow_teardown_holds_back_the_next_signal():
    from cnc_ros.harness import stop_processes

    # Each one's teardown after SIGINT takes 1 s, then it exits 0.
    with _processes([_teardown("(time.sleep(1.0), sys.exit(0))")] * 3) as procs:
        started = time.monotonic()
        stop_processes([[p] for p in procs], grace_s=5.0)
        took_s = time.monotonic() - started
    assert [p.returncode for p in procs] == [0, 0, 0] and all(p.ended_by == "SIGINT" for p in procs)
    gaps = [b.signalled_at - a.signalled_at for a, b in zip(procs, procs[1:], strict=False)]
    assert all(g >= 1.0 for g in gaps) and took_s >= 3.0, (gaps, took_s)  # each waits for the exit before


def test_a_bounded_stop_signals_in_turn_and_kills_what_outlasts_it(tmp_path):
    from cnc_ros.harness import stop_processes_within

    closed = tmp_path / "closed"
    stuck = _teardown("time.sleep(60)")
    # The third closes its file (creates it) 0.8 s into its teardown, then hangs as well.
    closing = _teardown(f"(time.sleep(0.8), open({str(closed)!r}, 'w').close(), time.sleep(60))")
    with _processes([stuck, stuck, closing]) as procs:
        started = time.monotonic()
        killed = stop_processes_within(
            [[procs[0]], [procs[1]], [procs[2]]],
            0.6,
            may_kill=lambda p: p is not procs[2] or closed.exists(),
            next_after_s=0.1,
            grace_s=20.0,
        )
        took_s = time.monotonic() - started
    gaps = [b.signalled_at - a.signalled_at for a, b in zip(procs, procs[1:], strict=False)]
    assert all(0.1 <= g < 0.5 for g in gaps), gaps  # the next SIGINT did not wait for the exit
    assert killed == procs and [p.returncode for p in procs] == [-signal.SIGKILL] * 3
    gone_s = [p.exit_seen_at - started for p in procs]
    assert all(0.6 <= s < 2.0 for s in gone_s[:2]), gone_s  # at the bound, not at the 20 s grace
    assert gone_s[2] >= procs[2].signalled_at - started + 0.8, gone_s  # only once its file was closed
    assert took_s < 4.0, took_s


def test_a_bounded_stop_of_processes_that_exit_kills_none():
    from cnc_ros.harness import stop_processes_within

    with _processes([_teardown("(time.sleep(0.05), sys.exit(0))")] * 3) as procs:
        killed = stop_processes_within([[procs[0]], procs[1:]], 5.0, next_after_s=2.0)
    assert killed == [] and [p.returncode for p in procs] == [0, 0, 0]
    assert procs[1].signalled_at - procs[0].signalled_at < 1.0  # the next group as soon as one exited


def test_a_teardown_that_outlasts_its_report_time_writes_the_stacks_of_its_threads():
    from cnc_ros.harness import NodeProcess

    script = (
        "import time\n"
        "from cnc_ros.process import bound_the_teardown\n"
        "bound_the_teardown(0.5, 30.0)\n"
        "def destroy_node():\n"
        "    time.sleep(1.5)\n"
        "destroy_node()\n"
        "bound_the_teardown(0.5, 30.0)\n"  # re-armed, then the process exits before it: no second report
    )
    proc = NodeProcess([sys.executable, "-c", script], DOMAIN_ID, name="slow")
    assert proc.wait(timeout=30) == 0
    report = proc.stack_report()
    assert report.startswith("Timeout (0:00:00.500000)!") and "in destroy_node" in report, proc.output()
    assert report.count("Timeout (") == 1


def test_a_teardown_past_its_deadline_ends_even_when_native_code_holds_the_gil():
    from cnc_ros.harness import NodeProcess
    from cnc_ros.process import TEARDOWN_SIGNAL

    # A backtracking regular expression: seconds to hours in the C regex engine, the GIL held throughout
    # (as the main thread of a node livelocked in FastDDS's participant deletion holds it).
    script = (
        "import re\n"
        "from cnc_ros.process import bound_the_teardown\n"
        "bound_the_teardown(0.3, 1.0)\n"
        "def destroy_node():\n"
        "    re.match(r'(a+)+$', 'a' * 40 + 'b')\n"
        "destroy_node()\n"
    )
    proc = NodeProcess([sys.executable, "-c", script], DOMAIN_ID, name="livelocked")
    t0 = time.monotonic()
    returncode = proc.wait(timeout=30)
    elapsed_s = time.monotonic() - t0
    assert returncode == -TEARDOWN_SIGNAL, proc.output()
    assert elapsed_s < 10.0  # 1 s, and the interpreter's start
    report = proc.stack_report()
    assert "in destroy_node" in report, proc.output()


def test_nodes_default_to_the_shipped_dds_profile_with_a_100_ms_heartbeat_and_keep_a_users_own():
    import xml.etree.ElementTree as ET

    from cnc_ros.process import DDS_PROFILE, DDS_PROFILE_VARIABLE

    ns = {"d": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}
    writer = ET.parse(DDS_PROFILE).getroot().find("d:profiles/d:data_writer", ns)
    assert writer.get("is_default_profile") == "true"
    period = writer.find("d:times/d:heartbeatPeriod", ns)
    assert (period.find("d:sec", ns).text, period.find("d:nanosec", ns).text) == ("0", "100000000")
    probe = (
        "import os\n"
        "from cnc_ros.process import init_node_process\n"
        "init_node_process([])\n"
        f"print(os.environ[{DDS_PROFILE_VARIABLE!r}])\n"
    )
    for given, expected in ((None, str(DDS_PROFILE)), ("/elsewhere/profiles.xml", "/elsewhere/profiles.xml")):
        env = {k: v for k, v in os.environ.items() if k != DDS_PROFILE_VARIABLE}
        if given is not None:
            env[DDS_PROFILE_VARIABLE] = given
        env["ROS_DOMAIN_ID"] = str(DOMAIN_ID)
        done = subprocess.run(
            [sys.executable, "-c", probe], env=env, capture_output=True, text=True, timeout=60
        )
        assert done.stdout.strip() == expected, done.stderr


def _thread_nices(pid: int) -> list[int]:
    """The nice value of each thread, from /proc (field 19 of its stat, after the command's parentheses)."""
    out = []
    for tid in os.listdir(f"/proc/{pid}/task"):
        stat = Path(f"/proc/{pid}/task/{tid}/stat").read_text()
        out.append(int(stat.rsplit(")", 1)[1].split()[16]))
    return out


def test_renice_reaches_every_thread():
    script = (
        "import threading, time\n"
        "threading.Thread(target=time.sleep, args=(60,), daemon=True).start()\n"
        "print('up', flush=True)\n"
        "time.sleep(60)\n"
    )
    with _processes([script]) as (proc,):
        before = _thread_nices(proc.pid)
        assert len(before) == 2 and set(before) == {os.getpriority(os.PRIO_PROCESS, 0)}
        if before[0] >= 19:
            pytest.skip("this test runs at nice 19: there is no higher value to give")
        assert proc.renice(min(before[0] + 7, 19))
        assert _thread_nices(proc.pid) == [min(before[0] + 7, 19)] * 2
    assert not proc.renice(0)  # gone: never another process that took its pid


_BURST_PROBE = """
import sys, time
import rclpy
from std_msgs.msg import Int32
from cnc_ros.contract import BACKGROUND_READER_DEPTH, MAX_LOOKAHEAD_TICKS, reader_qos, topic
from cnc_ros.polled_spin import take_queued
from cnc_ros.process import init_node_process
init_node_process([])
node = rclpy.create_node("burst_probe")
publisher = node.create_publisher(Int32, "/cnc/reference", topic("/cnc/reference").qos)
got = []
qos = reader_qos("/cnc/reference", BACKGROUND_READER_DEPTH)
reader = node.create_subscription(Int32, "/cnc/reference", lambda m: got.append(m.data), qos)
deadline = time.monotonic() + 20.0
while publisher.get_subscription_count() < 1 and time.monotonic() < deadline:
    time.sleep(0.01)
for k in range(MAX_LOOKAHEAD_TICKS):  # the interpolator's first burst, before anyone takes
    publisher.publish(Int32(data=k))
for _ in range(25):
    take_queued(reader)
    time.sleep(0.02)
print(len(got), got == list(range(len(got))))
"""


def _burst(profile: Path | None) -> str:
    env = {k: v for k, v in os.environ.items() if k != "FASTRTPS_DEFAULT_PROFILES_FILE"}
    if profile is not None:
        env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(profile)
    env["ROS_DOMAIN_ID"] = str(DOMAIN_ID)
    done = subprocess.run(
        [sys.executable, "-c", _BURST_PROBE], env=env, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr
    return done.stdout.strip()


def test_a_reader_keeps_an_untaken_burst_of_the_whole_lookahead(tmp_path):
    """FastDDS keeps at most 5000 samples in a history whatever depth the QoS asks for, unless the
    profile raises its resource limit; the composed graph lost ticks 5000 on of the interpolator's first
    burst of 10 000 references, taken only after the burst (cnc_ros/fastdds_profile.xml)."""
    from cnc_ros.contract import MAX_LOOKAHEAD_TICKS
    from cnc_ros.process import DDS_PROFILE

    assert _burst(None) == f"{MAX_LOOKAHEAD_TICKS} True"  # the shipped profile
    # The same profile without its resource limits: FastDDS's default cuts the burst short.
    text = DDS_PROFILE.read_text()
    limits = text[text.index("      <topic>\n        <resourceLimitsQos>") :]
    limits = limits[: limits.index("</topic>\n") + len("</topic>\n")]
    without = tmp_path / "without_limits.xml"
    without.write_text(text.replace(limits, ""))
    assert "resourceLimitsQos" not in without.read_text()
    count, in_order = _burst(without).split()
    assert int(count) < MAX_LOOKAHEAD_TICKS and in_order == "True"
