"""The one process harness: node processes started, signalled and stopped the same way everywhere.

The graph runner (``cnc run``) and every node test start their node processes through
:class:`NodeProcess`: its own process group in the caller's session, stdout and stderr into a log file
or a pipe, the environment's ``ROS_DOMAIN_ID`` set and DDS discovery on localhost. :func:`stop_processes`
ends them: SIGINT to each group of processes in turn (a node shuts down cleanly, the recorder last so
that it drains what the others sent), then SIGTERM and finally SIGKILL to whatever still runs after its
grace period; each process says which signal ended it (:attr:`NodeProcess.ended_by`). A process about
to be killed there first has its threads' stacks, Python and native, written into its log by ``py-spy
dump`` (when py-spy is installed and may trace it): a node deaf to SIGINT and SIGTERM is blocked in
native code, and that dump is the evidence of where. :func:`stop_processes_within` is the bounded stop
of a failing run: it SIGKILLs without a dump, which would take longer than the bound allows.

For topic-level tests: :func:`node_processes` (a private rclpy context per started node) and
:class:`NodeGraph` (one driver node, node processes beside it), both stopping every process they
started, also on failure; :func:`spin_until` spins an executor until a condition holds;
:func:`domain_processes` finds processes left running on a domain.
"""

from __future__ import annotations

import contextlib
import os
import resource
import select
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Container, Iterator, Sequence
from pathlib import Path

import rclpy
import rclpy.executors
from rclpy.context import Context

from cnc_ros.process import PARENT_PID_VARIABLE

__all__ = [
    "BIN",
    "NodeGraph",
    "NodeProcess",
    "domain_processes",
    "find_executable",
    "node_environment",
    "node_processes",
    "spin_until",
    "stop_processes",
    "stop_processes_within",
]

#: Where the node executables of an editable install are: beside this Python (the .venv).
BIN = Path(sys.executable).parent
#: Seconds a process gets after SIGTERM, and after SIGKILL, before the next step.
TERM_GRACE_S = 3.0
KILL_GRACE_S = 10.0
_DUMP_HEADING = "--- ignored SIGINT and SIGTERM; the stacks of its threads"


def find_executable(executable: str, package: str | None = None) -> str:
    """A node executable: beside this Python (the .venv), else in a colcon install (lib/<package>/),
    else on PATH. Raises ``FileNotFoundError`` naming it."""
    beside = BIN / executable
    if beside.is_file():
        return str(beside)
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if package else ():
        candidate = Path(prefix) / "lib" / package / executable
        if prefix and candidate.is_file():
            return str(candidate)
    found = shutil.which(executable)
    if found:
        return found
    of = f" of package {package!r}" if package else ""
    raise FileNotFoundError(f"executable {executable!r}{of} not found (is the workspace installed?)")


def node_environment(domain_id: int) -> dict[str, str]:
    """This process's environment for a node on ``domain_id``: discovery on localhost unless the
    environment chose otherwise (the caller's own rclpy context reads the same variable), FastDDS unless
    chosen otherwise, and unbuffered output so that a log is complete up to a crash."""
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    env["PYTHONUNBUFFERED"] = "1"
    env[PARENT_PID_VARIABLE] = str(os.getpid())  # the node ends with its starter (cnc_ros.process)
    return env


class NodeProcess:
    """One node process in its own process group; signals go to the whole group.

    Parameters
    ----------
    args
        The command line (executable first).
    domain_id
        Its ``ROS_DOMAIN_ID``.
    name
        What reports call it (default: the executable's name).
    log_path
        File that receives stdout and stderr; a pipe, read by :meth:`output`, when None.
    cwd
        Its working directory (default: the caller's).
    """

    def __init__(
        self,
        args: Sequence[str],
        domain_id: int,
        *,
        name: str | None = None,
        log_path: Path | None = None,
        cwd: Path | None = None,
    ) -> None:
        self.name = name or Path(args[0]).name
        self.log_path = log_path
        #: The last signal sent while the process ran (None: it exited by itself, or still runs).
        self.ended_by: str | None = None
        #: Monotonic seconds of the first signal sent while it ran, and of the exit seen by this object.
        self.signalled_at: float | None = None
        self.exit_seen_at: float | None = None
        # A file, never a pipe: a pipe nobody reads blocks a chatty node once 64 KiB are unread.
        self._out = open(log_path, "w+b") if log_path is not None else tempfile.TemporaryFile()  # noqa: SIM115
        self._output: str | None = None
        self.p = subprocess.Popen(
            list(args),
            stdin=subprocess.DEVNULL,
            stdout=self._out,
            stderr=subprocess.STDOUT,
            env=node_environment(domain_id),
            cwd=cwd,
            # Its own process group (a signal reaches all it starts), but not its own session: with
            # Linux's autogroups every session is scheduled as a group of its own, and a nice value
            # ranks a process only within its group, so a background node's nice 19 would give the
            # critical path nothing (measured: 0.71x -> 0.93x real time, median of 5 each).
            process_group=0,
        )

    @property
    def pid(self) -> int:
        return self.p.pid

    def renice(self, nice: int) -> bool:
        """Give every thread of the process the nice value ``nice`` (Linux schedules threads: a
        process's value is its threads'); False when the process is gone or may not be given it (a
        lower value needs CAP_SYS_NICE)."""
        return self._each_thread(lambda tid: os.setpriority(os.PRIO_PROCESS, tid, nice))

    def set_scheduling(
        self, policy: int, priority: int = 0, cpu_limit_us: tuple[int, int] | None = None
    ) -> bool:
        """Give every thread of the process the scheduling ``policy`` (``os.SCHED_RR``, ``os.SCHED_OTHER``)
        at ``priority``; with ``cpu_limit_us`` first the process's RLIMIT_RTTIME (soft, hard: the CPU
        time a real-time thread may run without blocking before SIGXCPU, then SIGKILL), the kernel's
        guard against a real-time loop that never sleeps. False when the process is gone or may not be
        given it (a real-time policy needs CAP_SYS_NICE or RLIMIT_RTPRIO)."""
        if cpu_limit_us is not None and self.poll() is None:
            try:
                resource.prlimit(self.p.pid, resource.RLIMIT_RTTIME, cpu_limit_us)
            except OSError:
                return False
        return self._each_thread(lambda tid: os.sched_setscheduler(tid, policy, os.sched_param(priority)))

    def _each_thread(self, change: Callable[[int], None]) -> bool:
        """``change(tid)`` for every thread of the running process; False when it is gone or a change
        was refused."""
        if self.poll() is not None:  # reaped: its pid may be another process's by now
            return False
        try:
            threads = os.listdir(f"/proc/{self.p.pid}/task")
        except OSError:
            return False
        done = True
        for tid in threads:
            try:
                change(int(tid))
            except OSError:  # the thread ended meanwhile, or no permission
                done = False
        return done

    @property
    def returncode(self) -> int | None:
        return self.p.returncode

    def poll(self) -> int | None:
        """The exit code, or None while it runs."""
        code = self.p.poll()
        if code is not None:
            self._collect()
        return code

    def send_signal(self, sig: int) -> bool:
        """Send ``sig`` to the process group, if the process still runs; whether it was sent."""
        if self.p.poll() is not None:
            return False
        self.ended_by = signal.Signals(sig).name
        if self.signalled_at is None:
            self.signalled_at = time.monotonic()
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.p.pid, sig)
        return True

    def wait(self, timeout: float | None = None) -> int:
        """Wait for the exit and return its code; raises ``subprocess.TimeoutExpired`` after ``timeout``."""
        if timeout is not None and self.p.returncode is None:
            # Woken by the exit itself: Popen.wait polls with sleeps of up to 50 ms (16-32 ms of each
            # node's stop here, and the runner stops six of them one after another).
            deadline = time.monotonic() + timeout
            _wait_readable_pidfd(self.p.pid, timeout)
            timeout = max(0.0, deadline - time.monotonic())
        code = self.p.wait(timeout=timeout)
        self._collect()
        return code

    def stop(self, sig: int = signal.SIGINT, timeout: float = 5.0) -> tuple[int, str]:
        """Send ``sig`` (then SIGTERM, then SIGKILL) until it exits; return its exit code and output."""
        stop_processes([[self]], first_signal=sig, grace_s=timeout)
        return self.p.returncode, self.output()

    def output(self) -> str:
        """What it wrote so far (all of it once it has exited)."""
        if self._output is not None:
            return self._output
        if self.p.poll() is not None:
            return self._collect()
        return self._read()

    def _read(self) -> str:
        fd = self._out.fileno()
        # pread leaves the offset the process writes at alone (the file description is shared).
        return os.pread(fd, os.fstat(fd).st_size, 0).decode(errors="replace")

    def _collect(self) -> str:
        """Once it has exited: keep all it wrote and close the file."""
        if self._output is None:
            self.exit_seen_at = time.monotonic()
            self._output = self._read()
            self._out.close()
        return self._output

    def dump_stacks(self, timeout_s: float = 15.0) -> bool:
        """Append the stacks of its threads (``py-spy dump --native``) to its output; False when py-spy
        is missing or could not trace it (no ptrace permission, already gone)."""
        py_spy = shutil.which("py-spy", path=str(BIN)) or shutil.which("py-spy")
        if py_spy is None or self.p.poll() is not None:
            return False
        try:
            dump = subprocess.run(
                [py_spy, "dump", "--native", "--pid", str(self.p.pid)],
                capture_output=True,
                timeout=timeout_s,
                check=False,
            )
        except (OSError, subprocess.TimeoutExpired):
            return False
        text = f"\n{_DUMP_HEADING} ({self.name}, py-spy dump --native):\n"
        # At the end of the log: the file description is the process's own, which is blocked or gone.
        with open(self._out.fileno(), "ab", closefd=False) as log:
            log.write(text.encode() + dump.stdout + dump.stderr)
        return dump.returncode == 0

    @property
    def stop_s(self) -> float | None:
        """Seconds from the first signal to the exit (None: not signalled, or not yet seen to exit)."""
        if self.signalled_at is None or self.exit_seen_at is None:
            return None
        return self.exit_seen_at - self.signalled_at

    def stack_report(self) -> str:
        """Its output from the first stack report on (faulthandler's report of a slow teardown, armed
        by :func:`cnc_ros.process.bound_the_teardown`, or the dump taken before SIGKILL); '' if none."""
        text = self.output()
        starts = [i for i in (text.find("Timeout ("), text.find(_DUMP_HEADING)) if i >= 0]
        return text[min(starts) :] if starts else ""

    def tail(self, lines: int = 15) -> str:
        """The last ``lines`` lines of its output."""
        return "\n".join(self.output().splitlines()[-lines:])


def _wait_readable_pidfd(pid: int, timeout_s: float) -> None:
    """Block until process ``pid`` has exited or ``timeout_s`` passed (Linux pidfd; returns at once
    where there is none, or when the process is already reaped)."""
    try:
        fd = os.pidfd_open(pid)
    except (AttributeError, OSError):
        return
    try:
        select.select([fd], [], [], timeout_s)
    finally:
        os.close(fd)


def _signal_and_wait(procs: Sequence[NodeProcess], sig: int, grace_s: float) -> None:
    for proc in procs:
        proc.send_signal(sig)
    deadline = time.monotonic() + grace_s
    for proc in procs:
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(timeout=max(0.0, deadline - time.monotonic()))


def stop_processes(
    groups: Sequence[Sequence[NodeProcess]],
    *,
    first_signal: int = signal.SIGINT,
    grace_s: float = 10.0,
    term_grace_s: float = TERM_GRACE_S,
    kill_grace_s: float = KILL_GRACE_S,
) -> None:
    """Stop every process: ``first_signal`` to each group in turn (all of a group at once, each group
    given ``grace_s`` to exit), then SIGTERM and SIGKILL to those still running."""
    for group in groups:
        _signal_and_wait(group, first_signal, grace_s)
    for sig, grace in ((signal.SIGTERM, term_grace_s), (signal.SIGKILL, kill_grace_s)):
        left = [p for group in groups for p in group if p.poll() is None]
        if not left:
            break
        if sig == signal.SIGKILL:
            for p in left:
                p.dump_stacks()
        _signal_and_wait(left, sig, grace)


def stop_processes_within(
    groups: Sequence[Sequence[NodeProcess]],
    kill_after_s: float,
    *,
    may_kill: Callable[[NodeProcess], bool] = lambda proc: True,
    next_after_s: float = 0.25,
    grace_s: float = 10.0,
    poll_s: float = 0.01,
) -> list[NodeProcess]:
    """Stop every process in bounded time (a failing run); return those it had to SIGKILL.

    SIGINT to each group in turn: the next group once this one has exited, or ``next_after_s`` after
    its signal. ``kill_after_s`` after the first SIGINT every group has had its SIGINT, and a process
    still running is SIGKILLed as soon as ``may_kill(proc)`` holds (what it owes is done: a recorder's
    file is closed), ``grace_s`` after its own SIGINT in any case. No SIGTERM between: a process still
    running then is in native code (its DDS teardown), which SIGTERM does not reach either.
    """
    pending = [list(g) for g in groups]
    killed_at: dict[NodeProcess, float] = {}
    started = group_at = time.monotonic()
    group: list[NodeProcess] = []
    while True:
        now = time.monotonic()
        while pending and (
            all(p.poll() is not None for p in group)
            or now - group_at >= next_after_s
            or now - started >= kill_after_s
        ):
            group, group_at = pending.pop(0), now
            for proc in group:
                if proc.signalled_at is None:  # a caller may have sent it already, as early as it could
                    proc.send_signal(signal.SIGINT)
        alive = [p for g in groups for p in g if p.poll() is None]
        if not pending and all(now - killed_at.get(p, now) >= KILL_GRACE_S for p in alive):
            return list(killed_at)  # every process gone, or SIGKILLed and past hope
        for proc in alive:
            if proc in killed_at or proc.signalled_at is None:
                continue
            due = now - proc.signalled_at >= grace_s or (now - started >= kill_after_s and may_kill(proc))
            if due and proc.send_signal(signal.SIGKILL):  # not sent: it exited meanwhile
                killed_at[proc] = now
        time.sleep(poll_s)


def spin_until(executor, condition: Callable[[], bool], timeout: float, poll_s: float = 0.05) -> bool:
    """Spin ``executor`` until ``condition()`` or ``timeout`` s; return the condition's last value."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        executor.spin_once(timeout_sec=poll_s)
    return condition()


@contextlib.contextmanager
def node_processes(
    monkeypatch, domains: Container[int]
) -> Iterator[Callable[[int, list[str]], tuple[NodeProcess, Context]]]:
    """Yield ``start(domain, args) -> (process, context)``; every process is stopped on exit."""
    procs: list[NodeProcess] = []
    contexts: list[Context] = []

    def start(domain: int, args: list[str]) -> tuple[NodeProcess, Context]:
        assert domain in domains, f"ROS_DOMAIN_ID {domain} is outside this test file's range"
        # The test's own context discovers as the node does.
        monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
        proc = NodeProcess(args, domain)
        procs.append(proc)
        ctx = Context()
        rclpy.init(context=ctx, domain_id=domain)
        contexts.append(ctx)
        return proc, ctx

    try:
        yield start
    finally:
        stop_processes([procs], grace_s=2.0)
        for ctx in contexts:
            ctx.try_shutdown()


class NodeGraph:
    """A test driver node on its own domain, and node processes started beside it (logs in ``tmp_path``)."""

    def __init__(self, domain_id: int, tmp_path: Path) -> None:
        # The driver's context discovers as the nodes do.
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        self.domain_id = domain_id
        self.tmp = tmp_path
        self.procs: list[NodeProcess] = []
        self.closed = False
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node("test_driver", context=self.context)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def start(self, executable: str, *args: str) -> NodeProcess:
        """Start ``executable --ros-args *args``, its output in ``<tmp_path>/<executable>-<n>.log``."""
        log = self.tmp / f"{executable}-{len(self.procs)}.log"
        proc = NodeProcess([find_executable(executable), "--ros-args", *args], self.domain_id, log_path=log)
        self.procs.append(proc)
        return proc

    def spin_until(self, predicate: Callable[[], bool], timeout: float = 10.0) -> bool:
        return spin_until(self.executor, predicate, timeout, poll_s=0.01)

    def call(self, srv_type, name: str, request, timeout: float = 10.0):
        """Call service ``name`` and return its response (asserting it answered within ``timeout``)."""
        client = self.node.create_client(srv_type, name)
        assert self.spin_until(client.service_is_ready, timeout), f"service {name} not available"
        future = client.call_async(request)
        assert self.spin_until(future.done, timeout), f"no answer from {name}"
        return future.result()

    def close(self) -> None:
        """Stop every process started here, then the driver node."""
        if self.closed:
            return
        self.closed = True
        stop_processes([self.procs], grace_s=5.0)
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


def domain_processes(domain_id: int) -> list[int]:
    """PIDs of processes whose environment holds this ``ROS_DOMAIN_ID`` (what a test started on it)."""
    needle = f"ROS_DOMAIN_ID={domain_id}".encode()
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            if needle in (entry / "environ").read_bytes().split(b"\0"):
                found.append(int(entry.name))
        except OSError:
            continue
    return found
