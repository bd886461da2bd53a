"""LockstepWaitSet alone: two tiny nodes in one process exchanging messages, timeouts, executor work."""

from __future__ import annotations

import gc
import threading
import time

import pytest
import rclpy
from rclpy.exceptions import InvalidHandle
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Int64

from cnc_ros.lockstep import LockstepShutdown, LockstepWaitSet

DOMAIN = 40
QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)


def _pair(context):
    a = rclpy.create_node("lockstep_a", context=context)
    b = rclpy.create_node("lockstep_b", context=context)
    pub = a.create_publisher(Int64, "/lockstep_test", QOS)
    got: list[int] = []
    sub = b.create_subscription(Int64, "/lockstep_test", lambda m: got.append(m.data), QOS)
    return a, b, pub, sub, got


def test_messages_are_taken_in_order_by_the_subscription_callback(context):
    a, b, pub, sub, got = _pair(context)
    with LockstepWaitSet(b, [sub]) as loop:
        assert loop.spin_until(lambda: pub.get_subscription_count() == 1, 10.0)
        # Ping-pong: one message per "tick", the next only once the previous has been taken.
        for k in range(200):
            pub.publish(Int64(data=k))
            assert loop.spin_until(lambda k=k: len(got) == k + 1, 5.0), f"message {k} not received"
        # A burst: several messages ready at one wake-up are all taken, in order.
        for k in range(200, 250):
            pub.publish(Int64(data=k))
        assert loop.spin_until(lambda: len(got) == 250, 5.0)
    assert got == list(range(250))
    a.destroy_node()
    b.destroy_node()


def test_spin_until_times_out(context):
    _, b, _, sub, got = _pair(context)
    with LockstepWaitSet(b, [sub]) as loop:
        t0 = time.monotonic()
        assert not loop.spin_until(lambda: bool(got), 0.3)
        # At least the timeout (it waited); the upper bound only says it did not hang.
        assert 0.3 <= time.monotonic() - t0 < 30.0
        assert loop.dispatch(0.05) == 0


def test_objects_alive_at_start_are_frozen_out_of_the_collector(context):
    _, b, _, sub, _ = _pair(context)
    gc.unfreeze()
    try:
        with LockstepWaitSet(b, [sub]):
            frozen = gc.get_freeze_count()
            # The node, rclpy and everything imported: far more than a per-tick loop allocates.
            assert frozen > 10_000, frozen
            assert gc.isenabled()  # what the loop allocates is still collected
    finally:
        gc.unfreeze()


def test_services_and_parameters_keep_working(context):
    """A parameter set from another node is served while the loop waits on its subscriptions."""
    a, b, _, sub, _ = _pair(context)
    b.declare_parameter("gain", 1.0)
    from rcl_interfaces.msg import Parameter as ParameterMsg
    from rcl_interfaces.msg import ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    client = a.create_client(SetParameters, "/lockstep_b/set_parameters")
    executor_a = SingleThreadedExecutor(context=context)
    executor_a.add_node(a)
    request = SetParameters.Request()
    value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=2.5)
    request.parameters = [ParameterMsg(name="gain", value=value)]
    with LockstepWaitSet(b, [sub]) as loop:
        result = {}

        def caller():
            assert client.wait_for_service(timeout_sec=10.0)
            future = client.call_async(request)
            executor_a.spin_until_future_complete(future, timeout_sec=10.0)
            result["r"] = future.result()

        thread = threading.Thread(target=caller)
        thread.start()
        assert loop.spin_until(lambda: "r" in result, 15.0)
        thread.join()
    assert result["r"].results[0].successful
    assert b.get_parameter("gain").value == 2.5


def test_shutdown_raises(context):
    _, b, _, sub, _ = _pair(context)
    loop = LockstepWaitSet(b, [sub])
    context.shutdown()
    with pytest.raises(LockstepShutdown):
        loop.dispatch(0.1)


def test_a_loop_closed_after_the_shutdown_leaves_its_signal_guard_conditions_registered(context):
    import cnc_ros.lockstep as lockstep

    _, b, _, sub, _ = _pair(context)
    with LockstepWaitSet(b, [sub]) as open_loop:
        pass  # closed while the context runs: its guard condition is released
    with pytest.raises(InvalidHandle):
        open_loop._sigint_gc.trigger()
    kept = len(lockstep._KEPT_UNTIL_EXIT)
    with pytest.raises(LockstepShutdown), LockstepWaitSet(b, [sub]) as loop:
        context.shutdown()
        loop.dispatch(0.1)
    # rclpy's signal thread may still walk the list of registered guard conditions, which unregistering
    # one frees: both the loop's and its executor's stay registered, referenced until the process ends.
    assert lockstep._KEPT_UNTIL_EXIT[kept:] == [(loop._sigint_gc, loop.executor)]
    loop._sigint_gc.trigger()  # still a valid, registered handle
    assert loop.executor._sigint_gc is not None


def test_shutdown_from_another_thread_in_the_middle_of_a_dispatch_raises_lockstep_shutdown(context):
    # rclpy's signal handler shuts the context down from its own thread: here a timer run by the
    # dispatch's executor spin does it, so the rest of that dispatch, or the next, meets an invalid
    # context. That must read as the end of the run (LockstepShutdown), never as an RCLError.
    # One node and no local publisher: FastDDS 2.14 can deadlock destroying a writer whose reader is
    # in the same participant once the context is gone (seen with _pair's two nodes); not the subject.
    node = rclpy.create_node("lockstep_alone", context=context)
    sub = node.create_subscription(Int64, "/lockstep_test_alone", lambda m: None, QOS)
    node.create_timer(0.02, context.shutdown)
    loop = LockstepWaitSet(node, [sub], executor_every=1)
    deadline = time.monotonic() + 5.0
    with pytest.raises(LockstepShutdown):
        while time.monotonic() < deadline:
            loop.dispatch(0.005)
