"""The servo node at topic level: a subprocess `servo` (axis x, namespace /axis_x) driven by a test node.

The test publishes /cnc/reference (transient local) and /drive/feedback tick by tick (lockstep: the next
feedback only after the command of the previous tick came back) and checks that every command and estimate
equal, bit for bit, what an AxisController built in-process with the same parameters computes. Midway it
switches the ZPETC off and α to 0.5 over the parameter service (accepted; applied to the in-process
controller at the same tick) and tries α = 5 (rejected with a reason). Own ROS_DOMAIN_ID (50-52).
"""

from __future__ import annotations

import math
import shutil
import sys
import time
from pathlib import Path

import pytest

rclpy = pytest.importorskip("rclpy")

from rcl_interfaces.msg import Parameter as ParameterMsg  # noqa: E402
from rcl_interfaces.msg import ParameterType, ParameterValue  # noqa: E402
from rcl_interfaces.srv import SetParameters  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from axis_servo.axis_model import AxisModelParameters  # noqa: E402
from axis_servo.controller import AxisController, FrictionFeedforward  # noqa: E402
from axis_servo.design import ServoDesignSettings, design_servo  # noqa: E402
from cnc_core.friction import FrictionParameters  # noqa: E402
from cnc_core.strategy import ControlStrategy  # noqa: E402
from cnc_ros.harness import node_processes, spin_until  # noqa: E402

SERVO = shutil.which("servo", path=str(Path(sys.executable).parent))
pytestmark = pytest.mark.skipif(SERVO is None, reason="the servo executable is not installed in the venv")

LOCKSTEP_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
REFERENCE_QOS = QoSProfile(
    depth=1000, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
)
# The paper's x axis (Section 4), written out independently of the node's defaults.
FRICTION_X = FrictionParameters(3.647, -2.702, 2.0, -2.0, 2.205, -1.656, 2.0, -2.0)
MODEL_X = AxisModelParameters(6.4898, 0.4769, 0.007650, 0.0321, 10.0)


def _controller() -> tuple[AxisController, callable]:
    def ffric(alpha: float) -> FrictionFeedforward:
        return FrictionFeedforward(FRICTION_X, alpha, 1.0e-3, 6.4898 * 0.4769)

    design = design_servo(MODEL_X, ServoDesignSettings())
    return AxisController(design, ControlStrategy(True, True, True), ffric(0.6)), ffric


def _stamp(msg, k: int) -> None:
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * 1_000_000, 1_000_000_000)


def _reference_m(k: int) -> float:
    """A smooth move of 2 mm after 20 ticks at rest at 5 mm, in metres (plus a y entry to skip)."""
    s = min(max((k - 20) / 300.0, 0.0), 1.0)
    return (5.0 + 2.0 * (3 * s * s - 2 * s**3)) * 1e-3


def _feedback(k: int) -> tuple[float, float]:
    """Synthetic encoder (whole counts, m) and tachometer (rad/s) readings that lag the reference."""
    count_mm = 10.0 / 4096
    x_mm = _reference_m(max(k - 3, 0)) * 1e3 - 0.004
    return math.floor(x_mm / count_mm) * count_mm * 1e-3, 0.05 * math.sin(0.3 * k)


@pytest.fixture
def ros(monkeypatch):
    """A private rclpy context per started node; every process is killed at the end."""
    with node_processes(monkeypatch, range(40, 60)) as start:
        yield start


def _servo_args(axis: str = "x", **params) -> list[str]:
    args = [SERVO, "--ros-args", "-r", f"__ns:=/axis_{axis}", "-p", f"axis:={axis}"]
    for k, v in params.items():
        args += ["-p", f"{k}:={v}"]
    return args


def _set(node, executor, params: dict) -> SetParameters.Response:
    client = node.create_client(SetParameters, "/axis_x/servo/set_parameters")
    assert client.wait_for_service(timeout_sec=10.0)
    request = SetParameters.Request()
    for name, value in params.items():
        if isinstance(value, bool):
            v = ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=value)
        else:
            v = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=float(value))
        request.parameters.append(ParameterMsg(name=name, value=v))
    future = client.call_async(request)
    executor.spin_until_future_complete(future, timeout_sec=10.0)
    node.destroy_client(client)
    return future.result()


def test_commands_match_in_process_controller_bit_for_bit(ros):
    ticks, switch_at = 400, 200
    proc, ctx = ros(50, _servo_args(peer_timeout_s=20.0))
    node = rclpy.create_node("servo_tester", context=ctx)
    ref_pub = node.create_publisher(JointState, "/cnc/reference", REFERENCE_QOS)
    fb_pub = node.create_publisher(JointState, "/drive/feedback", LOCKSTEP_QOS)
    commands: list[JointState] = []
    estimates: list[JointState] = []
    node.create_subscription(JointState, "/axis_x/command", commands.append, LOCKSTEP_QOS)
    node.create_subscription(JointState, "/axis_x/estimate", estimates.append, LOCKSTEP_QOS)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    # The reference carries y first: the servo must pick its axis by name.
    for k in range(ticks):
        msg = JointState(name=["y", "x"], position=[-1.0, _reference_m(k)], velocity=[0.0, 0.0])
        _stamp(msg, k)
        ref_pub.publish(msg)
    assert spin_until(
        executor,
        lambda: (
            fb_pub.get_subscription_count() >= 1 and len(node.get_publishers_info_by_topic("/axis_x/command"))
        ),
        20.0,
    ), proc.stop()[1]
    time.sleep(0.5)

    ctl, ffric = _controller()
    expected = []
    for k in range(ticks):
        if k == switch_at:
            ok = _set(node, executor, {"zpetc": False, "friction_compensation_alpha": 0.5})
            assert all(r.successful for r in ok.results)
            bad = _set(node, executor, {"friction_compensation_alpha": 5.0})
            assert not bad.results[0].successful
            assert "friction_compensation_alpha" in bad.results[0].reason
            ctl.set_strategy(ControlStrategy(True, False, True))
            ctl.set_friction_feedforward(ffric(0.5))
        xm, wm = _feedback(k)
        msg = JointState(name=["x", "y"], position=[xm, 0.0], velocity=[wm, 0.0])
        _stamp(msg, k)
        fb_pub.publish(msg)
        if k == 0:
            ctl.reset(_reference_m(0) * 1e3)
        out = ctl.update(_reference_m(k) * 1e3, xm * 1e3, wm)
        expected.append(out)
        assert spin_until(executor, lambda k=k: len(commands) > k and len(estimates) > k, 10.0), (
            f"no command for tick {k}:\n{proc.stop()[1]}"
        )
    code, out = proc.stop()
    assert code == 0, out
    for k, (cmd, est, exp) in enumerate(zip(commands, estimates, expected, strict=True)):
        assert cmd.header.stamp.sec * 10**9 + cmd.header.stamp.nanosec == k * 1_000_000
        assert list(cmd.name) == ["x"] and len(cmd.position) == 0 and len(cmd.velocity) == 0
        assert cmd.effort[0] == exp.command_v, k
        assert est.position[0] == exp.estimated_position_mm * 1e-3, k
        assert est.velocity[0] == exp.estimated_velocity_rad_s, k
        assert est.effort[0] == exp.estimated_disturbance_v, k
    assert any(abs(e.command_v) > 0.1 for e in expected)
    assert "friction_compensation_alpha now 0.5" in out


def test_missing_reference_faults(ros):
    proc, ctx = ros(51, _servo_args(peer_timeout_s=1.0))
    node = rclpy.create_node("servo_tester", context=ctx)
    fb_pub = node.create_publisher(JointState, "/drive/feedback", LOCKSTEP_QOS)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    assert spin_until(executor, lambda: fb_pub.get_subscription_count() >= 1, 20.0)
    msg = JointState(name=["x"], position=[0.0], velocity=[0.0])
    fb_pub.publish(msg)
    assert spin_until(executor, lambda: proc.p.poll() is not None, 20.0)
    code, out = proc.stop()
    assert code == 3, out
    assert "no /cnc/reference for tick 0 (axis x)" in out


def test_axis_y_given_as_bare_yaml_letter(ros):
    """`-p axis:=y` arrives as a YAML bool; the node must still serve axis y with the y defaults."""
    proc, ctx = ros(52, _servo_args(axis="y"))
    node = rclpy.create_node("servo_tester", context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    assert spin_until(executor, lambda: bool(node.get_publishers_info_by_topic("/axis_y/command")), 20.0)
    spin_until(executor, lambda: False, 1.0)  # the publisher is seen before the start-up log line is written
    code, out = proc.stop()
    assert code == 0, out
    assert "servo of axis y" in out and "alpha 0.7" in out
