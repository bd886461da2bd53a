"""The floor set by the middleware: the lockstep message pattern of the graph with no computation.

One "plant" process publishes ``/clock`` and ``/drive/feedback`` + ``/drive/true_state`` (JointState) for
tick k and waits for ``/axis_x/command`` and ``/axis_y/command`` of tick k from two "servo" processes,
which answer every feedback with a command (+ an ``estimate``), exactly the topics, types and QoS of the
real nodes, through the same :class:`cnc_ros.lockstep.LockstepWaitSet` loop and the same
serialized messages (:mod:`cnc_ros.wire`, raw takes and publishes), but without the plant model
or the controller. The tick rate of this graph bounds the real graph's from above.

    .venv/bin/python bench/middleware_floor.py --ticks 3000 --repeats 5

prints one JSON object: ticks per second and real-time factor (Ts = 1 ms) of each repeat and their median.
It runs on its own ROS_DOMAIN_ID (``--domain``, default 40 + pid % 20) with
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and kills every process it starts (process groups).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import statistics
import subprocess
import sys
import time

AXES = ("x", "y")
PERIOD_NS = 1_000_000


def run_plant(ticks: int, timeout_s: float) -> int:
    import rclpy
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    from cnc_ros.contract import reader_qos, topic
    from cnc_ros.lockstep import LockstepWaitSet
    from cnc_ros.wire import JointStateEncoder, decode_stamp, encode_clock

    rclpy.init()
    node = rclpy.create_node("floor_plant")
    clock_pub = node.create_publisher(Clock, "/clock", topic("/clock").qos)
    fb_pub = node.create_publisher(JointState, "/drive/feedback", topic("/drive/feedback").qos)
    true_pub = node.create_publisher(JointState, "/drive/true_state", topic("/drive/true_state").qos)
    command_qos = reader_qos("/axis_{axis}/command")
    state = {"k": 0, "got": set()}

    def on_command(axis: str, data: bytes) -> None:
        sec, nanosec = decode_stamp(data)
        if sec * 1000 + nanosec // PERIOD_NS == state["k"]:
            state["got"].add(axis)

    subs = [
        node.create_subscription(
            JointState, f"/axis_{a}/command", lambda m, a=a: on_command(a, m), command_qos, raw=True
        )
        for a in AXES
    ]
    n = len(AXES)
    fb_encoder, true_encoder = JointStateEncoder(AXES, n, n, 0), JointStateEncoder(AXES, n, n, n)
    zeros = [0.0] * n

    def publish(k: int) -> None:
        sec, nanosec = divmod(k * PERIOD_NS, 1_000_000_000)
        fb_pub.publish(fb_encoder.encode(sec, nanosec, zeros, zeros, ()))  # first, as the plant does
        clock_pub.publish(encode_clock(sec, nanosec))
        true_pub.publish(true_encoder.encode(sec, nanosec, zeros, zeros, zeros))

    with LockstepWaitSet(node, subs) as loop:
        matched = loop.spin_until(
            lambda: (
                fb_pub.get_subscription_count() >= len(AXES)
                and all(s.get_publisher_count() >= 1 for s in subs)
            ),
            timeout_s,
        )
        if not matched:
            print(json.dumps({"error": "servos not matched"}), flush=True)
            return 3
        time.sleep(0.5)  # let the other side's discovery settle too
        t0 = time.perf_counter()
        for k in range(ticks):
            state["k"] = k
            state["got"] = set()
            publish(k)
            if not loop.spin_until(lambda: len(state["got"]) == len(AXES), timeout_s):
                print(json.dumps({"error": f"no command for tick {k}"}), flush=True)
                return 3
        wall = time.perf_counter() - t0
        clock_pub.publish(encode_clock(*divmod(ticks * PERIOD_NS, 1_000_000_000)))
    print(json.dumps({"ticks": ticks, "wall_s": wall}), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def run_servo(axis: str) -> int:
    import rclpy
    from sensor_msgs.msg import JointState

    from cnc_ros.contract import reader_qos, topic
    from cnc_ros.lockstep import LockstepShutdown, LockstepWaitSet
    from cnc_ros.wire import JointStateEncoder, decode_joint_state

    rclpy.init()
    node = rclpy.create_node("floor_servo", namespace=f"/axis_{axis}")
    cmd_pub = node.create_publisher(JointState, "command", topic("/axis_{axis}/command").qos)
    est_pub = node.create_publisher(JointState, "estimate", topic("/axis_{axis}/estimate").qos)
    cmd_encoder, est_encoder = JointStateEncoder([axis], 0, 0, 1), JointStateEncoder([axis], 1, 1, 1)

    def on_feedback(data: bytes) -> None:
        sec, nanosec, *_ = decode_joint_state(data)  # decoded whole, as the servo does
        cmd_pub.publish(cmd_encoder.encode(sec, nanosec, (), (), (0.0,)))
        est_pub.publish(est_encoder.encode(sec, nanosec, (0.0,), (0.0,), (0.0,)))

    sub = node.create_subscription(
        JointState, "/drive/feedback", on_feedback, reader_qos("/drive/feedback"), raw=True
    )
    try:
        with LockstepWaitSet(node, [sub]) as loop:
            while True:
                loop.dispatch(1.0)
    except (KeyboardInterrupt, LockstepShutdown):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def _kill(procs: list[subprocess.Popen]) -> None:
    for p in procs:
        if p.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, signal.SIGINT)
    deadline = time.monotonic() + 3.0
    for p in procs:
        try:
            p.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()


def one_repeat(ticks: int, env: dict[str, str], timeout_s: float) -> float:
    me = [sys.executable, os.path.abspath(__file__)]
    procs: list[subprocess.Popen] = []
    try:
        for a in AXES:
            procs.append(
                subprocess.Popen([*me, "--role", "servo", "--axis", a], env=env, start_new_session=True)
            )
        plant = subprocess.Popen(
            [*me, "--role", "plant", "--ticks", str(ticks), "--timeout", str(timeout_s)],
            env=env,
            stdout=subprocess.PIPE,
            text=True,
            start_new_session=True,
        )
        procs.append(plant)
        out, _ = plant.communicate(timeout=timeout_s + ticks * 0.01 + 30)
        result = json.loads(out.strip().splitlines()[-1])
        if "error" in result:
            raise RuntimeError(result["error"])
        return float(result["wall_s"])
    finally:
        _kill(procs)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=3000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--domain", type=int, default=40 + os.getpid() % 20)
    parser.add_argument("--timeout", type=float, default=20.0, help="peer timeout (s)")
    parser.add_argument("--role", choices=("main", "plant", "servo"), default="main", help=argparse.SUPPRESS)
    parser.add_argument("--axis", default="x", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.role == "plant":
        return run_plant(args.ticks, args.timeout)
    if args.role == "servo":
        return run_servo(args.axis)
    env = dict(os.environ, ROS_DOMAIN_ID=str(args.domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    walls = [one_repeat(args.ticks, env, args.timeout) for _ in range(args.repeats)]
    rates = [args.ticks / w for w in walls]
    rtf = [r * PERIOD_NS * 1e-9 for r in rates]
    print(
        json.dumps(
            {
                "benchmark": "middleware_floor",
                "ticks": args.ticks,
                "repeats": args.repeats,
                "ros_domain_id": args.domain,
                "rmw": os.environ.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp (default)"),
                "cpus": os.cpu_count(),
                "ticks_per_s": [round(r, 1) for r in rates],
                "real_time_factor": [round(x, 3) for x in rtf],
                "median_ticks_per_s": round(statistics.median(rates), 1),
                "median_real_time_factor": round(statistics.median(rtf), 3),
            },
            indent=2,
        )
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
