"""The plant node at topic level: a subprocess `plant`, driven by a test node that plays the servos.

Checks: the feedback equals, bit for bit, an in-process DrivePlant stepped with the same parameters, seed
and commands; the encoder reading is a whole number of counts (10/4096 mm); /clock advances exactly one
tick per command set and ends with ticks·Ts; a missing servo faults naming its axis (exit code 3);
SIGINT exits cleanly. Each test runs on its own ROS_DOMAIN_ID (44-48).
"""

from __future__ import annotations

import shutil
import signal
import sys
import time
from pathlib import Path

import pytest

rclpy = pytest.importorskip("rclpy")

from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from cnc_ros.harness import node_processes, spin_until  # noqa: E402
from drive_plant_sim.drive import DrivePlant  # noqa: E402
from drive_plant_sim.plant_node import LOCKSTEP_QOS, RECORD_QOS  # noqa: E402

from .conftest import X_AXIS, Y_AXIS  # noqa: E402

PLANT = shutil.which("plant", path=str(Path(sys.executable).parent))
pytestmark = pytest.mark.skipif(PLANT is None, reason="the plant executable is not installed in the venv")


@pytest.fixture
def ros(monkeypatch):
    """A private rclpy context per started node; every process is killed at the end."""
    with node_processes(monkeypatch, range(40, 60)) as start:
        yield start


def _plant_args(**params) -> list[str]:
    args = [PLANT, "--ros-args"]
    for k, v in params.items():
        args += ["-p", f"{k}:={v}"]
    return args


def _commands(k: int) -> dict[str, float]:
    """Test commands: a step then a reversal, enough to break away, move and stick again."""
    return {"x": 1.5 if k < 120 else -0.8, "y": -1.2 if k < 90 else 0.3}


def test_feedback_matches_in_process_plant_bit_for_bit(ros):
    ticks, seed, x0, y0 = 250, 7, 0.0123, -0.035
    proc, ctx = ros(
        44,
        _plant_args(
            ticks=ticks,
            seed=seed,
            wait_for_subscribers=1,
            peer_timeout_s=20.0,
            **{"x.initial_position_m": x0, "y.initial_position_m": y0},
        ),
    )
    node = rclpy.create_node("plant_tester", context=ctx)
    pubs = {a: node.create_publisher(JointState, f"/axis_{a}/command", LOCKSTEP_QOS) for a in "xy"}
    feedback: list[JointState] = []
    true_state: list[JointState] = []
    clocks: list[int] = []

    def on_feedback(msg: JointState) -> None:
        feedback.append(msg)
        k = msg.header.stamp.sec * 1000 + msg.header.stamp.nanosec // 1_000_000
        for a, u in _commands(k).items():
            cmd = JointState(name=[a], effort=[u])
            cmd.header.stamp = msg.header.stamp
            pubs[a].publish(cmd)

    node.create_subscription(JointState, "/drive/feedback", on_feedback, LOCKSTEP_QOS)
    node.create_subscription(JointState, "/drive/true_state", true_state.append, RECORD_QOS)
    node.create_subscription(
        Clock, "/clock", lambda c: clocks.append(c.clock.sec * 10**9 + c.clock.nanosec), LOCKSTEP_QOS
    )
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    assert spin_until(executor, lambda: len(clocks) == ticks + 1 and len(true_state) == ticks, 40.0), (
        f"{len(clocks)} clocks, {len(feedback)} feedbacks; plant said:\n{proc.stop()[1]}"
    )
    spin_until(executor, lambda: False, 0.3)  # nothing more may arrive
    code, out = proc.stop()
    assert code == 0, out

    # /clock: 0, 1, ..., ticks (ms), each once, in order; feedback stamps likewise.
    assert clocks == [k * 1_000_000 for k in range(ticks + 1)]
    stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in feedback]
    assert stamps == [k * 1_000_000 for k in range(ticks)]

    # Independent in-process computation: the core stepped with the same parameters, seed and commands.
    plant = DrivePlant({"x": X_AXIS, "y": Y_AXIS}, 0.001, seed, substeps=10)
    plant.set_positions_mm({"x": x0 * 1e3, "y": y0 * 1e3})
    count_m = 10.0 / 4096 * 1e-3
    moved = False
    for k in range(ticks):
        fb, tr = feedback[k], true_state[k]
        assert list(fb.name) == ["x", "y"]
        for i, a in enumerate("xy"):
            d = plant[a]
            assert fb.position[i] == d.measured_position_mm * 1e-3, (k, a)
            assert fb.velocity[i] == d.measured_velocity_rad_s, (k, a)
            assert tr.position[i] == d.true_position_mm * 1e-3, (k, a)
            assert tr.velocity[i] == d.true_velocity_rad_s, (k, a)
            assert tr.effort[i] == d.disturbance_torque_nm, (k, a)
            counts = fb.position[i] / count_m
            assert abs(counts - round(counts)) < 1e-6, (k, a, counts)
            moved = moved or abs(d.true_velocity_rad_s) > 1.0
        plant.step(_commands(k))
    assert moved, "the commands should have moved the axes"
    assert list(true_state[0].effort) == [0.0, 0.0]


def test_missing_servo_faults_naming_the_axis(ros):
    proc, ctx = ros(45, _plant_args(ticks=100, wait_for_subscribers=1, peer_timeout_s=1.0))
    node = rclpy.create_node("plant_tester", context=ctx)
    pub_x = node.create_publisher(JointState, "/axis_x/command", LOCKSTEP_QOS)
    node.create_publisher(JointState, "/axis_y/command", LOCKSTEP_QOS)  # matched, but never answers

    def on_feedback(msg: JointState) -> None:
        cmd = JointState(name=["x"], effort=[0.0])
        cmd.header.stamp = msg.header.stamp
        pub_x.publish(cmd)

    node.create_subscription(JointState, "/drive/feedback", on_feedback, LOCKSTEP_QOS)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    assert spin_until(executor, lambda: proc.p.poll() is not None, 20.0), "plant did not fault"
    code, out = proc.stop()
    assert code == 3, out
    assert "FAULT at tick 0" in out and "/axis_y/command (axis y)" in out
    assert "axis x)" not in out.split("FAULT", 1)[1].splitlines()[0]


def test_waits_for_the_true_state_readers_then_settles_before_tick_0(ros):
    # Three feedback readers for two axes: the third (a monitor or recorder) must read the true state too.
    proc, ctx = ros(48, _plant_args(ticks=5, wait_for_subscribers=3, peer_timeout_s=20.0))
    node = rclpy.create_node("plant_tester", context=ctx)
    for a in "xy":
        node.create_publisher(JointState, f"/axis_{a}/command", LOCKSTEP_QOS)
    feedback_at: list[float] = []
    for _ in range(3):
        node.create_subscription(
            JointState, "/drive/feedback", lambda m: feedback_at.append(time.monotonic()), LOCKSTEP_QOS
        )
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    assert not spin_until(executor, lambda: bool(feedback_at), 2.0), (
        "tick 0 before /drive/true_state had a reader"
    )
    subscribed_at = time.monotonic()
    node.create_subscription(JointState, "/drive/true_state", lambda m: None, RECORD_QOS)
    assert spin_until(executor, lambda: bool(feedback_at), 20.0), "no tick 0 once every reader was there"
    assert feedback_at[0] - subscribed_at >= 0.29  # START_SETTLE_S after the last match, at least
    code, out = proc.stop()
    assert code == 0, out


def test_sigint_exits_cleanly_while_waiting_for_peers(ros):
    proc, _ = ros(46, _plant_args(ticks=10))
    time.sleep(2.0)
    assert proc.p.poll() is None
    t0 = time.monotonic()
    code, out = proc.stop(signal.SIGINT)
    assert code == 0, out
    assert time.monotonic() - t0 < 4.0


def test_rejects_bad_clock_mode(ros):
    proc, _ = ros(47, _plant_args(clock_mode="fast"))
    code, out = proc.stop(signal.SIGCONT, timeout=20.0)
    assert code == 2 and "clock_mode" in out
