"""The servo node at topic level: a subprocess `servo` driven by a test node, one ROS_DOMAIN_ID each (50-56).

The lockstep test publishes /cnc/reference (transient local) and /drive/feedback tick by tick (the next
feedback only once the command of the previous tick came back) and checks that every command and estimate
equal, bit for bit, what an AxisController built in-process from the paper's x axis computes. Midway it
switches the ZPETC off and α to 0.5 over the parameter service (applied to the in-process controller at
the same tick) and tries α = 5 (refused, α stays 0.5); later it says, as the plant does, that the
amplifiers are off (``/axis_x/amplifiers``) and on again. The other tests start servos the way a user might
get wrong (no namespace, an axis the machine lacks) and check the one-line refusal, the schema's checks of
run-time changes, the fault on a missing reference and the report of what a lone servo waits for.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import pytest
import rclpy
from rcl_interfaces.msg import Log, ParameterType, ParameterValue
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from axis_servo.axis_model import AxisModelParameters
from axis_servo.controller import AxisController, FrictionFeedforward
from axis_servo.design import ServoDesignSettings, design_servo
from cnc_core.friction import FrictionParameters
from cnc_core.strategy import ControlStrategy
from cnc_ros.contract import reader_qos, topic
from cnc_ros.harness import node_processes, spin_until

#: The installed executable; a broken install fails here rather than skipping.
SERVO = str(Path(sys.executable).parent / "servo")
ALPHA_X = "axes.x.friction_compensation_alpha"
# The paper's x axis (Section 4), written out independently of machine.yaml.
FRICTION_X = FrictionParameters(3.647, -2.702, 2.0, -2.0, 2.205, -1.656, 2.0, -2.0)
MODEL_X = AxisModelParameters(6.4898, 0.4769, 0.007650, 0.0321, 10.0)
#: rcl's /rosout writer: reliable, transient local, the last 1000.
ROSOUT_QOS = QoSProfile(
    depth=1000, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
)


def _ffric(alpha: float) -> FrictionFeedforward:
    return FrictionFeedforward(FRICTION_X, alpha, 1.0e-3, 6.4898 * 0.4769)


def _controller() -> AxisController:
    return AxisController(
        design_servo(MODEL_X, ServoDesignSettings()), ControlStrategy(True, True, True), _ffric(0.6)
    )


def _stamp(msg, k: int) -> None:
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * 1_000_000, 1_000_000_000)


def _tick(msg) -> int:
    return (msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec) // 1_000_000


def _reference_m(k: int) -> float:
    """A smooth move of 2 mm after 20 ticks at rest at 5 mm, in metres."""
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
    with node_processes(monkeypatch, range(50, 57)) as start:
        yield start


def _servo_args(*args: str, **params) -> list[str]:
    out = [SERVO, "--ros-args", *args]
    for k, v in params.items():
        out += ["-p", f"{k}:={v}"]
    return out


class ServoTester:
    """The test's node: an executor, the servo's log from /rosout and its parameter services."""

    def __init__(self, ctx, servo: str = "/axis_x/servo") -> None:
        self.node = rclpy.create_node("servo_tester", context=ctx)
        self.executor = SingleThreadedExecutor(context=ctx)
        self.executor.add_node(self.node)
        self.servo = servo
        self.log: list[str] = []
        name = servo.strip("/").replace("/", ".")
        self.node.create_subscription(
            Log, "/rosout", lambda m: m.name == name and self.log.append(m.msg), ROSOUT_QOS
        )

    def until(self, condition, timeout_s: float = 30.0) -> bool:
        return spin_until(self.executor, condition, timeout_s)

    def logged(self, text: str, times: int = 1) -> bool:
        """Wait until the servo logged a line holding ``text`` ``times`` times."""
        return self.until(lambda: sum(text in line for line in self.log) >= times)

    def _call(self, srv_type, service: str, request):
        name = service if service.startswith("/") else f"{self.servo}/{service}"
        client = self.node.create_client(srv_type, name)
        assert client.wait_for_service(timeout_sec=30.0), f"no {self.servo}/{service}"
        future = client.call_async(request)
        self.executor.spin_until_future_complete(future, timeout_sec=30.0)
        self.node.destroy_client(client)
        assert future.done(), f"{service} did not answer"
        return future.result()

    def set(self, params: dict) -> list:
        request = SetParameters.Request()
        for name, value in params.items():
            if isinstance(value, bool):
                v = ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=value)
            elif isinstance(value, str):
                v = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value)
            else:
                v = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=float(value))
            request.parameters.append(ParameterMsg(name=name, value=v))
        return self._call(SetParameters, "set_parameters", request).results

    def get(self, name: str) -> ParameterValue:
        return self._call(GetParameters, "get_parameters", GetParameters.Request(names=[name])).values[0]


def test_commands_match_in_process_controller_bit_for_bit(ros):
    from std_srvs.srv import SetBool

    ticks, switch_at, amplifiers_off, amplifiers_on = 460, 200, 400, 430
    proc, ctx = ros(50, _servo_args("-r", "__ns:=/axis_x", peer_timeout_s=30.0))
    t = ServoTester(ctx)
    ref_pub = t.node.create_publisher(JointState, "/cnc/reference", topic("/cnc/reference").qos)
    fb_pub = t.node.create_publisher(JointState, "/drive/feedback", topic("/drive/feedback").qos)
    commands: dict[int, JointState] = {}
    estimates: dict[int, JointState] = {}
    t.node.create_subscription(
        JointState,
        "/axis_x/command",
        lambda m: commands.setdefault(_tick(m), m),
        reader_qos("/axis_{axis}/command"),
    )
    t.node.create_subscription(
        JointState,
        "/axis_x/estimate",
        lambda m: estimates.setdefault(_tick(m), m),
        reader_qos("/axis_{axis}/estimate"),
    )
    # The reference carries y first: the servo must pick its axis by name.
    for k in range(ticks):
        msg = JointState(name=["y", "x"], position=[-1.0, _reference_m(k)], velocity=[0.0, 0.0])
        _stamp(msg, k)
        ref_pub.publish(msg)
    assert t.until(lambda: fb_pub.get_subscription_count() >= 1), proc.stop()[1]

    ctl, unswitched, alpha_5 = _controller(), _controller(), _controller()
    expected, first_received = [], None
    for k in range(ticks):
        if k == switch_at:
            assert all(r.successful for r in t.set({"controller.zpetc": False, ALPHA_X: 0.5}))
            refused = t.set({ALPHA_X: 5.0})[0]
            assert not refused.successful and ALPHA_X in refused.reason
            assert t.get(ALPHA_X).double_value == 0.5
            for c, alpha in ((ctl, 0.5), (alpha_5, 5.0)):
                c.set_strategy(ControlStrategy(True, False, True))
                c.set_friction_feedforward(_ffric(alpha))
        if k in (amplifiers_off, amplifiers_on):  # as the plant does, between two ticks
            enabled = k == amplifiers_on
            assert t._call(SetBool, "/axis_x/amplifiers", SetBool.Request(data=enabled)).success
            for c in (ctl, unswitched, alpha_5):
                c.set_amplifiers_enabled(enabled)
        xm, wm = _feedback(k)
        msg = JointState(name=["x", "y"], position=[xm, 0.0], velocity=[wm, 0.0])
        _stamp(msg, k)
        fb_pub.publish(msg)
        for c in (ctl, unswitched, alpha_5):
            if k == 0:
                c.reset(_reference_m(0) * 1e3)
            c.update(_reference_m(k) * 1e3, xm * 1e3, wm)
        expected.append((ctl.last, unswitched.last, alpha_5.last))
        # Until the servo's writers have matched the test's readers (discovery), a command may go to no
        # one: the first ticks wait a little and go on; from the first tick that came back on, every
        # tick must come back before the next is sent.
        probing = first_received is None
        back = t.until(lambda k=k: k in commands and k in estimates, 2.0 if probing else 30.0)
        assert back or probing, f"no command for tick {k}:\n{proc.stop()[1]}"
        first_received = k if probing and back else first_received
        assert first_received is not None or k < 20, f"no command in 20 ticks:\n{proc.stop()[1]}"
    code, out = proc.stop()
    assert code == 0, out
    wanted = set(range(first_received, ticks))
    assert wanted <= commands.keys() and wanted <= estimates.keys()
    assert max(commands) == max(estimates) == ticks - 1  # stamped k·Ts, nothing beyond the last tick
    for k in range(first_received, ticks):
        cmd, est, exp = commands[k], estimates[k], expected[k][0]
        assert list(cmd.name) == ["x"] and len(cmd.position) == 0 and len(cmd.velocity) == 0
        assert cmd.effort[0] == exp.command_v, k
        assert est.position[0] == exp.estimated_position_mm * 1e-3, k
        assert est.velocity[0] == exp.estimated_velocity_rad_s, k
        assert est.effort[0] == exp.estimated_disturbance_v, k
    assert any(abs(e[0].command_v) > 0.1 for e in expected)
    # Told the amplifiers are off, it sends 0 V (the reference still moves); on again, it drives.
    assert all(commands[k].effort[0] == 0.0 for k in range(amplifiers_off, amplifiers_on))
    assert any(commands[k].effort[0] != 0.0 for k in range(amplifiers_on, ticks))
    # The switch and the refusal matter: without the switch, or with α = 5, the commands would differ.
    after = expected[switch_at:amplifiers_off]
    assert any(e[0].command_v != e[1].command_v for e in after)
    assert any(e[0].command_v != e[2].command_v for e in after)
    assert "friction_compensation_alpha now 0.5" in out and "zpetc=False" in out


def test_run_time_changes_are_checked_by_the_schema(ros):
    proc, ctx = ros(51, _servo_args("-r", "__ns:=/axis_x"))
    t = ServoTester(ctx)
    refused = t.set({ALPHA_X: 5.0})[0]
    assert not refused.successful and ALPHA_X in refused.reason
    assert t.get(ALPHA_X).double_value == 0.6  # the paper's x value, kept
    assert not t.set({"controller.zpetc": "off"})[0].successful  # not a bool
    assert not t.set({"axes.x.inertia_kg_m2": 0.01})[0].successful  # read-only
    assert t.get("axes.x.inertia_kg_m2").double_value == 0.00765
    assert t.set({"controller.zpetc": False})[0].successful
    assert t.get("controller.zpetc").bool_value is False
    # Without the ZPETC the reference is not delayed at all.
    assert t.logged("zpetc=False, friction_feedforward=True), delay 0 tick(s)"), t.log
    assert not any("friction_compensation_alpha now" in line for line in t.log)
    code, out = proc.stop()
    assert code == 0, out


def test_missing_reference_faults(ros):
    proc, ctx = ros(52, _servo_args("-r", "__ns:=/axis_x", peer_timeout_s=1.0))
    t = ServoTester(ctx)
    fb_pub = t.node.create_publisher(JointState, "/drive/feedback", topic("/drive/feedback").qos)
    assert t.until(lambda: fb_pub.get_subscription_count() >= 1)
    fb_pub.publish(JointState(name=["x"], position=[0.0], velocity=[0.0]))
    assert t.until(lambda: proc.p.poll() is not None)
    code, out = proc.stop()
    assert code == 3, out
    assert "no /cnc/reference for tick 0 (axis x) within peer_timeout_s = 1.0 s" in out


def test_axis_y_given_as_bare_yaml_letter(ros):
    """`-p axis:=y` arrives as a YAML bool; the node must still serve axis y with the y values."""
    proc, ctx = ros(53, _servo_args("-r", "__ns:=/axis_y", axis="y"))
    t = ServoTester(ctx, "/axis_y/servo")
    assert t.logged("servo of axis y"), t.log
    assert "alpha 0.7," in next(line for line in t.log if "servo of axis y" in line)  # the paper's y α
    assert t.until(lambda: bool(t.node.get_publishers_info_by_topic("/axis_y/command")))
    code, out = proc.stop()
    assert code == 0, out


def test_a_lone_servo_says_every_few_seconds_what_it_waits_for(ros):
    proc, ctx = ros(54, _servo_args("-r", "__ns:=/axis_x"))
    t = ServoTester(ctx)
    assert t.logged("waiting for /cnc/reference (the interpolator) and /drive/feedback (the plant)", 2), t.log
    ref_pub = t.node.create_publisher(JointState, "/cnc/reference", topic("/cnc/reference").qos)
    msg = JointState(name=["x", "y"], position=[0.0, 0.0], velocity=[0.0, 0.0])
    ref_pub.publish(msg)
    waiting = "waiting for /drive/feedback of the first tick (the plant); publishers matched: "
    assert t.logged(waiting), t.log
    assert "/cnc/reference 1, /drive/feedback 0" in next(line for line in t.log if waiting in line)
    code, out = proc.stop()
    assert code == 0, out


@pytest.mark.parametrize(
    ("domain", "args", "line"),
    [
        (55, [], "servo: no axis: start it as  ros2 run axis_servo servo --ros-args -r __ns:=/axis_x"),
        (
            56,
            ["-r", "__ns:=/axis_z", "-p", "axis:=z"],
            "servo: no axis 'z' on this machine (axis_names: x, y): start one servo per configured axis, "
            "e.g.  ros2 run axis_servo servo --ros-args -r __ns:=/axis_x",
        ),
        (
            56,
            ["-r", "__ns:=/axis_x", "-p", "axis:=z"],
            "servo: no axis 'z' on this machine (axis_names: x, y): start one servo per configured axis, "
            "e.g.  ros2 run axis_servo servo --ros-args -r __ns:=/axis_x",
        ),
        (
            55,
            ["-p", "axis:=x"],
            "servo: axis 'x' outside its namespace /axis_x: start it as  "
            "ros2 run axis_servo servo --ros-args -r __ns:=/axis_x",
        ),
    ],
    ids=["no-namespace", "axis-z-namespace-z", "axis-z-namespace-x", "axis-x-no-namespace"],
)
def test_a_servo_without_its_axis_refuses_to_start_in_one_line(ros, domain, args, line):
    proc, _ = ros(domain, _servo_args(*args))
    proc.p.wait(timeout=60)
    code, out = proc.stop()
    assert (code, out.strip().splitlines()) == (2, [line])
