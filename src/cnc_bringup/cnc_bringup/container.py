"""``composed_graph --ros-args --params-file P``: every node of the graph in one process, on one thread.

What a ROS 2 component container (``component_container``) does for C++ components, for this graph:
the recorder, the monitor, the interpolator, one servo per axis of the plant's machine and the plant,
each the same node class as in its own process, with the same names, namespaces, parameters and
topics, spun by one loop (:class:`cnc_ros.composition.ComposedWaitSet`) that runs the plant's lockstep
(:func:`drive_plant_sim.plant_process.run_lockstep`). `cnc run --compose` starts it instead of the
five kinds of process; ``ros2 run cnc_bringup composed_graph --ros-args --params-file nodes.yaml`` starts it
by hand. The lockstep only: on the wall clock each node must own its thread, and a composed wall-clock
graph is refused.

Exit codes, as the plant's: 0 (stopped by SIGINT or SIGTERM after or during the run), 2 (a node refused
its parameters or program: one line ``composed_graph: <node>: <reason>``), 3 (a node faulted: one line
naming it). On any exit the recorder first takes what is queued and closes its file.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from typing import Any

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from axis_servo.servo_node import ServoNode
from cnc_interpolator.interpolator_node import ProgramError, make_interpolator
from cnc_ros.composition import ComposedWaitSet
from cnc_ros.lockstep import LockstepShutdown
from cnc_ros.parameters import ParameterError
from cnc_ros.process import bound_the_teardown, init_node_process_with_stop_flag, node_main
from contour_monitor.monitor_node import MonitorNode, report_cost
from contour_monitor.recorder_node import RecorderNode, finish_recording
from drive_plant_sim.plant_node import EXIT_FAULT, PlantNode
from drive_plant_sim.plant_process import run_lockstep, start_lifecycle

from .node_parameters import servo_namespace

__all__ = ["EXIT_USAGE", "main"]

#: Exit code of a node that refused its parameters or its program.
EXIT_USAGE = 2
#: What a node's construction may refuse with: a parameter, the program, the output file.
_REFUSALS = (ParameterError, ProgramError, ValueError, OSError)


class _RefusedError(Exception):
    """A node of the container could not be built; the message names it."""


def _build(built: list[Node], name: str, make: Callable[..., Node], **kwargs: Any) -> Node:
    """``make(**kwargs)``, appended to ``built`` (what the process destroys at its end); a refusal as
    :class:`_RefusedError` naming the node."""
    try:
        node = make(**kwargs)
    except _REFUSALS as exc:
        raise _RefusedError(f"{name}: {exc}") from None
    built.append(node)
    return node


def _faults(plant: PlantNode | None, servos: Sequence[ServoNode]) -> list[str]:
    """Why the faulted nodes faulted, one line each."""
    found = [f"plant: {plant.fault}"] if plant is not None and plant.fault else []
    return found + [f"{servo.get_namespace()}/servo: {servo.fault}" for servo in servos if servo.fault]


@node_main
def main(args: Sequence[str] | None = None) -> int:
    """``composed_graph --ros-args ...``: exit code 0, 2 (a refusal, one line) or 3 (a fault, one line)."""
    # As the recorder's own process: after a signal, the recorder still takes what is queued.
    signalled = init_node_process_with_stop_flag(args)
    recorder: RecorderNode | None = None
    monitor: MonitorNode | None = None
    plant: PlantNode | None = None
    built: list[Node] = []  #: every node built so far, whatever refused after it
    servos: list[ServoNode] = []
    code = 0
    try:
        recorder = _build(built, "recorder", RecorderNode)
        monitor = _build(built, "monitor", MonitorNode)
        interpolator = _build(built, "interpolator", make_interpolator)
        plant = _build(built, "plant", PlantNode)
        if plant.clock_mode != "lockstep":
            raise _RefusedError("plant: clock_mode wall: a composed graph runs in lockstep only")
        for axis in plant.axes:
            ros = ["--ros-args", "-r", f"__ns:={servo_namespace(axis)}"]
            servos.append(_build(built, f"{servo_namespace(axis)}/servo", ServoNode, cli_args=ros))
        if plant.autostart and (problem := start_lifecycle(plant)):
            raise _RefusedError(f"plant: {problem}")
        stop = lambda: bool(signalled) or any(s.fault for s in servos)  # noqa: E731
        # The plant's inputs taken last in a dispatch, after the servos' commands of the same wake-up.
        nodes = [recorder, monitor, interpolator, *servos, plant]
        code = run_lockstep(plant, ComposedWaitSet(nodes, stop))
    except (KeyboardInterrupt, ExternalShutdownException, LockstepShutdown):
        code = 0
    except _RefusedError as exc:
        print(f"composed_graph: {exc}", file=sys.stderr)
        code = EXIT_USAGE
    finally:
        if faults := _faults(plant, servos):
            print(f"composed_graph: FAULT: {'; '.join(faults)}", file=sys.stderr, flush=True)
            code = EXIT_FAULT
        if recorder is not None:
            finish_recording(recorder)  # before any teardown: what is queued is the recording's end
        if monitor is not None:
            report_cost(monitor)
        bound_the_teardown()
        for node in reversed(built):
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
