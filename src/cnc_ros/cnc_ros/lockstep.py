"""The fast lockstep loop: one reused rcl wait set, messages taken directly, no executor on the hot path.

Measured on the development machine (plant + two servo processes exchanging JointState every tick, no
computation): ``rclpy.spin_once`` loop 1.2x real time, ``SingleThreadedExecutor.spin`` with callbacks 1.4x,
one reused wait set with direct ``take_message`` 2.9x (the EventsExecutor hung). :class:`LockstepWaitSet`
is that third variant, packaged so that a node stays an ordinary rclpy node:

* the subscriptions to watch are registered once; :meth:`LockstepWaitSet.dispatch` waits on them (one
  ``rcl_wait``), takes every message that is ready and hands it to the subscription's own callback, so the
  node code is the same whether it runs under ``rclpy.spin(node)`` or under this loop;
* the node's services (parameter services, any ``std_srvs`` service) are in the same wait set; when one is
  ready the node's normal executor is spun with a zero timeout, so ``ros2 param set`` and services keep
  working at no cost per tick. Every ``executor_every`` dispatches the executor is also spun once anyway
  (timers, anything else); a message the executor takes goes to the same callback, so nothing is lost;
* the rclpy signal guard condition is in the wait set too: SIGINT/SIGTERM (rclpy installs handlers for
  both at ``rclpy.init``) wake the wait at once and :class:`LockstepShutdown` is raised;
* :meth:`LockstepWaitSet.spin_until` gives the peer timeout: it returns False when the condition did not
  become true within the timeout, and the caller faults naming what is missing;
* constructing it calls ``gc.freeze()``: the objects alive at that point (the node, rclpy, numpy) are
  left out of every later collection, which would otherwise stall a tick for tens of milliseconds.

This uses rclpy's internal pybind API (``rclpy.impl.implementation_singleton.rclpy_implementation``), as
``rclpy.wait_for_message`` and the executors do; signatures checked against rclpy of ROS 2 Jazzy.
"""

from __future__ import annotations

import contextlib
import gc
import time
from collections.abc import Callable, Sequence

from rclpy.client import Client
from rclpy.executors import Executor, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.service import Service
from rclpy.signals import SignalHandlerGuardCondition
from rclpy.subscription import Subscription
from std_srvs.srv import SetBool

from cnc_ros.contract import AMPLIFIERS_SERVICE, INTERPOLATOR_AMPLIFIERS_SERVICE
from cnc_ros.polled_spin import spin_ready_callbacks, take_queued

__all__ = ["AmplifierStateLink", "LockstepShutdown", "LockstepWaitSet", "call_service", "serve_in_process"]

#: The interpolator's reference: a publisher of it says an interpolator is in the graph.
REFERENCE_TOPIC = "/cnc/reference"


class LockstepShutdown(Exception):  # noqa: N818 - not an error: a request to stop
    """The context was shut down (Ctrl-C, SIGTERM, ``rclpy.shutdown``) while waiting."""


#: Signal guard conditions (and their executors) left registered at a signal's shutdown: see
#: :meth:`LockstepWaitSet.close`.
_KEPT_UNTIL_EXIT: list = []


class LockstepWaitSet:
    """One wait set over fixed subscriptions (+ the node's services), reused for every wait.

    Parameters
    ----------
    node
        The node owning the subscriptions.
    subscriptions
        Subscriptions whose messages the loop takes directly; each message is passed to
        ``subscription.callback``.
    executor
        Executor used for services and parameters (a SingleThreadedExecutor with ``node`` added when
        omitted). It is only ever spun with a zero timeout from this thread.
    executor_every
        Spin the executor once (timeout 0) every this many dispatches even when no service is ready
        (0: only when a service is ready).
    """

    def __init__(
        self,
        node: Node,
        subscriptions: Sequence[Subscription],
        executor: Executor | None = None,
        executor_every: int = 1000,
    ) -> None:
        self.node = node
        self.context = node.context
        self.subscriptions = list(subscriptions)
        if executor is None:
            executor = SingleThreadedExecutor(context=self.context)
            executor.add_node(node)
        self.executor = executor
        self.executor_every = int(executor_every)
        self._services = list(node.services)
        self._sigint_gc = SignalHandlerGuardCondition(context=self.context)
        self._wait_set, self._wait_set_size = None, (-1, -1)
        self._count = 0
        # Everything allocated so far (modules, numpy, rclpy, the node) lives for the whole run: move it
        # out of the collector's reach, so that the collections the per-tick allocations trigger scan
        # only what the loop itself allocated. A full collection of the ~130 000 objects a servo holds at
        # this point takes 33 ms on the development machine (33 ticks of stall), 0.01 ms once frozen.
        gc.collect()
        gc.freeze()

    def close(self) -> None:
        """Release the signal guard condition (the wait set itself is freed with this object).

        Not once the context is shut down (a signal, the process about to end): rclpy's signal thread may
        still be triggering the registered guard conditions, and unregistering one frees the list it
        walks (a plant died of SIGSEGV in ``unregister_sigint_guard_condition`` right after its SIGINT,
        on a CI machine). Then the guard condition, and the executor that holds another, are kept
        registered until the process ends."""
        if not self.context.ok():
            _KEPT_UNTIL_EXIT.append((self._sigint_gc, self.executor))
            return
        with contextlib.suppress(Exception):  # already gone at shutdown
            self._sigint_gc.destroy()

    def __enter__(self) -> LockstepWaitSet:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _check_context(self) -> None:
        if not self.context.ok():
            raise LockstepShutdown("context shut down")

    def watched(self) -> tuple[list[Subscription], list[Service]]:
        """The subscriptions whose messages :meth:`dispatch` takes, and the services it wakes for."""
        return self.subscriptions, self._services

    def _sized_wait_set(self, subscriptions: int, services: int):
        """The reused rcl wait set, made anew only when the number of entities watched changed."""
        if self._wait_set_size != (subscriptions, services):
            self._wait_set = _rclpy.WaitSet(subscriptions, 1, 0, 0, services, 0, self.context.handle)
            self._wait_set_size = (subscriptions, services)
        return self._wait_set

    def spin_executor(self, callbacks: int = 5) -> None:
        """Run ready executor work (services, parameters, timers): ``callbacks`` zero-timeout spins."""
        if not spin_ready_callbacks(self.executor, self.context, callbacks):
            raise LockstepShutdown("context shut down")

    def dispatch(self, timeout_s: float | None) -> int:
        """Wait up to ``timeout_s`` (None: forever) and run the callbacks of every message ready.

        Returns
        -------
        int
            Number of messages taken and dispatched (0 on timeout).

        Raises
        ------
        LockstepShutdown
            When the context is shut down (signal or ``rclpy.shutdown``).
        """
        self._check_context()
        subs, services = self.watched()
        ws = self._sized_wait_set(len(subs), len(services))
        ws.clear_entities()
        for sub in subs:
            ws.add_subscription(sub.handle)
        for srv in services:
            ws.add_service(srv.handle)
        ws.add_guard_condition(self._sigint_gc.handle)
        timeout_ns = -1 if timeout_s is None else max(0, int(timeout_s * 1e9))
        try:
            with self.context.handle:
                ws.wait(timeout_ns)
        except _rclpy.RCLError:  # the signal handler's thread shut the context down meanwhile
            self._check_context()
            raise
        self._check_context()
        taken = 0
        for index, sub in enumerate(subs):
            if ws.is_ready("subscription", index):
                taken += take_queued(sub)
        self._count += 1
        if ws.get_ready_entities("guard_condition"):  # the signal guard is the only one
            raise LockstepShutdown("signal received")
        if services and ws.get_ready_entities("service"):
            self.spin_executor()
        elif self.executor_every > 0 and self._count % self.executor_every == 0:
            self.spin_executor(1)
        return taken

    def spin_until(self, condition: Callable[[], bool], timeout_s: float | None, poll_s: float = 0.1) -> bool:
        """Dispatch until ``condition()`` is true; False when ``timeout_s`` (None: no limit) ran out first.

        ``condition`` is checked before the first wait and after every wake-up; ``poll_s`` bounds each
        wait so that conditions that do not come with a message (e.g. graph matching) are seen too.
        """
        if condition():
            return True
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        while True:
            if deadline is None:
                wait = poll_s
            else:
                remaining = deadline - time.monotonic()
                if remaining <= 0.0:
                    return condition()
                wait = min(poll_s, remaining)
            self.dispatch(wait)
            if condition():
                return True


#: The services :func:`call_service` calls directly: (context, resolved name) -> the service.
_SERVED_HERE: dict[tuple[object, str], Service] = {}


def serve_in_process(nodes: Sequence[Node], served: bool = True) -> None:
    """Let :func:`call_service` call the services of ``nodes`` directly, as a function (``served``
    false: no longer).

    For nodes composed into one process on one thread (:class:`cnc_ros.composition.ComposedWaitSet`):
    there, waiting for the answer of a service of the same process would wait for the thread that is to
    answer it. A component container's intra-process call does the same: the server's callback runs in
    the caller's thread, with the request as it is.
    """
    for node in nodes:
        for service in node.services:
            key = (node.context, service.service_name)
            if served:
                _SERVED_HERE[key] = service
            else:
                _SERVED_HERE.pop(key, None)


def call_service(client: Client, request: object, timeout_s: float) -> object | None:
    """Send ``request`` and wait for the response here, without an executor; None after ``timeout_s``.

    For a call made from inside a callback of the lockstep loop, whose next message must not go out
    before the service has acted (a servo's trip: the plant disables the amplifiers before it takes the
    command of the tick). Its own wait set holds only the client, so nothing else is taken meanwhile.
    None at once when no server is there. A service of this process (:func:`serve_in_process`) is
    called directly.
    """
    served = _SERVED_HERE.get((client.context, client.service_name))
    if served is not None:
        return served.callback(request, served.srv_type.Response())
    if not client.service_is_ready():
        return None
    context = client.context
    wait_set = _rclpy.WaitSet(0, 0, 0, 1, 0, 0, context.handle)
    with client.handle:
        sequence = client.handle.send_request(request)
    deadline = time.monotonic() + timeout_s
    while (remaining := deadline - time.monotonic()) > 0.0:
        wait_set.clear_entities()
        wait_set.add_client(client.handle)
        with context.handle:
            wait_set.wait(int(remaining * 1e9))
        if not wait_set.get_ready_entities("client"):
            continue
        with client.handle:
            header, response = client.handle.take_response(client.srv_type.Response)
        if header is not None and header.request_id.sequence_number == sequence:
            return response
    return None


class AmplifierStateLink:
    """The plant's side of :data:`cnc_ros.contract.AMPLIFIERS_SERVICE`: tells every servo, between two
    ticks, that the amplifiers went off or on, and waits for each answer (:func:`call_service`), so that
    a servo knows it before the feedback of the next tick reaches it, as the engine's controllers do.
    The interpolator is told the same first (:data:`~cnc_ros.contract.INTERPOLATOR_AMPLIFIERS_SERVICE`,
    off: it abandons its program), when one serves it: a graph without one (a test's driver) has
    nothing to tell, and a graph with one waits for its service before tick 0 (:meth:`missing`)."""

    def __init__(self, node: Node, axes: Sequence[str], timeout_s: float = 1.0) -> None:
        self._clients = {a: node.create_client(SetBool, AMPLIFIERS_SERVICE.format(axis=a)) for a in axes}
        self._interpolator = node.create_client(SetBool, INTERPOLATOR_AMPLIFIERS_SERVICE)
        self._node = node
        self._logger = node.get_logger()
        self.timeout_s = timeout_s
        self.told_enabled = True  #: what the servos were last told (they start with the amplifiers on)

    def _interpolator_served(self) -> bool:
        client = self._interpolator
        return (client.context, client.service_name) in _SERVED_HERE or client.service_is_ready()

    def missing(self) -> list[str]:
        """Before tick 0: the interpolator's service, while an interpolator is in the graph (a publisher
        of its reference) whose service is not yet seen, so that no change of the run goes untold."""
        if self._interpolator_served() or self._node.count_publishers(REFERENCE_TOPIC) == 0:
            return []
        return [f"the interpolator's {INTERPOLATOR_AMPLIFIERS_SERVICE}"]

    def tell(self, enabled: bool) -> list[str]:
        """Tell the interpolator and the servos ``enabled`` if it is not what they were last told; the
        axes whose servo did not answer (each logged as an error, as an interpolator that did not)."""
        if enabled == self.told_enabled:
            return []
        self.told_enabled = enabled
        request = SetBool.Request(data=enabled)
        if self._interpolator_served() and call_service(self._interpolator, request, self.timeout_s) is None:
            self._logger.error(f"the interpolator did not answer {self._interpolator.srv_name}")
        silent = [
            a for a, client in self._clients.items() if call_service(client, request, self.timeout_s) is None
        ]
        for a in silent:
            self._logger.error(f"the servo of axis {a} did not answer {self._clients[a].srv_name}")
        return silent
