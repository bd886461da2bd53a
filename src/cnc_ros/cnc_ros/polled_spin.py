"""A polling loop for the nodes off the lockstep's critical path (interpolator, monitor, recorder).

An executor wakes once per message: at about 2000 ticks/s with ten messages a tick, the wake-ups of
the nodes that only need to keep up, not to answer at once, cost more CPU than their work and take it
from the plant and servos on a two-core machine. Here such a node wakes every ``period_s`` and takes
every queued message of each of its subscriptions into that subscription's own callback. Its executor
(timers, services, parameter requests) runs only every ``executor_period_s``: one zero-timeout
``spin_once`` of rclpy's executor costs about 0.3 ms (it rebuilds its wait set from every entity of
the node), as much as a servo's whole tick. The node class is unchanged: it runs as well under
``rclpy.spin(node)``. Nothing is lost while the reader history (the subscription's QoS depth) holds
what arrives in one period.
"""

from __future__ import annotations

import gc
import time
from collections.abc import Callable

import rclpy
from rclpy.executors import Executor
from rclpy.node import Node


def take_all(node: Node) -> int:
    """Take every queued message of every subscription of ``node`` into its callback; return the count."""
    taken_total = 0
    for sub in list(node.subscriptions):
        with sub.handle:
            take = sub.handle.take_message
            msg_type, raw, callback = sub.msg_type, sub.raw, sub.callback
            while True:
                taken = take(msg_type, raw)
                if taken is None:
                    break
                callback(taken[0])
                taken_total += 1
    return taken_total


def spin_polled(
    node: Node,
    executor: Executor,
    period_s: float,
    stop: Callable[[], bool] = lambda: False,
    executor_period_s: float = 0.1,
    executor_callbacks: int = 3,
) -> None:
    """Poll ``node``'s subscriptions every ``period_s`` until the context shuts down or ``stop()``.

    Every ``executor_period_s`` the executor runs up to ``executor_callbacks`` ready callbacks (timers,
    services): a service answers within about ``executor_period_s``.
    """
    context = node.context
    # As cnc_ros.lockstep: what exists now lives for the whole run; keep the collector off it.
    gc.collect()
    gc.freeze()
    next_wake = next_executor = time.monotonic()
    while not stop() and rclpy.ok(context=context):
        take_all(node)
        now = time.monotonic()
        if now >= next_executor:
            if not rclpy.ok(context=context):  # shut down (a signal) while taking
                break
            for _ in range(executor_callbacks):
                executor.spin_once(timeout_sec=0.0)
            next_executor = now + executor_period_s
        next_wake += period_s
        delay = next_wake - time.monotonic()
        if delay > 0.0:
            time.sleep(delay)
        else:
            next_wake = time.monotonic()  # behind: do not try to catch up with a burst of empty polls
