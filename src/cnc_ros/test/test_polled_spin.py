"""cnc_ros.polled_spin: every message reaches its callback once, in order; timers and services
still run, at the executor cadence; the loop ends on stop() and on shutdown."""

from __future__ import annotations

import time

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Int64
from std_srvs.srv import Trigger

from cnc_ros.polled_spin import POLL_BATCH, spin_polled, take_all, take_queued

DOMAIN_ID = 64  # this package's node tests use 60-79


@pytest.fixture
def context(monkeypatch):
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_ID)
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)


def _wait_matched(pubs, timeout_s=10.0):
    deadline = time.monotonic() + timeout_s
    while any(p.get_subscription_count() < 1 for p in pubs):
        assert time.monotonic() < deadline, "subscription not matched"
        time.sleep(0.01)


def _queued(context, name: str, depth: int, callback, values, raw: bool = False):
    """``(node, talker, subscription)``: ``node`` subscribed to ``name`` with ``callback``, ``talker``
    matched to it and done publishing ``values`` (Int64, reliable, KEEP_LAST ``depth``)."""
    node = rclpy.create_node("polled", context=context)
    talker = rclpy.create_node("talker", context=context)
    qos = QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)
    sub = node.create_subscription(Int64, name, callback, qos, raw=raw)
    pub = talker.create_publisher(Int64, name, qos)
    _wait_matched([pub])
    for v in values:
        pub.publish(Int64(data=v))
    return node, talker, sub


def test_take_all_hands_every_queued_message_to_its_own_callback(context):
    node = rclpy.create_node("polled", context=context)
    talker = rclpy.create_node("talker", context=context)
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    got_a, got_b = [], []
    node.create_subscription(Int64, "a", lambda m: got_a.append(m.data), qos)
    node.create_subscription(Int64, "b", got_b.append, qos, raw=True)
    pub_a, pub_b = talker.create_publisher(Int64, "a", qos), talker.create_publisher(Int64, "b", qos)
    _wait_matched([pub_a, pub_b])
    for i in range(300):
        pub_a.publish(Int64(data=i))
        pub_b.publish(Int64(data=-i))
    deadline = time.monotonic() + 10.0
    taken = 0
    while len(got_a) < 300 or len(got_b) < 300:
        assert time.monotonic() < deadline, (len(got_a), len(got_b))
        taken += take_all(node)
        time.sleep(0.01)
    assert taken == 600
    assert got_a == list(range(300))
    # raw subscriptions get the serialized bytes: 4 bytes of encapsulation + the int64
    assert all(isinstance(b, bytes) for b in got_b)
    assert [int.from_bytes(b[4:12], "little", signed=True) for b in got_b] == [-i for i in range(300)]
    assert take_all(node) == 0
    node.destroy_node()
    talker.destroy_node()


def test_take_queued_hands_each_message_to_the_given_function_instead_of_the_callback(context):
    by_callback, delivered = [], []
    node, talker, sub = _queued(context, "c", 100, by_callback.append, [7 * i for i in range(50)], raw=True)
    deadline = time.monotonic() + 10.0
    taken = 0
    while len(delivered) < 50:
        assert time.monotonic() < deadline, len(delivered)
        taken += take_queued(sub, delivered.append)
        time.sleep(0.01)
    assert taken == 50
    assert by_callback == []
    assert [int.from_bytes(b[4:12], "little", signed=True) for b in delivered] == [7 * i for i in range(50)]
    assert take_queued(sub, delivered.append) == 0
    node.destroy_node()
    talker.destroy_node()


def test_take_queued_takes_at_most_its_limit_and_leaves_the_rest_queued(context):
    got = []
    node, talker, sub = _queued(context, "d", 100, lambda m: got.append(m.data), range(30))
    deadline = time.monotonic() + 10.0
    while len(got) < 30:
        assert time.monotonic() < deadline, len(got)
        assert take_queued(sub, limit=7) <= 7
        time.sleep(0.01)
    assert got == list(range(30))
    node.destroy_node()
    talker.destroy_node()


def test_spin_polled_stops_within_one_batch_when_far_behind(context):
    # A node thousands of messages behind (the monitor, niced, at the end of a run that failed) must
    # still see stop() or the shutdown after at most POLL_BATCH messages of a subscription, not after
    # its whole backlog.
    got = []

    def slow(msg) -> None:
        got.append(msg.data)
        time.sleep(0.0005)

    node, talker, _ = _queued(context, "e", 5000, slow, range(4 * POLL_BATCH))
    time.sleep(0.5)  # all of them in the reader's history
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    spin_polled(node, executor, 0.01, stop=lambda: len(got) > 0, executor_callbacks=3)
    # One batch, and the executor's spins (each may take one message of the subscription too).
    assert POLL_BATCH <= len(got) <= POLL_BATCH + 3 and got == list(range(len(got)))
    spin_polled(node, executor, 0.01, stop=lambda: len(got) >= 4 * POLL_BATCH)
    assert got == list(range(4 * POLL_BATCH))  # the rest still queued, in order, and taken at once
    node.destroy_node()
    talker.destroy_node()


def test_spin_polled_runs_timers_and_services_and_stops(context):
    node = rclpy.create_node("polled", context=context)
    client_node = rclpy.create_node("client", context=context)
    fired = []
    node.create_timer(0.05, lambda: fired.append(time.monotonic()))
    node.create_service(Trigger, "~/ping", lambda _req, resp: setattr(resp, "success", True) or resp)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    client = client_node.create_client(Trigger, "/polled/ping")
    assert client.wait_for_service(timeout_sec=10.0)
    future = client.call_async(Trigger.Request())
    client_executor = SingleThreadedExecutor(context=context)
    client_executor.add_node(client_node)

    polls = []
    t0 = time.monotonic()

    def stop() -> bool:
        polls.append(time.monotonic())
        client_executor.spin_once(timeout_sec=0.0)
        return time.monotonic() - t0 > 1.0

    spin_polled(node, executor, 0.005, stop=stop, executor_period_s=0.1)
    assert future.done() and future.result().success
    # How often on a busy machine is wall-clock timing (the cadence has its own test below); that the
    # timer and the service ran at all is what this test checks.
    assert polls and fired
    node.destroy_node()
    client_node.destroy_node()


class _FakeClock:
    """Stands in for the ``time`` module of cnc_ros.polled_spin: sleeping advances the clock exactly."""

    def __init__(self) -> None:
        self.now = 0.0

    def monotonic(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        self.now += seconds


def test_spin_polled_polls_every_period_and_spins_the_executor_every_executor_period(context, monkeypatch):
    import cnc_ros.polled_spin

    clock = _FakeClock()
    monkeypatch.setattr(cnc_ros.polled_spin, "time", clock)
    spins: list[float] = []

    class CountingExecutor:
        def spin_once(self, timeout_sec: float) -> None:
            assert timeout_sec == 0.0  # never blocks the poll
            spins.append(clock.now)

    polls: list[float] = []

    def stop() -> bool:
        polls.append(clock.now)
        return clock.now >= 1.0

    node = rclpy.create_node("polled_cadence", context=context)
    # Binary fractions, so that the clock reaches 1.0 s exactly after 256 periods.
    spin_polled(node, CountingExecutor(), 2.0**-8, stop=stop, executor_period_s=0.125, executor_callbacks=3)
    assert polls == [k * 2.0**-8 for k in range(257)]  # one poll per period, the last one stops
    # The executor runs at 0, 0.125, ..., 0.875 s, three callbacks each: 8 times in 1 s, not 256.
    assert spins == [t for t in (k * 0.125 for k in range(8)) for _ in range(3)]
    node.destroy_node()


def test_spin_polled_ends_when_the_context_shuts_down(context):
    node = rclpy.create_node("polled", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    t0 = time.monotonic()

    def stop() -> bool:
        if time.monotonic() - t0 > 0.2:
            rclpy.shutdown(context=context)
        return False

    spin_polled(node, executor, 0.01, stop=stop)
    assert not rclpy.ok(context=context)
    assert time.monotonic() - t0 < 5.0


def test_spin_polled_ends_when_the_context_shuts_down_between_two_executor_spins(context):
    # rclpy's signal handler shuts the context down from its own thread, at any moment: here a timer
    # callback does it in the middle of the executor's callbacks, so the next spin_once meets an invalid
    # context (RCLError "failed to initialize wait set" in an interpolator after a complete run, seen in
    # bench/shutdown_loop.py). That is the end of the run, not a failure.
    node = rclpy.create_node("polled", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    node.create_timer(0.05, lambda: rclpy.shutdown(context=context))
    t0 = time.monotonic()
    spin_polled(node, executor, 0.01, executor_period_s=0.01, executor_callbacks=3)
    assert not rclpy.ok(context=context)
    assert time.monotonic() - t0 < 5.0
