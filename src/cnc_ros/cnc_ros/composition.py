"""Nodes composed into one process, on one thread: the loop of a component container for the lockstep.

A ROS 2 component container loads several nodes into one process and spins them on one executor. An
rclpy executor wakes once per message and rebuilds its wait set from every entity of every node each
time (about 0.3 ms for one node here), which in a lockstep of ten messages a tick would cost more than
the graph's whole work. :class:`ComposedWaitSet` is :class:`cnc_ros.lockstep.LockstepWaitSet` over
every node of the process instead of one: one rcl wait watches every subscription and service of every
node; every message ready is taken into its subscription's callback; the executor, holding every node,
runs the timers every ``executor_period_s`` and a service as soon as its request is there. The nodes'
classes are unchanged.

The messages between the composed nodes still go through the middleware (FastDDS delivers between the
writers and readers of one participant without the network), so a recording, ``ros2 topic echo`` or a
node of another process sees the same graph. A service of one composed node called by another from
inside a callback (the plant telling the servos the amplifiers went off, a servo's trip disabling
them) is called directly (:func:`cnc_ros.lockstep.serve_in_process`): its answer would otherwise wait
for the thread that is to give it.

The process stops on ``stop()`` (the container's own SIGINT and SIGTERM handlers set it: rclpy's would
shut the context down at once, and the recorder could not take what is still queued), which a wait
sees within ``max_wait_s``.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.service import Service
from rclpy.subscription import Subscription

from cnc_ros.lockstep import LockstepShutdown, LockstepWaitSet, serve_in_process

__all__ = ["ComposedWaitSet"]


class ComposedWaitSet(LockstepWaitSet):
    """One wait set over every subscription and service of ``nodes`` (see the module docstring).

    Parameters
    ----------
    nodes
        The nodes of the process, all of one context. Subscriptions they create later (the recorder's,
        as publishers appear) are watched from the next wait on.
    stop
        True once the process is to stop: the next wait raises :class:`~cnc_ros.lockstep.LockstepShutdown`.
    executor_period_s
        Seconds between two runs of the executor's ready timers (at most ``executor_callbacks`` each).
    max_wait_s
        Longest wait, so that ``stop()`` is seen within it.
    """

    def __init__(
        self,
        nodes: Sequence[Node],
        stop: Callable[[], bool],
        executor_period_s: float = 0.02,
        executor_callbacks: int = 2,
        max_wait_s: float = 0.05,
    ) -> None:
        self.nodes = list(nodes)
        executor = SingleThreadedExecutor(context=self.nodes[0].context)
        for node in self.nodes:
            executor.add_node(node)
        serve_in_process(self.nodes)
        super().__init__(self.nodes[0], [], executor, executor_every=0)
        self._stop = stop
        self.executor_period_s = executor_period_s
        self.executor_callbacks = executor_callbacks
        self.max_wait_s = max_wait_s
        self._next_executor = time.monotonic()
        self._watched: tuple[list[Subscription], list[Service]] | None = None

    def close(self) -> None:
        serve_in_process(self.nodes, served=False)
        super().close()

    def watched(self) -> tuple[list[Subscription], list[Service]]:
        # Gathered anew after the executor ran: a node creates subscriptions in its timers (the
        # recorder, as publishers appear) and services, never in a message's callback.
        if self._watched is None:
            subscriptions = [s for node in self.nodes for s in node.subscriptions]
            self._watched = subscriptions, [s for node in self.nodes for s in node.services]
        return self._watched

    def spin_executor(self, callbacks: int = 5) -> None:
        try:
            super().spin_executor(callbacks)
        finally:
            self._watched = None

    def _check_context(self) -> None:
        super()._check_context()
        if self._stop():
            raise LockstepShutdown("stop requested")

    def dispatch(self, timeout_s: float | None) -> int:
        wait_s = self.max_wait_s if timeout_s is None else min(timeout_s, self.max_wait_s)
        taken = super().dispatch(wait_s)
        now = time.monotonic()
        if now >= self._next_executor:
            self.spin_executor(self.executor_callbacks)
            self._next_executor = now + self.executor_period_s
        return taken
