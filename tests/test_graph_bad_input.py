"""Malformed messages injected on every input topic of a running `cnc run` graph: refused, counted, safe.

A test publisher in this process, on the graph's ROS_DOMAIN_ID, follows ``/clock`` and injects on each
input topic of the nodes (``/axis_x/command`` of the plant; ``/drive/feedback`` and ``/cnc/reference`` of
the servos and the monitor; ``/drive/true_state`` of the monitor; ``/clock`` of the interpolator) a NaN, a
wrong-length, a wrong-name message stamped at the current tick and a good-looking one stamped 100 ticks in
the past and 3 000 in the future (a copy of the reference of its tick). Each node refuses them
(cnc_ros.guard) and reports the counts on /diagnostics; the good message of each tick still comes, so
the run completes with the engine's metrics. When the only command of a tick is the bad one (a servo
killed right after a NaN command of its own: a stopped servo), the plant faults within 2 s naming it,
with the amplifiers disabled, and `cnc run` exits non-zero. Own ROS_DOMAIN_IDs 171-172.
"""

import json
import math
import os
import signal
import time

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from cnc_bringup.engine import Engine
from cnc_core.config import load_config
from cnc_core.timebase import period_ns, stamp_to_tick, tick_to_stamp
from cnc_interpolator.build import build_interpolator, load_program
from cnc_interpolator.lookahead import Program
from cnc_ros.contract import reader_qos, topic
from cnc_ros.harness import domain_processes

from node_harness import cnc_run, kill_what_is_left, wait_gone

pytestmark = pytest.mark.slow

STRATEGY = "ppc+dc"
#: A slow square of 10 mm sides at F300 (5 mm/s): about 8 s of motion, several seconds of lockstep, so
#: that the injection lands mid-run whatever the machine's load.
PROGRAM = "G21 G90 G94\nG1 X10 F300\nG1 Y10\nG1 X0\nG1 Y0\nM2\n"
PERIOD_NS = period_ns(load_config().sample_period_s)


class Injector:
    """A driver node on the graph's domain: follows /clock, collects /diagnostics, publishes bad input."""

    def __init__(self, domain: int) -> None:
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node("injector", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.tick = -1
        self.command_tick: dict[str, int] = {}  #: axis -> the newest tick its servo commanded
        self.statuses: list = []
        self.node.create_subscription(Clock, "/clock", self._on_clock, reader_qos("/clock", depth=1))
        self.node.create_subscription(
            DiagnosticArray, "/diagnostics", self._on_diagnostics, reader_qos("/diagnostics")
        )
        self.pubs = {}

    def _on_clock(self, msg: Clock) -> None:
        self.tick = max(self.tick, stamp_to_tick(msg.clock.sec, msg.clock.nanosec, PERIOD_NS))

    def follow_commands(self, axes) -> None:
        """Track the newest tick each servo of ``axes`` commanded."""
        for axis in axes:
            self.node.create_subscription(
                JointState,
                f"/axis_{axis}/command",
                lambda msg, axis=axis: self._on_command(axis, msg),
                reader_qos("/axis_{axis}/command"),
            )

    def _on_command(self, axis: str, msg: JointState) -> None:
        tick = stamp_to_tick(msg.header.stamp.sec, msg.header.stamp.nanosec, PERIOD_NS)
        self.command_tick[axis] = max(self.command_tick.get(axis, -1), tick)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        self.statuses += [(s.name, s.message, {kv.key: kv.value for kv in s.values}) for s in msg.status]

    def publisher(self, msg_type, name: str):
        if name not in self.pubs:
            spec = topic("/axis_{axis}/command" if name.endswith("/command") else name)
            self.pubs[name] = self.node.create_publisher(msg_type, name, spec.qos)
        return self.pubs[name]

    def spin_until(self, condition, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if condition():
                return True
            self.executor.spin_once(timeout_sec=0.01)
        return condition()

    def joint_state(self, name: str, tick: int, names, position=(), velocity=(), effort=()) -> None:
        msg = JointState(name=list(names), position=list(position), velocity=list(velocity))
        msg.effort = list(effort)
        msg.header.stamp.sec, msg.header.stamp.nanosec = tick_to_stamp(tick, PERIOD_NS)
        self.publisher(JointState, name).publish(msg)

    def rejected(self, node: str) -> dict[str, str]:
        """The newest counts the node published (empty if none)."""
        found = [v for n, _m, v in self.statuses if n == f"{node}/rejected_input"]
        return found[-1] if found else {}

    def close(self) -> None:
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


def _interpolator_reference(path: str):
    """The reference the interpolator of `cnc run` sends for each tick (it starts at tick 0),
    ``reference(k) -> (position_m, velocity_m_s)``, and the number of ticks of the program."""
    config = load_config()
    program = Program(path, build_interpolator(path, config, load_program(path, config)))
    program.start_tick = 0
    return program.reference, program.num_samples


def _inject_everywhere(inj: Injector, reference) -> int:
    """Bad messages on every input topic at the current tick; returns how many went to /axis_x/command.

    The good-looking references carry the interpolator's own values of their ticks: which copy of a
    tick a reader meets first depends on the load (the niced recorder ran more than 3 500 ticks behind
    the clock on a CI machine, and the analysis of its bag takes the first copy it holds, as the nodes
    do), so each reader refuses exactly one of the two and the run stays the engine's whatever the
    order. Copies of other values must not be taken: the commands and the feedback stamped ahead
    show that."""
    k = inj.tick
    nan = math.nan
    bad_joint_states = [
        # (topic, names, position, velocity, effort) per defect; stamped at k unless said otherwise.
        ("/axis_x/command", ["x"], (), (), (nan,)),
        ("/axis_x/command", ["x"], (), (), (0.1, 0.2)),
        ("/axis_x/command", ["q"], (), (), (0.1,)),
        ("/drive/feedback", ["x", "y"], (nan, nan), (0.0, 0.0), ()),
        ("/drive/feedback", ["x", "y"], (0.0,), (0.0, 0.0), ()),
        ("/drive/feedback", ["x", "q"], (0.0, 0.0), (0.0, 0.0), ()),
        ("/cnc/reference", ["x", "y"], (math.inf, nan), (0.0, 0.0), ()),
        ("/cnc/reference", ["x", "y"], (0.0, 0.0, 0.0), (0.0, 0.0), ()),
        ("/cnc/reference", ["u", "v"], (0.0, 0.0), (0.0, 0.0), ()),
        ("/drive/true_state", ["x", "y"], (nan, 0.0), (0.0, 0.0), (0.0, 0.0)),
        ("/drive/true_state", ["x"], (0.0,), (0.0,), (0.0,)),
    ]
    for name, names, position, velocity, effort in bad_joint_states:
        inj.joint_state(name, k, names, position, velocity, effort)
    # Good-looking messages stamped out of order: the past and the future.
    # The future far enough ahead to stay the future: the lockstep runs up to 3 ticks a millisecond, and
    # by the time a copy stamped k + 300 arrived, the plant had once come within 20 ticks of it (a stray
    # that near is taken as the real message would be: README "Reliability").
    for tick in (k - 100, k + FUTURE_TICKS):
        inj.joint_state("/axis_x/command", tick, ["x"], (), (), (0.5,))
        inj.joint_state("/drive/feedback", tick, ["x", "y"], (0.01, 0.01), (1.0, 1.0))
        position, velocity = reference(max(tick, 0) - 50)
        inj.joint_state("/cnc/reference", max(tick, 0) - 50, ["x", "y"], position, velocity)
        clock = Clock()
        clock.clock.sec, clock.clock.nanosec = tick_to_stamp(tick, PERIOD_NS)
        inj.publisher(Clock, "/clock").publish(clock)
    return 5


@pytest.fixture
def program(tmp_path):
    path = tmp_path / "square.ngc"
    path.write_text(PROGRAM)
    return str(path)


def _wait_mid_run(inj: Injector, proc) -> None:
    """Spin until the graph's clock reaches MID_RUN_TICK; fail with `cnc run`'s stderr if it exits."""
    reached = inj.spin_until(lambda: inj.tick >= MID_RUN_TICK or proc.poll() is not None, 120.0)
    if proc.poll() is not None:
        _, err = proc.communicate()
        pytest.fail(f"cnc run exited {proc.returncode} before tick {MID_RUN_TICK} (seen: {inj.tick}):\n{err}")
    assert reached, f"the graph's /clock did not reach tick {MID_RUN_TICK} in 120 s (seen: {inj.tick})"


#: Injections wait for this tick: mid-run, past the start-up, whose first ticks stand still now and then
#: (a NaN feedback of tick 0 met a servo still waiting for the reference of its good one; one of tick 70
#: came 0.5 s before the good one, then the whole grace), and before tick 5 000, from which the plant may
#: hold a tick for the recorder.
MID_RUN_TICK = 2000
#: How far ahead of the tick it read the injector stamps its future copies.
FUTURE_TICKS = 3000


def test_bad_input_on_every_topic_is_rejected_counted_and_the_run_completes_as_the_engine(program):
    domain = 171
    expected = Engine(load_config(), program, STRATEGY).run().summary()
    reference, reference_ticks = _interpolator_reference(program)
    inj = Injector(domain)
    for name in ("/axis_x/command", "/drive/feedback", "/cnc/reference", "/drive/true_state", "/clock"):
        inj.publisher(JointState if name != "/clock" else Clock, name)  # matched while the graph starts
    proc = cnc_run(domain, "--path", program, "--strategy", STRATEGY, "--json")
    try:
        _wait_mid_run(inj, proc)
        assert all(p.get_subscription_count() > 0 for p in inj.pubs.values())
        # The interpolator sends the reference of the future copy's tick too (its copy is then refused,
        # or the interpolator's): the program runs on past it.
        assert inj.tick + FUTURE_TICKS < reference_ticks, (inj.tick, reference_ticks)
        to_plant = _inject_everywhere(inj, reference)
        out, err = proc.communicate(timeout=120)
        inj.spin_until(lambda: False, 0.5)  # the last /diagnostics
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            kill_what_is_left(domain)
        inj.close()
    assert proc.returncode == 0, err
    summary = json.loads(out)
    for key in ("contour_error_um", "tracking_error_um"):
        assert summary[key] == expected[key], key
    plant = inj.rejected("plant")
    assert int(plant["total"]) == to_plant, plant  # the plant's final counts: exact
    assert int(plant["/axis_x/command non-finite"]) == 1 and int(plant["/axis_x/command name"]) == 1
    assert int(plant["/axis_x/command length"]) == 1 and int(plant["/axis_x/command stamp"]) == 2
    for servo in ("axis_x", "axis_y"):
        counts = inj.rejected(servo)
        for key in ("/drive/feedback non-finite", "/drive/feedback length", "/drive/feedback name"):
            assert int(counts.get(key, 0)) == 1, (servo, counts)
        assert int(counts.get("/drive/feedback stamp", 0)) == 2, (servo, counts)
        assert int(counts.get("/cnc/reference stamp", 0)) == 2, (servo, counts)  # one copy of each tick
        assert (
            int(counts.get("/cnc/reference non-finite", 0)) + int(counts.get("/cnc/reference name", 0)) >= 1
        )
    assert inj.rejected("monitor"), "the monitor reported no refusal"
    assert err.count("rejected (") < 60, "refusals are logged at a bounded rate"
    assert wait_gone(domain) == []


def test_a_tick_whose_only_command_was_rejected_stops_the_run_safely_within_2_s(program):
    domain = 172
    inj = Injector(domain)
    inj.follow_commands(("x", "y"))
    inj.publisher(JointState, "/axis_x/command")
    proc = cnc_run(domain, "--path", program, "--strategy", STRATEGY, "--json")
    try:
        _wait_mid_run(inj, proc)
        servo_x = [
            pid
            for pid in domain_processes(domain)
            if b"__ns:=/axis_x" in open(f"/proc/{pid}/cmdline", "rb").read()  # noqa: SIM115
        ]
        assert len(servo_x) == 1
        assert inj.spin_until(
            lambda: inj.publisher(JointState, "/axis_x/command").get_subscription_count(), 10
        )
        # The servo x stops (SIGSTOP: no exit the runner would see); its command of the plant's current
        # tick then comes only from here, and is NaN.
        os.kill(servo_x[0], signal.SIGSTOP)
        last = [inj.tick, time.monotonic()]

        def stalled() -> bool:  # the plant waits at its tick for the stopped servo's command only
            if inj.tick != last[0]:
                last[:] = [inj.tick, time.monotonic()]
            waits_for_x = inj.command_tick.get("x", -1) < inj.tick == inj.command_tick.get("y", -1)
            return waits_for_x and time.monotonic() - last[1] > 0.3

        assert inj.spin_until(stalled, 10.0)
        k = inj.tick
        t0 = time.monotonic()
        inj.joint_state("/axis_x/command", k, ["x"], (), (), (math.nan,))
        reason = f"the only command of tick {k} from /axis_x/command (axis x) was rejected"
        faulted = inj.spin_until(lambda: any(m.startswith(reason) for _n, m, _v in inj.statuses), 10.0)
        fault_s = time.monotonic() - t0
        inj.spin_until(lambda: False, 0.5)  # the amplifiers' status follows the fault's
        os.kill(servo_x[0], signal.SIGCONT)
        out, err = proc.communicate(timeout=60)
    finally:
        for pid in domain_processes(domain):
            os.kill(pid, signal.SIGCONT)
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            kill_what_is_left(domain)
        inj.close()
    assert faulted, err
    print(f"plant fault {fault_s:.3f} s after the rejected command")  # README "Reliability"
    assert fault_s < 2.0, f"the plant faulted {fault_s:.2f} s after the rejected command"
    disabled = [m for n, m, _v in inj.statuses if n == "plant/amplifiers"]
    assert disabled == [f"amplifiers disabled at tick {k} (fault)"]
    assert proc.returncode != 0
    assert "plant exited early with 3" in err and reason in err, err
    assert wait_gone(domain) == []
