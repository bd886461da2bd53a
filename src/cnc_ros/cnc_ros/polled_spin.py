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
from typing import Any

import rclpy
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.subscription import Subscription

__all__ = ["spin_polled", "take_all", "take_queued"]


def take_queued(subscription: Subscription, deliver: Callable[[Any], None] | None = None) -> int:
    """Take every message queued on ``subscription``, in order, and hand each to ``deliver``.

    The one take-all loop of the graph (the lockstep wait set, this polling loop and the recorder's
    drain all take through it): rclpy's executor takes one message per wake-up, so a node that falls
    behind by a burst would pay one wait-set rebuild per message.

    Parameters
    ----------
    subscription
        Any rclpy subscription; a raw one yields the serialized bytes.
    deliver
        Called with each message; the subscription's own callback when None.

    Returns
    -------
    int
        Number of messages taken (0 when none was queued).
    """
    handle = subscription.handle
    if deliver is None:
        deliver = subscription.callback
    msg_type, raw = subscription.msg_type, subscription.raw
    taken = 0
    with handle:  # held for the whole batch: one acquire per batch, not per message
        take = handle.take_message
        while True:
            item = take(msg_type, raw)
            if item is None:
                return taken
            deliver(item[0])
            taken += 1


def take_all(node: Node) -> int:
    """Take every queued message of every subscription of ``node`` into its callback; return the count."""
    return sum(take_queued(sub) for sub in list(node.subscriptions))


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
