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
import sys
import time
from collections.abc import Callable
from typing import Any, TypeVar

import rclpy
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.subscription import Subscription

from cnc_ros.process import end_node_process

__all__ = ["POLL_BATCH", "run_polled_node", "spin_polled", "spin_ready_callbacks", "take_all", "take_queued"]

NodeT = TypeVar("NodeT", bound=Node)


def take_queued(
    subscription: Subscription, deliver: Callable[[Any], None] | None = None, limit: int | None = None
) -> int:
    """Take every message queued on ``subscription`` (at most ``limit``), in order, and hand each to
    ``deliver``.

    The one take-all loop of the graph (the lockstep wait set, this polling loop and the recorder's
    drain all take through it): rclpy's executor takes one message per wake-up, so a node that falls
    behind by a burst would pay one wait-set rebuild per message.

    Parameters
    ----------
    subscription
        Any rclpy subscription; a raw one yields the serialized bytes.
    deliver
        Called with each message; the subscription's own callback when None.
    limit
        Take at most this many (None: until none is queued).

    Returns
    -------
    int
        Number of messages taken (0 when none was queued; ``limit`` when more may be).
    """
    handle = subscription.handle
    if deliver is None:
        deliver = subscription.callback
    msg_type, raw = subscription.msg_type, subscription.raw
    taken = 0
    with handle:  # held for the whole batch: one acquire per batch, not per message
        take = handle.take_message
        while limit is None or taken < limit:
            item = take(msg_type, raw)
            if item is None:
                return taken
            deliver(item[0])
            taken += 1
    return taken


def take_all(node: Node) -> int:
    """Take every queued message of every subscription of ``node`` into its callback; return the count."""
    return sum(take_queued(sub) for sub in list(node.subscriptions))


#: Messages :func:`spin_polled` takes of one subscription before it looks again whether to stop: a
#: monitor far behind held a backlog of thousands of ticks and took 1.65 s to stop on SIGINT.
POLL_BATCH = 200


def spin_ready_callbacks(executor: Executor, context, callbacks: int) -> bool:
    """Run up to ``callbacks`` ready executor callbacks; False once the context is shut down.

    rclpy's signal handler shuts the context down from its own thread at any moment, also between two
    of these spins (or inside one): the next rcl call then fails with ``RCLError`` ("the given context
    is not valid"). With the context gone that is the end of the run, not a failure.
    """
    for _ in range(callbacks):
        if not rclpy.ok(context=context):
            return False
        try:
            executor.spin_once(timeout_sec=0.0)
        except _rclpy.RCLError:
            if rclpy.ok(context=context):
                raise
            return False
    return True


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
        taken = [take_queued(sub, limit=POLL_BATCH) for sub in list(node.subscriptions)]
        behind = POLL_BATCH in taken  # more may be queued: take it without a sleep
        now = time.monotonic()
        if now >= next_executor:
            if not spin_ready_callbacks(executor, context, executor_callbacks):
                break
            next_executor = now + executor_period_s
        next_wake += period_s
        delay = next_wake - time.monotonic()
        if behind:
            next_wake = time.monotonic()
        elif delay > 0.0:
            time.sleep(delay)
        else:
            next_wake = time.monotonic()  # behind: do not try to catch up with a burst of empty polls


def run_polled_node(
    name: str,
    make_node: Callable[[], NodeT],
    period_s: float,
    refusals: tuple[type[Exception], ...],
    *,
    stop: Callable[[], bool] = lambda: False,
    finish: Callable[[NodeT], None] | None = None,
    teardown: Callable[[NodeT], None] | None = None,
) -> int:
    """The ``main`` of a polled node: build it, spin it with :func:`spin_polled`, take it down.

    rclpy must be initialised (:func:`cnc_ros.process.init_node_process`: each node chooses its signal
    handling). A shutdown or Ctrl-C ends the spin quietly; an error of ``refusals``, while building or
    running the node, is one line ``<name>: <error>`` on stderr and exit code 2; any other error
    propagates.

    Parameters
    ----------
    name
        The executable's name, first on its error line.
    make_node
        Builds the node.
    period_s, stop
        As for :func:`spin_polled`.
    finish
        Called with the node when the spin ended by ``stop()`` or shutdown (not on Ctrl-C or an error).
    teardown
        Called with the node, if it was built, before it is destroyed, whatever ended the spin.

    Returns
    -------
    int
        The exit code: 0, or 2 after a refusal.
    """
    node = None
    try:
        node = make_node()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        spin_polled(node, executor, period_s, stop=stop)
        if finish is not None:
            finish(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except refusals as exc:
        print(f"{name}: {exc}", file=sys.stderr)
        return 2
    finally:
        if node is not None and teardown is not None:
            teardown(node)
        end_node_process(node)
    return 0
