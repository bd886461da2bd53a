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

import rclpy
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
        loop.spin_until(lambda: node.ready_to_start() or node.fault is not None, None, poll_s=0.02)
        if node.fault:
            return EXIT_FAULT
        node.start()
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
        # Run over: idle (services and parameters still answered) until shut down.
        while True:
            loop.dispatch(1.0)


def run_wall_clock(node: PlantNode, start_poll_s: float = 0.02) -> int:
    """A plain executor (wall-clock mode): the start gate polled every ``start_poll_s``, then a timer
    of one sample period applies the newest commands (a silent servo: hold, amplifiers off); returns the
    exit code."""
    book = node.book

    def on_tick() -> None:
        if book.finished or node.fault:
            tick_timer.cancel()
        elif not book.on_timer(time.perf_counter_ns()):
            node.publish_tick()  # tick 0
        elif reason := book.overdue():
            node.set_fault(reason)
        else:
            node.advance()

    def poll_start() -> None:
        if node.fault or node.ready_to_start():
            start_timer.cancel()
            if not node.fault:
                node.start()
                tick_timer.reset()

    tick_timer = node.create_timer(node.sample_period_s, on_tick, autostart=False)
    start_timer = node.create_timer(start_poll_s, poll_start)
    while rclpy.ok() and not node.fault:
        rclpy.spin_once(node, timeout_sec=0.1)
    time.sleep(0.2 * bool(node.fault))  # the fault's /diagnostics get the time to go out
    return EXIT_FAULT if node.fault else 0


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
            node.report_wall(time.perf_counter() - node.run_started_s)
        end_node_process(node)
    return code


if __name__ == "__main__":
    sys.exit(main())
