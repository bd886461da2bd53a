"""Test harness for topic-level tests of the lockstep nodes (plant, servo): node processes in their own
process groups on a given ROS domain, private rclpy contexts, all torn down at the end.

Shared by the node tests of drive_plant_sim and axis_servo (which depends on this package).
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import time
from collections.abc import Callable, Container, Iterator

import rclpy
from rclpy.context import Context


class NodeProcess:
    """A node subprocess in its own process group; :meth:`stop` signals the whole group."""

    def __init__(self, args: list[str], domain: int) -> None:
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
        self.p = subprocess.Popen(
            args, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True
        )

    def stop(self, sig: int = signal.SIGINT, timeout: float = 5.0) -> tuple[int, str]:
        """Send ``sig`` to the group, wait up to ``timeout`` (then SIGKILL); return exit code and output."""
        if self.p.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.p.pid, sig)
        try:
            out, _ = self.p.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            os.killpg(self.p.pid, signal.SIGKILL)
            out, _ = self.p.communicate()
        return self.p.returncode, out


@contextlib.contextmanager
def node_processes(
    monkeypatch, domains: Container[int]
) -> Iterator[Callable[[int, list[str]], tuple[NodeProcess, Context]]]:
    """Yield ``start(domain, args) -> (process, context)``; every process is killed on exit."""
    procs: list[NodeProcess] = []
    contexts: list[Context] = []

    def start(domain: int, args: list[str]) -> tuple[NodeProcess, Context]:
        assert domain in domains, f"ROS_DOMAIN_ID {domain} is outside this test file's range"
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
        for proc in procs:
            proc.stop(signal.SIGKILL, timeout=2.0)
        for ctx in contexts:
            ctx.try_shutdown()


def spin_until(executor, condition: Callable[[], bool], timeout: float) -> bool:
    """Spin ``executor`` until ``condition()`` or ``timeout`` s; return the condition's last value."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        executor.spin_once(timeout_sec=0.05)
    return condition()
