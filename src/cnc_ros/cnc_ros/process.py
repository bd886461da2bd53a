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

import atexit
import contextlib
import ctypes
import faulthandler
import functools
import os
import signal
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, NoReturn, TypeVar

import rclpy
from rclpy.signals import SignalHandlerOptions

if TYPE_CHECKING:
    from rclpy.node import Node

__all__ = [
    "DDS_PROFILE",
    "DDS_PROFILE_VARIABLE",
    "DEFAULT_DISCOVERY_RANGE",
    "PARENT_PID_VARIABLE",
    "TEARDOWN_DEADLINE_S",
    "TEARDOWN_REPORT_S",
    "TEARDOWN_SIGNAL",
    "bound_the_teardown",
    "die_with_parent",
    "end_node_process",
    "exit_at_once",
    "init_node_process",
    "init_node_process_with_stop_flag",
    "node_main",
    "use_the_shipped_dds_profile",
]

#: The discovery range of a node whose environment does not choose one.
DEFAULT_DISCOVERY_RANGE = "LOCALHOST"
#: FastDDS's defaults for the emulator's nodes (a writer's heartbeat every 100 ms, not 3 s: see the file).
DDS_PROFILE = Path(__file__).with_name("fastdds_profile.xml")
#: The variable FastDDS 2.x reads its default XML profiles from.
DDS_PROFILE_VARIABLE = "FASTRTPS_DEFAULT_PROFILES_FILE"
#: The environment variable the harness puts its own pid in: the node ends when that process dies.
PARENT_PID_VARIABLE = "CNC_PARENT_PID"
_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>
#: Seconds a node's rclpy/DDS teardown may take before it writes its threads' stacks to its log.
TEARDOWN_REPORT_S = 3.0
#: Seconds after which a node whose teardown still runs is ended by :data:`TEARDOWN_SIGNAL` (less than
#: the runner's SIGINT grace, so that it ends itself before it is called deaf).
TEARDOWN_DEADLINE_S = 6.0
#: The signal that ends a teardown past its deadline (default action: the process terminates).
TEARDOWN_SIGNAL = signal.SIGALRM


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
    use_the_shipped_dds_profile()
    rclpy.init(args=args, signal_handler_options=signal_handler_options)


def init_node_process_with_stop_flag(args: Sequence[str] | None = None) -> list[int]:
    """:func:`init_node_process` without rclpy's signal handlers: SIGINT and SIGTERM append their number
    to the list returned, and the process stops when it sees it non-empty.

    For a process that must still take what is queued after the signal (the recorder; every node
    composed into one process): rclpy's handlers shut the context down at the signal, and nothing
    could be taken any more.
    """
    init_node_process(args, signal_handler_options=SignalHandlerOptions.NO)
    received: list[int] = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda signum, _frame: received.append(signum))
    return received


def use_the_shipped_dds_profile() -> None:
    """Point FastDDS at :data:`DDS_PROFILE` unless the environment names a profile file of its own.

    Every participant of a graph should use it (the nodes, and the runner's own: its announcements
    match the recorder's and the plant's too). FastDDS reads the file when the process makes its first
    participant, so call this before that.
    """
    os.environ.setdefault(DDS_PROFILE_VARIABLE, str(DDS_PROFILE))


def bound_the_teardown(report_s: float = TEARDOWN_REPORT_S, deadline_s: float = TEARDOWN_DEADLINE_S) -> None:
    """Bound the teardown that follows (``destroy_node``, ``rclpy.shutdown``, the exit) in time.

    Should the process still be alive ``report_s`` later, faulthandler writes the Python stack of every
    thread to stderr; ``deadline_s`` after the call the kernel ends it with :data:`TEARDOWN_SIGNAL`
    (its default action, so exit status ``-SIGALRM``). Neither needs the GIL: faulthandler writes from
    a C thread of its own, and the signal's default action is the kernel's. Both are needed because
    FastDDS 2.14 can livelock in the participant's deletion (``DomainParticipant::set_listener``
    busy-waits for a discovery callback that waits for the lock the busy wait keeps taking; caught by
    py-spy and gdb in a servo here, spinning for 20 min; eProsima/Fast-DDS#6513): the main thread holds
    the GIL in native code, deaf to SIGINT (Python's handler runs between bytecodes) and to SIGTERM
    (rclpy's handler only wakes wait sets). Call it after everything the node owes is written (the
    recorder closes its MCAP first): all a deadline can cut short is the DDS goodbye to its peers.
    Nothing happens when the process exits in time.
    """
    faulthandler.dump_traceback_later(report_s, exit=False)
    signal.signal(TEARDOWN_SIGNAL, signal.SIG_DFL)
    signal.setitimer(signal.ITIMER_REAL, deadline_s)


def end_node_process(node: Node | None, bounded: bool = True) -> None:
    """A node process's last step: bound the teardown (:func:`bound_the_teardown`; not when ``bounded``
    is false, as in a caller's process), destroy ``node`` (None: it was never built) and shut rclpy
    down, whatever state a fault or a signal left it in."""
    if node is not None:
        if bounded:
            bound_the_teardown()
        node.destroy_node()
    rclpy.try_shutdown()


def exit_at_once(code: int) -> NoReturn:
    """End the process with ``code`` now that rclpy is shut down: the atexit functions run (rclpy's
    logging shutdown among them) and the standard streams are flushed, but the interpreter's
    finalization (the collection and teardown of numpy, scipy, control and rclpy's modules) is skipped.
    It took 0.3-0.7 s of each node's exit here, and the runner stops its nodes one after another."""
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    os._exit(code)


MainT = TypeVar("MainT", bound=Callable[..., int])


def node_main(main: MainT) -> MainT:
    """Decorate a node's ``main(args=None) -> int``: run as a console script (``args`` None), the process
    ends through :func:`exit_at_once` with the code ``main`` returns; called with arguments (a test, a
    runner in the same process) it returns the code."""

    @functools.wraps(main)
    def wrapper(args=None):
        code = main(args)
        if args is None:
            exit_at_once(code)
        return code

    return wrapper  # type: ignore[return-value]
