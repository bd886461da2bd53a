"""The start of every node process: crash stacks on, DDS discovery on this host unless chosen, rclpy up.

ROS 2 Jazzy discovers peers on the whole subnet unless ``ROS_AUTOMATIC_DISCOVERY_RANGE`` says otherwise:
a node started by hand on a laboratory network would announce itself to, and accept commands from,
every machine there. An emulator has no reason to be reachable from elsewhere by default, so a node
whose environment leaves the variable unset keeps discovery on the local host (``LOCALHOST``), as the
runner and the tests already do. Choosing ``SUBNET`` (or ``OFF`` with ``ROS_STATIC_PEERS``) in the
environment is the opt-in; the README's "Network" section says what that exposes.

A node started by the harness (``cnc run``, the tests) is handed its parent's pid in
:data:`PARENT_PID_VARIABLE` and asks Linux for a SIGTERM when that parent dies
(``prctl(PR_SET_PDEATHSIG)``): a runner killed outright (SIGKILL, a crash, an OOM kill) cannot stop its
nodes, and they would run on as orphans on the runner's domain. It is done here, in the child, before
rclpy starts its threads, rather than in a ``preexec_fn`` between fork and exec of a runner that holds
DDS threads.
"""

from __future__ import annotations

import ctypes
import faulthandler
import os
import signal
import sys
from collections.abc import Sequence

import rclpy
from rclpy.signals import SignalHandlerOptions

__all__ = [
    "DEFAULT_DISCOVERY_RANGE",
    "PARENT_PID_VARIABLE",
    "TEARDOWN_REPORT_S",
    "die_with_parent",
    "init_node_process",
    "report_a_slow_teardown",
]

#: The discovery range of a node whose environment does not choose one.
DEFAULT_DISCOVERY_RANGE = "LOCALHOST"
#: The environment variable the harness puts its own pid in: the node ends when that process dies.
PARENT_PID_VARIABLE = "CNC_PARENT_PID"
_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>
#: Seconds a node's rclpy/DDS teardown may take before it writes its threads' stacks to its log.
TEARDOWN_REPORT_S = 3.0


def die_with_parent() -> bool:
    """SIGTERM this process when the process named by :data:`PARENT_PID_VARIABLE` dies (Linux).

    Returns False when the variable is unset (a node started by hand) or the platform has no prctl.
    Exits at once (status 1, one line) when that parent is already gone.
    """
    wanted = os.environ.get(PARENT_PID_VARIABLE, "")
    if not wanted.isdigit() or not sys.platform.startswith("linux"):
        return False
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0) != 0:
        return False
    if os.getppid() != int(wanted):  # the parent died before the request: nobody will signal
        print(f"parent process {wanted} is gone: not starting", file=sys.stderr)
        sys.exit(1)
    return True


def init_node_process(
    args: Sequence[str] | None = None,
    signal_handler_options: SignalHandlerOptions = SignalHandlerOptions.ALL,
) -> None:
    """Enable faulthandler, default the discovery range to the local host, and ``rclpy.init``.

    Parameters
    ----------
    args
        The process's command line (``--ros-args`` ...), as ``rclpy.init`` takes it.
    signal_handler_options
        rclpy's signal handling (the recorder handles its own signals).
    """
    faulthandler.enable()  # a crash in rclpy/FastDDS leaves the Python stack in the node's log
    die_with_parent()
    # rcl reads the variable when it initialises, from the process environment that putenv changes.
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", DEFAULT_DISCOVERY_RANGE)
    rclpy.init(args=args, signal_handler_options=signal_handler_options)


def report_a_slow_teardown(seconds: float = TEARDOWN_REPORT_S) -> None:
    """Arm a report for the teardown that follows (``destroy_node``, ``rclpy.shutdown``, the exit).

    Should the process still be alive ``seconds`` later, faulthandler writes the Python stack of every
    thread to stderr. It does so from a C thread of its own, without the GIL, so the report comes also
    when the main thread is blocked in DDS's native teardown: the state in which a node ignores SIGINT
    (Python's handler runs only between bytecodes of the main thread) and SIGTERM (rclpy's handler only
    wakes wait sets). Nothing is written when the process exits in time.
    """
    faulthandler.dump_traceback_later(seconds, exit=False)
