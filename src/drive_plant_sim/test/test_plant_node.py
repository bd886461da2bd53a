"""The plant node at topic level: a subprocess `plant`, driven by a test node that plays the servos.

Checks: the feedback equals, bit for bit, an in-process DrivePlant stepped with the same parameters
(a machine key given as a ROS parameter included), seed and commands; the encoder reading is a whole
number of counts (10/4096 mm); /clock advances exactly one tick per command set and ends with ticks·Ts,
and the final /diagnostics says the run finished; by default the plant waits for one feedback reader per
axis (its servos) only; a missing servo faults naming its axis (exit code 3), and so does a NaN
command, refused naming its axis and tick (it never reaches the DAC); a plant without its peers says
again and again what it waits for, and waits for readers of the true state beyond the servos;
SIGINT exits cleanly; bad parameters are refused with one line naming them (exit code 2); the e-stop
latches and a reset does not restart anything; a recorder lagging `recorder_max_lag_ticks` behind holds
the tick, one whose counts stand still is given up with a warning. Each test runs on its own
ROS_DOMAIN_ID (40-49).
"""

from __future__ import annotations

import dataclasses
import re
import time

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from cnc_ros.contract import encode_recorder_progress, reader_qos, topic
from cnc_ros.harness import find_executable, node_processes, spin_until
from drive_plant_sim.drive import DrivePlant

from .conftest import X_AXIS, Y_AXIS

PLANT = find_executable("plant", "drive_plant_sim")
COMMAND_QOS = topic("/axis_{axis}/command").qos
#: Generous bounds for a busy two-core machine: start-up of a node process, a whole short run.
START_TIMEOUT_S = 60.0


@pytest.fixture
def ros(monkeypatch):
    """A private rclpy context per started node; every process is stopped at the end."""
    with node_processes(monkeypatch, range(40, 50)) as start:
        yield start


def _plant_args(**params) -> list[str]:
    args = [PLANT, "--ros-args"]
    for k, v in params.items():
        args += ["-p", f"{k}:={v}"]
    return args


def _commands(k: int) -> dict[str, float]:
    """Test commands: a step then a reversal, enough to break away, move and stick again."""
    return {"x": 1.5 if k < 120 else -0.8, "y": -1.2 if k < 90 else 0.3}


def _executor(node, ctx) -> SingleThreadedExecutor:
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    return executor


def _call(executor, client, request, repeatable: bool = False):
    """The service's answer to ``request``, spinning ``executor`` meanwhile; fails naming the service.

    A service that has not yet matched this client's response reader drops its answer (FastDDS: "failed
    to send response"). A ``repeatable`` request, one that changes nothing when asked twice, is then
    asked again, up to five times; any other is asked once, with the whole start-up timeout to answer.
    """
    assert client.wait_for_service(timeout_sec=START_TIMEOUT_S), client.srv_name
    for _ in range(5 if repeatable else 1):
        future = client.call_async(request)
        if spin_until(executor, future.done, 5.0 if repeatable else START_TIMEOUT_S):
            return future.result()
    raise AssertionError(f"no answer from {client.srv_name}")


def test_feedback_matches_in_process_plant_bit_for_bit(ros):
    ticks, seed, x0, y0, inertia_x = 250, 7, 0.0123, -0.035, 0.0091
    proc, ctx = ros(
        44,
        _plant_args(
            ticks=ticks,
            seed=seed,
            peer_timeout_s=60.0,
            initial_positions_m=f"[{x0}, {y0}]",
            **{"axes.x.inertia_kg_m2": inertia_x},
        ),
    )
    node = rclpy.create_node("plant_tester", context=ctx)
    pubs = {a: node.create_publisher(JointState, f"/axis_{a}/command", COMMAND_QOS) for a in "xy"}
    feedback: list[JointState] = []
    true_state: list[JointState] = []
    clocks: list[int] = []
    diagnostics: list[DiagnosticArray] = []

    def on_feedback(msg: JointState) -> None:
        feedback.append(msg)
        k = msg.header.stamp.sec * 1000 + msg.header.stamp.nanosec // 1_000_000
        for a, u in _commands(k).items():
            cmd = JointState(name=[a], effort=[u])
            cmd.header.stamp = msg.header.stamp
            pubs[a].publish(cmd)

    # Two feedback readers, as two servos: the default wait_for_subscribers (0) needs one per axis.
    node.create_subscription(JointState, "/drive/feedback", on_feedback, reader_qos("/drive/feedback"))
    node.create_subscription(JointState, "/drive/feedback", lambda m: None, reader_qos("/drive/feedback"))
    node.create_subscription(
        JointState, "/drive/true_state", true_state.append, reader_qos("/drive/true_state")
    )
    node.create_subscription(
        Clock,
        "/clock",
        lambda c: clocks.append(c.clock.sec * 10**9 + c.clock.nanosec),
        reader_qos("/clock"),
    )
    node.create_subscription(DiagnosticArray, "/diagnostics", diagnostics.append, reader_qos("/diagnostics"))
    executor = _executor(node, ctx)
    done = lambda: len(clocks) == ticks + 1 and len(true_state) == ticks and diagnostics  # noqa: E731
    assert spin_until(executor, done, START_TIMEOUT_S + 60.0), (
        f"{len(clocks)} clocks, {len(feedback)} feedbacks; plant said:\n{proc.stop()[1]}"
    )
    code, out = proc.stop()
    assert code == 0, out

    # /clock: 0, 1, ..., ticks (ms), each once, in order; feedback stamps likewise.
    assert clocks == [k * 1_000_000 for k in range(ticks + 1)]
    stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in feedback]
    assert stamps == [k * 1_000_000 for k in range(ticks)]
    status = diagnostics[-1].status[0]
    assert status.message == "run finished"
    assert {kv.key: kv.value for kv in status.values}["ticks"] == str(ticks)

    # Independent in-process computation: the core stepped with the same parameters, seed and commands.
    x_axis = dataclasses.replace(X_AXIS, inertia_kg_m2=inertia_x)
    plant = DrivePlant({"x": x_axis, "y": Y_AXIS}, 0.001, seed, substeps=10)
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
    pub_x = node.create_publisher(JointState, "/axis_x/command", COMMAND_QOS)
    node.create_publisher(JointState, "/axis_y/command", COMMAND_QOS)  # matched, but never answers

    def on_feedback(msg: JointState) -> None:
        cmd = JointState(name=["x"], effort=[0.0])
        cmd.header.stamp = msg.header.stamp
        pub_x.publish(cmd)

    node.create_subscription(JointState, "/drive/feedback", on_feedback, reader_qos("/drive/feedback"))
    executor = _executor(node, ctx)
    assert spin_until(executor, lambda: proc.poll() is not None, START_TIMEOUT_S), "plant did not fault"
    code, out = proc.stop()
    assert code == 3, out
    assert "FAULT at tick 0" in out and "/axis_y/command (axis y)" in out
    assert "axis x)" not in out.split("FAULT", 1)[1].splitlines()[0]


def _reports(proc) -> list[str]:
    return [line for line in proc.output().splitlines() if "waiting for peers" in line]


def test_plant_without_servos_says_what_it_waits_for_again_and_again(ros):
    proc, ctx = ros(46, _plant_args(ticks=10))
    executor = _executor(rclpy.create_node("plant_tester", context=ctx), ctx)
    assert spin_until(executor, lambda: len(_reports(proc)) >= 2, START_TIMEOUT_S), proc.output()
    for line in _reports(proc)[:2]:
        assert "/drive/feedback readers 0/2" in line, line  # one reader per axis: the servos
        assert "/axis_x/command (axis x)" in line and "/axis_y/command (axis y)" in line, line
        assert "true_state" not in line, line  # nothing beyond the servos by default
    assert proc.poll() is None, "startup_timeout_s 0 waits for ever"
    code, out = proc.stop()
    assert code == 0, out


def test_waits_for_the_true_state_readers_then_settles_before_tick_0(ros):
    # Three feedback readers for two axes: the third (a monitor or recorder) must read the true state too.
    proc, ctx = ros(47, _plant_args(ticks=5, wait_for_subscribers=3, peer_timeout_s=60.0))
    node = rclpy.create_node("plant_tester", context=ctx)
    for a in "xy":
        node.create_publisher(JointState, f"/axis_{a}/command", COMMAND_QOS)
    feedback_at: list[float] = []
    for _ in range(3):
        node.create_subscription(
            JointState,
            "/drive/feedback",
            lambda m: feedback_at.append(time.monotonic()),
            reader_qos("/drive/feedback"),
        )
    executor = _executor(node, ctx)
    # The plant saw every other peer and says it waits for the true-state reader alone.
    only_true_state = re.compile(r"missing /drive/true_state readers 0/1$")
    assert spin_until(
        executor, lambda: any(only_true_state.search(line) for line in _reports(proc)), START_TIMEOUT_S
    ), proc.output()
    assert not feedback_at and "starting at tick 0" not in proc.output()
    subscribed_at = time.monotonic()
    node.create_subscription(JointState, "/drive/true_state", lambda m: None, reader_qos("/drive/true_state"))
    assert spin_until(executor, lambda: bool(feedback_at), START_TIMEOUT_S), proc.output()
    assert feedback_at[0] - subscribed_at >= 0.29  # the 0.3 s settle after the last match, at least
    code, out = proc.stop()
    assert code == 0, out


def test_sigint_exits_cleanly_while_waiting_for_peers(ros):
    proc, ctx = ros(48, _plant_args(ticks=10))
    executor = _executor(rclpy.create_node("plant_tester", context=ctx), ctx)
    assert spin_until(executor, lambda: bool(_reports(proc)), START_TIMEOUT_S), proc.output()
    code, out = proc.stop()  # SIGINT; SIGTERM or SIGKILL would give a negative code
    assert code == 0, out


@pytest.mark.parametrize(
    ("params", "named"),
    [
        ({"clock_mode": "fast"}, "clock_mode"),
        ({"initial_positions_m": "[0.01]"}, "initial_positions_m"),
        ({"axes.y.inertia_kg_m2": -0.1}, "axes.y.inertia_kg_m2"),
    ],
)
def test_rejects_bad_parameters_with_one_line(ros, params, named):
    proc, _ = ros(49, _plant_args(**params))
    code = proc.wait(timeout=START_TIMEOUT_S)
    lines = proc.output().strip().splitlines()
    assert code == 2, lines
    assert len(lines) == 1 and lines[0].startswith("plant: parameter ") and named in lines[0], lines


def _watch_amplifiers(node, on_feedback, speeds: list[float], statuses: list[str]) -> None:
    """Two feedback readers (the servos: ``on_feedback`` answers), |x velocity| per tick into
    ``speeds``, the plant's ``plant/amplifiers`` statuses into ``statuses``."""
    node.create_subscription(JointState, "/drive/feedback", on_feedback, reader_qos("/drive/feedback"))
    node.create_subscription(JointState, "/drive/feedback", lambda m: None, reader_qos("/drive/feedback"))
    on_true = lambda m: speeds.append(abs(m.velocity[0]))  # noqa: E731
    node.create_subscription(JointState, "/drive/true_state", on_true, reader_qos("/drive/true_state"))
    node.create_subscription(
        DiagnosticArray,
        "/diagnostics",
        lambda m: statuses.extend(s.message for s in m.status if s.name == "plant/amplifiers"),
        reader_qos("/diagnostics"),
    )


def test_estop_latches_reset_needs_no_fault_start_enables_again(ros):
    """The enable services of a running lockstep plant (drive_plant_sim.enable): an e-stop turns the
    amplifiers off at once (the driven axes coast: their speed falls although the commands push on);
    a start is refused until a reset; after a servo's trip a reset is refused (its fault input stays)."""
    from std_srvs.srv import Trigger

    proc, ctx = ros(43, _plant_args(ticks=0, peer_timeout_s=60.0))
    node = rclpy.create_node("plant_tester", context=ctx)
    pubs = {a: node.create_publisher(JointState, f"/axis_{a}/command", COMMAND_QOS) for a in "xy"}
    speeds: list[float] = []  # |true velocity| of x per tick
    statuses: list[str] = []

    def on_feedback(msg: JointState) -> None:
        for a in "xy":  # 3 V on both: far above static friction, the axes accelerate while enabled
            cmd = JointState(name=[a], effort=[3.0])
            cmd.header.stamp = msg.header.stamp
            pubs[a].publish(cmd)

    _watch_amplifiers(node, on_feedback, speeds, statuses)
    executor = _executor(node, ctx)
    clients = {
        name: node.create_client(Trigger, f"/plant/{name}")
        for name in ("estop", "reset", "start", "disable_amplifiers")
    }

    def call(name: str) -> Trigger.Response:
        return _call(executor, clients[name], Trigger.Request())  # each changes the latch: asked once

    assert spin_until(executor, lambda: len(speeds) > 100, START_TIMEOUT_S), proc.stop()[1]
    assert call("estop").success
    assert spin_until(executor, lambda: len(statuses) == 1, START_TIMEOUT_S)
    stop_tick = int(re.search(r"disabled at tick (\d+) \(estop\)", statuses[0]).group(1))
    assert spin_until(executor, lambda: len(speeds) > stop_tick + 50, START_TIMEOUT_S)
    coasting = speeds[stop_tick + 1 : stop_tick + 50]
    assert all(b <= a for a, b in zip(coasting[:-1], coasting[1:], strict=True)), (
        "no torque: friction only slows it"
    )
    assert speeds[stop_tick] > speeds[stop_tick + 49]
    refused = call("start")
    assert not refused.success and refused.message == "latched by e-stop: reset first"
    assert call("reset").message == "ready"
    assert len(statuses) == 1  # a reset alone never enables anything
    assert call("start").message == "running"
    assert spin_until(executor, lambda: len(statuses) == 2, START_TIMEOUT_S)
    assert re.fullmatch(r"amplifiers enabled at tick \d+ \(start\)", statuses[1])
    assert call("disable_amplifiers").success  # a servo's trip
    refused = call("reset")
    assert not refused.success and refused.message == "fault input still active: following_error"
    assert not call("start").success


def test_the_servos_are_told_of_the_amplifiers_between_the_tick_and_the_next_feedback(ros):
    """The plant calls each axis' ``/axis_<a>/amplifiers`` (std_srvs/SetBool) when an e-stop turns the
    amplifiers off and a start turns them on again: after it took the commands of the tick it says the
    change came at, before it publishes the next tick's feedback (what a servo computes its next
    command from), and only on a change."""
    from std_srvs.srv import SetBool, Trigger

    proc, ctx = ros(41, _plant_args(ticks=0, peer_timeout_s=60.0))
    node = rclpy.create_node("plant_tester", context=ctx)
    pubs = {a: node.create_publisher(JointState, f"/axis_{a}/command", COMMAND_QOS) for a in "xy"}
    newest_feedback = [-1]
    told: list[tuple[str, bool, int]] = []  # (axis, enabled, newest feedback tick when told)

    def on_feedback(msg: JointState) -> None:
        newest_feedback[0] = msg.header.stamp.sec * 1000 + msg.header.stamp.nanosec // 1_000_000
        for a in "xy":
            cmd = JointState(name=[a], effort=[1.0])
            cmd.header.stamp = msg.header.stamp
            pubs[a].publish(cmd)

    def serve(axis: str):
        def on_request(request, response):
            told.append((axis, request.data, newest_feedback[0]))
            response.success = True
            return response

        return on_request

    for a in "xy":
        node.create_service(SetBool, f"/axis_{a}/amplifiers", serve(a))
    speeds: list[float] = []
    statuses: list[str] = []
    _watch_amplifiers(node, on_feedback, speeds, statuses)
    executor = _executor(node, ctx)
    clients = {name: node.create_client(Trigger, f"/plant/{name}") for name in ("estop", "reset", "start")}
    assert spin_until(executor, lambda: len(speeds) > 100, START_TIMEOUT_S), proc.stop()[1]
    assert told == []  # nothing changed yet
    assert _call(executor, clients["estop"], Trigger.Request()).success
    assert spin_until(executor, lambda: len(told) == 2 and len(statuses) == 1, START_TIMEOUT_S)
    off_tick = int(re.search(r"disabled at tick (\d+) \(estop\)", statuses[0]).group(1))
    assert sorted(told) == [("x", False, off_tick), ("y", False, off_tick)]
    assert spin_until(executor, lambda: len(speeds) > off_tick + 50, START_TIMEOUT_S)
    assert len(told) == 2  # told once, not every tick
    assert _call(executor, clients["reset"], Trigger.Request()).success
    assert _call(executor, clients["start"], Trigger.Request()).success
    assert spin_until(executor, lambda: len(told) == 4 and len(statuses) == 2, START_TIMEOUT_S)
    on_tick = int(re.search(r"enabled at tick (\d+) \(start\)", statuses[1]).group(1))
    assert sorted(told[2:]) == [("x", True, on_tick), ("y", True, on_tick)]


def test_a_nan_command_is_refused_naming_axis_and_tick_and_never_reaches_the_dac(ros):
    # Issue #9: a NaN effort on /axis_x/command made the plant exit 2 with "DAC command is NaN" (no axis,
    # no tick). Now it is refused (cnc_ros.guard) with a WARN naming the topic, the joint and the value,
    # and, the only command of the tick being refused, the plant faults (exit code 3) naming the tick and
    # the axis, its amplifiers disabled.
    proc, ctx = ros(44, _plant_args(ticks=100, wait_for_subscribers=1, peer_timeout_s=1.0))
    node = rclpy.create_node("plant_tester", context=ctx)
    pubs = {a: node.create_publisher(JointState, f"/axis_{a}/command", COMMAND_QOS) for a in ("x", "y")}

    def on_feedback(msg: JointState) -> None:
        for axis, effort in (("x", float("nan")), ("y", 0.0)):
            cmd = JointState(name=[axis], effort=[effort])
            cmd.header.stamp = msg.header.stamp
            pubs[axis].publish(cmd)

    node.create_subscription(JointState, "/drive/feedback", on_feedback, reader_qos("/drive/feedback"))
    executor = _executor(node, ctx)
    assert spin_until(executor, lambda: proc.poll() is not None, START_TIMEOUT_S), "plant did not fault"
    code, out = proc.stop()
    assert code == 3, out
    assert "/axis_x/command: effort [nan] of joints ['x']: rejected (non-finite)" in out, out
    assert "FAULT at tick 0" in out and "/axis_x/command (axis x) was rejected" in out, out
    assert "amplifiers disabled at tick 0 (fault)" in out, out
    assert "DAC command is NaN" not in out and "Traceback" not in out, out


def test_a_lagging_recorder_holds_the_tick_and_a_silent_one_is_given_up_with_a_warning(ros):
    # A recorder's /recorder/progress played by the test: counts it controls. The plant publishes tick k
    # only while k - counts <= recorder_max_lag_ticks; counts that stand still for peer_timeout_s while
    # it waits are given up (a WARN on /diagnostics) and the run goes on to its end.
    ticks, lag, silence_s = 2000, 300, 6.0
    proc, ctx = ros(42, _plant_args(ticks=ticks, recorder_max_lag_ticks=lag, peer_timeout_s=silence_s))
    node = rclpy.create_node("plant_tester", context=ctx)
    pubs = {a: node.create_publisher(JointState, f"/axis_{a}/command", COMMAND_QOS) for a in "xy"}
    progress_pub = node.create_publisher(String, "/recorder/progress", topic("/recorder/progress").qos)
    clocks: list[int] = []
    diagnostics: list[DiagnosticArray] = []
    recorded = [0]

    def on_feedback(msg: JointState) -> None:
        for a in "xy":
            pubs[a].publish(JointState(header=msg.header, name=[a], effort=[0.0]))

    def publish_progress() -> None:
        counts = {"/drive/feedback": recorded[0]}
        progress_pub.publish(String(data=encode_recorder_progress(counts, {"/drive/feedback": 1})))

    node.create_subscription(JointState, "/drive/feedback", on_feedback, reader_qos("/drive/feedback"))
    node.create_subscription(JointState, "/drive/feedback", lambda m: None, reader_qos("/drive/feedback"))
    node.create_subscription(
        Clock,
        "/clock",
        lambda c: clocks.append(c.clock.sec * 1000 + c.clock.nanosec // 10**6),
        reader_qos("/clock"),
    )
    node.create_subscription(DiagnosticArray, "/diagnostics", diagnostics.append, reader_qos("/diagnostics"))
    timer = node.create_timer(0.05, publish_progress)
    executor = _executor(node, ctx)

    def holds_at(tick: int) -> bool:
        """No new /clock for 1 s, the last one ``tick``."""
        n = len(clocks)
        spin_until(executor, lambda: len(clocks) > n, 1.0)
        return len(clocks) == n and clocks and clocks[-1] == tick

    assert spin_until(executor, lambda: len(clocks) > 0, START_TIMEOUT_S), proc.stop()[1]
    assert spin_until(executor, lambda: holds_at(lag), 30.0), (clocks[-1], proc.stop()[1])
    recorded[0] = 1000  # the recorder caught up to tick 1000: 300 more ticks
    assert spin_until(executor, lambda: holds_at(1000 + lag), 5.0), (clocks[-1], proc.stop()[1])
    timer.cancel()  # the recorder stops reporting: after silence_s the plant runs on without it
    finished = lambda: any(s.message == "run finished" for d in diagnostics for s in d.status)  # noqa: E731
    assert spin_until(executor, finished, silence_s + 30.0), (clocks[-1], proc.stop()[1])
    code, out = proc.stop()
    assert code == 0, out
    assert clocks == list(range(ticks + 1))  # every tick once, in order: held, never skipped
    statuses = [s for d in diagnostics for s in d.status]
    given_up = [s for s in statuses if s.name == "plant/recorder"]
    assert len(given_up) == 1 and "stood at 1000 for 6 s" in given_up[0].message
    closing = {kv.key: kv.value for kv in statuses[-1].values}
    assert closing["recorder_waits"] == "2" and closing["ticks"] == str(ticks)


def test_lifecycle_configure_activate_deactivate_with_the_standard_services(ros):
    """autostart off (as cnc run starts it): no tick before configure and activate, whatever the peers;
    ~/start refused while inactive; deactivate disables the amplifiers (the axes coast, the ticks go on);
    the states and transitions are rclpy's standard ones (lifecycle_msgs)."""
    from lifecycle_msgs.msg import State, Transition, TransitionEvent
    from lifecycle_msgs.srv import ChangeState, GetState
    from std_srvs.srv import Trigger

    proc, ctx = ros(46, _plant_args(ticks=0, peer_timeout_s=60.0, autostart=False))
    node = rclpy.create_node("plant_tester", context=ctx)
    pubs = {a: node.create_publisher(JointState, f"/axis_{a}/command", COMMAND_QOS) for a in "xy"}
    ticks: list[int] = []
    speeds: list[float] = []
    statuses: list[str] = []

    def on_feedback(msg: JointState) -> None:
        ticks.append(msg.header.stamp.nanosec // 10**6 + 1000 * msg.header.stamp.sec)
        for a in "xy":
            pubs[a].publish(JointState(header=msg.header, name=[a], effort=[3.0]))

    _watch_amplifiers(node, on_feedback, speeds, statuses)
    executor = _executor(node, ctx)
    change = node.create_client(ChangeState, "/plant/change_state")
    get_state = node.create_client(GetState, "/plant/get_state")
    start = node.create_client(Trigger, "/plant/start")

    reached: list[int] = []  # the goal state of each transition event
    node.create_subscription(
        TransitionEvent, "/plant/transition_event", lambda m: reached.append(m.goal_state.id), 10
    )

    def call(client, request):
        return _call(executor, client, request, repeatable=True)  # get_state, and start while inactive

    def state() -> int:
        return call(get_state, GetState.Request()).current_state.id

    def transition(transition_id: int, goal: int) -> bool:
        """The transition's answer, or its event if the answer was lost."""
        assert change.wait_for_service(timeout_sec=START_TIMEOUT_S)
        n = len(reached)
        future = change.call_async(ChangeState.Request(transition=Transition(id=transition_id)))
        assert spin_until(executor, lambda: future.done() or goal in reached[n:], START_TIMEOUT_S)
        return goal in reached[n:] or future.result().success

    assert state() == State.PRIMARY_STATE_UNCONFIGURED
    assert not call(start, Trigger.Request()).success  # not active: no amplifiers to start
    spin_until(executor, lambda: bool(ticks), 2.0)
    assert ticks == []  # peers matched, but unconfigured: no tick
    inactive, active = State.PRIMARY_STATE_INACTIVE, State.PRIMARY_STATE_ACTIVE
    assert transition(Transition.TRANSITION_CONFIGURE, inactive) and state() == inactive
    spin_until(executor, lambda: bool(ticks), 1.0)
    assert ticks == []
    assert transition(Transition.TRANSITION_ACTIVATE, active) and state() == active
    assert spin_until(executor, lambda: len(ticks) > 200, START_TIMEOUT_S), proc.stop()[1]
    assert ticks[:200] == list(range(200))
    assert transition(Transition.TRANSITION_DEACTIVATE, inactive) and state() == inactive
    assert spin_until(executor, lambda: bool(statuses), START_TIMEOUT_S)
    off = int(re.fullmatch(r"amplifiers disabled at tick (\d+) \(stop\)", statuses[0]).group(1))
    assert spin_until(executor, lambda: len(speeds) > off + 50, START_TIMEOUT_S)  # the ticks go on
    coasting = speeds[off + 1 : off + 50]
    assert all(b <= a for a, b in zip(coasting[:-1], coasting[1:], strict=True)), "friction only slows it"
    assert transition(Transition.TRANSITION_ACTIVATE, active)  # a new activation: the amplifiers on again
    assert state() == active and call(start, Trigger.Request()).message == "running"
    code, out = proc.stop()
    assert code == 0, out


def test_wall_clock_watchdog_disables_the_amplifiers_within_20_ms_of_a_silent_servo(ros):
    """Wall clock, command_watchdog_ms 20: the servo of x falls silent after its command of tick 300
    while y's go on; the plant faults naming x once x has been silent long enough that one more period
    would pass 20 ms (measured by the plant from the arrival of x's last command), amplifiers off at
    that tick, and exits 3."""
    silent_after = 300
    args = _plant_args(ticks=0, clock_mode="wall", command_watchdog_ms=20.0, peer_timeout_s=60.0)
    proc, ctx = ros(48, args)
    node = rclpy.create_node("plant_tester", context=ctx)
    pubs = {a: node.create_publisher(JointState, f"/axis_{a}/command", COMMAND_QOS) for a in "xy"}
    faults: list[dict[str, str]] = []
    amplifiers: list[str] = []

    def on_feedback(msg: JointState) -> None:
        k = msg.header.stamp.sec * 1000 + msg.header.stamp.nanosec // 10**6
        for a in "xy" if k <= silent_after else "y":
            pubs[a].publish(JointState(header=msg.header, name=[a], effort=[0.0]))

    def on_diagnostics(msg: DiagnosticArray) -> None:
        for s in msg.status:
            values = {kv.key: kv.value for kv in s.values}
            if s.name == "plant" and "tick" in values and "no command" in s.message:
                faults.append({"message": s.message, **values})
            elif s.name == "plant/amplifiers":
                amplifiers.append(s.message)

    node.create_subscription(JointState, "/drive/feedback", on_feedback, reader_qos("/drive/feedback"))
    node.create_subscription(JointState, "/drive/feedback", lambda m: None, reader_qos("/drive/feedback"))
    node.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, reader_qos("/diagnostics"))
    executor = _executor(node, ctx)
    assert spin_until(executor, lambda: bool(faults) and bool(amplifiers), START_TIMEOUT_S), proc.stop()[1]
    fault = faults[0]
    found = re.fullmatch(
        r"no command on /axis_x/command \(axis x\) for ([0-9.]+) ms at tick (\d+) "
        r"\(command_watchdog_ms = 20\): its last was for tick (\d+)",
        fault["message"],
    )
    assert found, fault
    silence_ms, at, last_x = float(found.group(1)), int(found.group(2)), int(found.group(3))
    # Never before 19 ms (one period short of the limit); at most 20 when the plant's timer tick came on
    # time, a little more when this host made it late (the plant is not real-time here).
    assert last_x <= silent_after and silence_ms > 19.0, fault
    assert at - last_x >= 19 and int(fault["tick"]) == at, fault
    off = int(re.fullmatch(r"amplifiers disabled at tick (\d+) \(fault\)", amplifiers[0]).group(1))
    assert off == at
    assert proc.p.wait(timeout=30) == 3
