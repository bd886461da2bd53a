"""Test harness for topic-level tests of the nodes: a driver node on its own ROS domain, and node
processes started in their own process groups with the same environment, all killed on close.

Shared by the node tests of cnc_interpolator and contour_monitor (which depends on this package).
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import rclpy
import rclpy.executors

#: Where the node executables are: beside this Python (the .venv).
BIN = Path(sys.executable).parent


class NodeGraph:
    """A test node on its own domain plus node processes started with the same environment."""

    def __init__(self, domain_id: int, tmp_path: Path) -> None:
        self.env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        self.tmp = tmp_path
        self.procs: list[subprocess.Popen] = []
        self.closed = False
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node("test_driver", context=self.context)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def start(self, executable: str, *args: str) -> subprocess.Popen:
        log = open(self.tmp / f"{executable}-{len(self.procs)}.log", "w")  # noqa: SIM115
        p = subprocess.Popen(
            [str(BIN / executable), "--ros-args", *args],
            env=self.env,
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        self.procs.append(p)
        return p

    def spin_until(self, predicate, timeout: float = 10.0) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=0.01)
        return predicate()

    def call(self, srv_type, name: str, request, timeout: float = 10.0):
        client = self.node.create_client(srv_type, name)
        assert self.spin_until(client.service_is_ready, timeout), f"service {name} not available"
        future = client.call_async(request)
        assert self.spin_until(future.done, timeout), f"no answer from {name}"
        return future.result()

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        for p in self.procs:
            if p.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(p.pid, signal.SIGKILL)
            p.wait(timeout=5)
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)
