"""The plant's process: ``plant --ros-args ...`` (``ros2 run drive_plant_sim plant``).

:func:`main` starts the node (:mod:`drive_plant_sim.plant_node`), configures and activates it when
``autostart`` is on, and runs it: in lockstep the fast loop of :mod:`cnc_ros.lockstep` (the ticks, the
recorder's hold, the peer timeout), on the wall clock a plain executor. Exit codes: 0, 2 (bad parameters,
one line on stderr), 3 (fault).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence

from rclpy.executors import ExternalShutdownException
from rclpy.lifecycle import TransitionCallbackReturn

from cnc_ros.diagnostics import DiagnosticStatus
from cnc_ros.lockstep import LockstepShutdown, LockstepWaitSet
from cnc_ros.process import end_node_process, init_node_process, node_main
from drive_plant_sim.plant_node import EXIT_FAULT, PlantNode

__all__ = ["main", "run_lockstep", "run_wall_clock", "start_lifecycle"]


def start_lifecycle(node: PlantNode) -> str | None:
    """``autostart``: configure and activate the node now; why it failed, or None."""
    for name, trigger in (("configure", node.trigger_configure), ("activate", node.trigger_activate)):
        if trigger() != TransitionCallbackReturn.SUCCESS:
            return node.lifecycle_error or f"lifecycle transition {name} failed"
    return None


def _wait_for_the_recorder(node: PlantNode, loop: LockstepWaitSet) -> None:
    """Until the recorder has caught up with the held tick or is given up (it stood still), or the run
    ended meanwhile (a lifecycle shutdown, a fault)."""
    recorder, book, tick = node.recorder, node.book, node.book.tick
    recorder.waits += 1
    done = lambda: not recorder.holds_back(tick) or book.finished or node.fault is not None  # noqa: E731
    while not loop.spin_until(done, 0.5):
        if reason := recorder.silent():
            node.get_logger().warn(reason)
            node.publish_diagnostic(DiagnosticStatus.WARN, reason, {"tick": str(tick)}, "plant/recorder")


def run_lockstep(node: PlantNode, loop: LockstepWaitSet | None = None) -> int:
    """The fast loop (lockstep mode): returns the exit code.

    ``loop`` is the wait set to dispatch with: one over the plant's own inputs when None, or the
    composed process's (:class:`cnc_ros.composition.ComposedWaitSet`), whose dispatches run the other
    nodes' callbacks too.
    """
    book = node.book
    if loop is None:
        loop = LockstepWaitSet(node, [*node.command_subs, node.progress_sub])
    with loop:
        if not _started(node, loop):
            return EXIT_FAULT
        while not book.finished:
            if node.tick_held:
                _wait_for_the_recorder(node, loop)
                if not book.finished and node.fault is None:
                    node.publish_held_tick()
                node.tick_held = False
                continue
            woken = loop.spin_until(lambda p=book.progress(): book.progress() != p, book.wait_s())  # noqa: B008
            if not woken and (reason := book.overdue()):
                node.set_fault(reason)
                loop.dispatch(0.2)  # let the diagnostic go out
                return EXIT_FAULT
        _idle(loop)


def _started(node: PlantNode, loop: LockstepWaitSet, poll_s: float = 0.02) -> bool:
    """Wait at the start gate (polled every ``poll_s``) and start the run; False after a fault."""
    loop.spin_until(lambda: node.ready_to_start() or node.fault is not None, None, poll_s=poll_s)
    if node.fault:
        return False
    node.start()
    return True


def _idle(loop: LockstepWaitSet) -> None:
    """Run over: services and parameters still answered, until shut down."""
    while True:
        loop.dispatch(1.0)


def run_wall_clock(node: PlantNode, start_poll_s: float = 0.02) -> int:
    """Wall-clock mode: the start gate polled every ``start_poll_s``, then one tick per sample period on
    a fixed grid of the monotonic clock, each applying the newest commands (a silent servo: hold; the
    watchdog: amplifiers off); returns the exit code.

    The waits between ticks are the lockstep loop's one reused wait set (the commands taken as they
    come, services and parameters answered), not an executor's timer: ``rclpy.spin_once`` over a 1 kHz
    timer cost the plant 0.88 ms of CPU a tick here, nearly a core, and with the servos, monitor and
    recorder the two cores were full, so that 2 276 of the circle's 3 200 ticks missed their command.
    A tick that comes late runs at once; the periods it overran are skipped, as an rcl timer skips them.
    """
    book, period_ns = node.book, node.period_ns
    with LockstepWaitSet(node, [*node.command_subs, node.progress_sub]) as loop:
        if not _started(node, loop, start_poll_s):
            return EXIT_FAULT
        due_ns = time.perf_counter_ns()
        while not book.finished and node.fault is None:
            now_ns = time.perf_counter_ns()
            if now_ns < due_ns:
                loop.dispatch((due_ns - now_ns) * 1e-9)
                continue
            due_ns += period_ns * (1 + (now_ns - due_ns) // period_ns)
            if not book.on_timer(now_ns):
                node.publish_tick()  # tick 0
            elif reason := book.overdue():
                node.set_fault(reason)
            else:
                node.advance()
        if node.fault:
            loop.dispatch(0.2)  # the fault's /diagnostics get the time to go out
            return EXIT_FAULT
        _idle(loop)


def _stopped_on_the_wall_clock(node: PlantNode) -> None:
    """A signal mid-run on the wall clock: the ticks end at this one, the amplifiers go off, and the log
    says how long each axis' commands had been silent (a runner that stops the graph for a dead servo
    can come before the command watchdog)."""
    if node.fault is None and node.machine.plant is not None and node.machine.enable.amplifiers_enabled:
        node.machine.shutdown()
        ages = node.book.command_ages(time.perf_counter_ns())
        node.get_logger().warn(f"amplifiers disabled at tick {node.book.tick} (stop): {ages}")


@node_main
def main(args: Sequence[str] | None = None) -> int:
    """``plant --ros-args ...``: exit code 0, 2 (bad parameters, one line on stderr) or 3 (fault)."""
    init_node_process(args)
    code, node = 0, None
    try:
        node = PlantNode()
        if node.autostart and (problem := start_lifecycle(node)):
            raise ValueError(problem)
        code = run_lockstep(node) if node.clock_mode == "lockstep" else run_wall_clock(node)
    except (KeyboardInterrupt, ExternalShutdownException, LockstepShutdown):
        code = EXIT_FAULT if node is not None and node.fault else 0
    except ValueError as exc:
        print(f"plant: {exc}", file=sys.stderr)
        code = 2
    finally:
        if node is not None and node.clock_mode == "wall" and node.book.started and not node.book.finished:
            _stopped_on_the_wall_clock(node)
            node.report_wall(time.perf_counter() - node.run_started_s)
        end_node_process(node)
    return code


if __name__ == "__main__":
    sys.exit(main())
