"""ComposedWaitSet alone: several nodes of one process on one thread, as cnc_bringup.container runs them."""

from __future__ import annotations

import threading
import time

import pytest
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Int64
from std_srvs.srv import Trigger

from cnc_ros.composition import ComposedWaitSet
from cnc_ros.lockstep import LockstepShutdown, call_service

DOMAIN = 41
QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)


def _nodes(context, *names: str):
    return [rclpy.create_node(name, context=context) for name in names]


def test_a_message_published_in_one_nodes_callback_reaches_the_next_node_in_the_same_thread(context):
    """A three-node ring (a -> b -> c -> a), each hop published from the previous one's callback."""
    a, b, c = _nodes(context, "ring_a", "ring_b", "ring_c")
    to_b = a.create_publisher(Int64, "/ring_ab", QOS)
    to_c = b.create_publisher(Int64, "/ring_bc", QOS)
    to_a = c.create_publisher(Int64, "/ring_ca", QOS)
    seen: list[int] = []
    threads: set[int] = set()

    def at_b(m):
        threads.add(threading.get_ident())
        to_c.publish(m)

    def at_c(m):
        threads.add(threading.get_ident())
        to_a.publish(m)

    def at_a(m):
        seen.append(m.data)
        if m.data < 199:
            to_b.publish(Int64(data=m.data + 1))

    b.create_subscription(Int64, "/ring_ab", at_b, QOS)
    c.create_subscription(Int64, "/ring_bc", at_c, QOS)
    a.create_subscription(Int64, "/ring_ca", at_a, QOS)
    with ComposedWaitSet([a, b, c], stop=lambda: False) as loop:
        matched = lambda: all(p.get_subscription_count() == 1 for p in (to_b, to_c, to_a))  # noqa: E731
        assert loop.spin_until(matched, 10.0)
        to_b.publish(Int64(data=0))
        assert loop.spin_until(lambda: len(seen) == 200, 20.0), seen[-3:]
    assert seen == list(range(200))
    assert threads == {threading.get_ident()}  # every callback ran in this thread


def test_a_subscription_created_in_a_timer_is_watched_from_then_on(context):
    """As the recorder's: it subscribes to topics as their publishers appear, in a timer."""
    a, b = _nodes(context, "late_a", "late_b")
    pub = a.create_publisher(Int64, "/late_topic", QOS)
    got: list[int] = []

    def subscribe():
        timer.cancel()
        b.create_subscription(Int64, "/late_topic", lambda m: got.append(m.data), QOS)

    timer = b.create_timer(0.05, subscribe)
    with ComposedWaitSet([a, b], stop=lambda: False) as loop:
        assert loop.spin_until(lambda: pub.get_subscription_count() == 1, 10.0)
        for k in range(5):
            pub.publish(Int64(data=k))
        assert loop.spin_until(lambda: len(got) == 5, 10.0)
    assert got == list(range(5))


def test_a_service_of_the_process_is_called_directly_from_a_callback(context):
    """The plant telling the servos, or a servo's trip: the answer comes from the same thread at once."""
    server, caller = _nodes(context, "direct_server", "direct_caller")
    calls: list[int] = []

    def serve(_request, response):
        calls.append(threading.get_ident())
        response.success, response.message = True, "served"
        return response

    server.create_service(Trigger, "/direct_service", serve)
    client = caller.create_client(Trigger, "/direct_service")
    deadline = time.monotonic() + 10.0
    while not client.service_is_ready() and time.monotonic() < deadline:
        time.sleep(0.01)
    assert client.service_is_ready()
    # Without the composition the same call from this thread, with no one else to serve it, times out.
    started = time.monotonic()
    assert call_service(client, Trigger.Request(), timeout_s=0.3) is None
    assert time.monotonic() - started >= 0.3
    assert calls == []
    with ComposedWaitSet([server, caller], stop=lambda: False):
        started = time.monotonic()
        response = call_service(client, Trigger.Request(), timeout_s=5.0)
        assert time.monotonic() - started < 0.1
    assert response.success and response.message == "served"
    assert calls == [threading.get_ident()]
    assert call_service(client, Trigger.Request(), timeout_s=0.3) is None  # closed: served no longer


def test_stop_ends_the_wait_within_max_wait(context):
    (a,) = _nodes(context, "stop_a")
    flag: list[bool] = []
    ticks: list[float] = []
    a.create_timer(0.01, lambda: ticks.append(time.monotonic()))
    threading.Timer(0.3, lambda: flag.append(True)).start()
    with ComposedWaitSet([a], stop=lambda: bool(flag), max_wait_s=0.05) as loop:
        started = time.monotonic()
        with pytest.raises(LockstepShutdown):
            loop.spin_until(lambda: False, None)
        stopped_s = time.monotonic() - started
    assert 0.3 <= stopped_s < 0.3 + 0.05 + 0.5  # the flag, then at most one wait (and some slack)
    assert len(ticks) >= 5  # the timers ran meanwhile (executor_period_s 0.02)
