"""`cnc run`: the node graph, every node its own process over DDS, run to the end of a program.

The runner starts the recorder, monitor, interpolator, one servo per axis and the plant (the plant
last: it waits for its peers before the first tick), follows `/clock` for progress, and when the plant
has run the program's ticks shuts every process down (SIGINT, then SIGKILL of the process group after a
grace period). The metrics come from the recording through the same code as `cnc sim`
(:meth:`cnc_bringup.engine.Engine.evaluate`), so the two reports are comparable key for key.

There is no `launch` or `ros2` CLI on PyPI; this module does what `ros2 launch cnc_bringup
cnc.launch.py` does in a full ROS install, with the processes' lifetimes under its control.
"""

from __future__ import annotations

import contextlib
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cnc_core.config import MachineConfig

from .engine import Engine
from .node_parameters import node_parameters, write_parameter_file

#: Node executables: (package, executable).
EXECUTABLES = {
    "recorder": ("contour_monitor", "recorder"),
    "monitor": ("contour_monitor", "monitor"),
    "interpolator": ("cnc_interpolator", "interpolator"),
    "servo": ("axis_servo", "servo"),
    "plant": ("drive_plant_sim", "plant"),
}


class GraphError(RuntimeError):
    """The graph could not run the program (a node faulted, an executable is missing, a timeout)."""


def find_executable(package: str, executable: str) -> str:
    """The node executable: beside this Python (the .venv), else in a colcon install (lib/<package>/)."""
    beside = Path(sys.executable).parent / executable
    if beside.is_file():
        return str(beside)
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        candidate = Path(prefix) / "lib" / package / executable
        if prefix and candidate.is_file():
            return str(candidate)
    found = shutil.which(executable)
    if found:
        return found
    raise GraphError(
        f"executable {executable!r} of package {package!r} not found (is the workspace installed?)"
    )


def pick_domain_id() -> int:
    """ROS_DOMAIN_ID from the environment, else a random one, so that parallel runs do not cross-talk."""
    value = os.environ.get("ROS_DOMAIN_ID")
    if value:
        return int(value)
    return random.SystemRandom().randint(110, 200)


@dataclass
class ChildProcess:
    name: str
    popen: subprocess.Popen
    log_path: Path

    def tail(self, lines: int = 15) -> str:
        try:
            text = self.log_path.read_text(errors="replace").splitlines()
        except OSError:
            return ""
        return "\n".join(text[-lines:])


@dataclass
class GraphRun:
    """Outcome of one `cnc run`."""

    summary: dict[str, Any]
    recording: Path | None


class GraphRunner:
    """Runs one program through the node graph.

    Parameters
    ----------
    config, path, strategy, seed, cutting
        As for :class:`cnc_bringup.engine.Engine`.
    record
        Where to write the MCAP recording; a temporary file (deleted afterwards) when None.
    clock_mode
        ``"lockstep"`` (default) or ``"wall"`` (1 kHz wall timer on the plant).
    progress
        Draw a progress bar of simulated time on stderr.
    """

    #: Seconds to wait for discovery and the first tick.
    START_TIMEOUT_S = 60.0
    #: Nodes off the critical path, and how much lower their scheduling priority is (nice value).
    BACKGROUND = frozenset({"recorder", "monitor", "interpolator"})
    BACKGROUND_NICENESS = 19
    #: Seconds without a new tick, once started, after which the run is declared stalled.
    STALL_TIMEOUT_S = 30.0
    #: Seconds to wait, after the last tick, for the recorder to receive everything.
    DRAIN_TIMEOUT_S = 120.0
    #: Seconds each process gets to exit after SIGINT before its group is killed.
    GRACE_S = 10.0

    def __init__(
        self,
        config: MachineConfig,
        path: str,
        strategy: str,
        *,
        seed: int = 0,
        cutting: bool = False,
        record: Path | None = None,
        clock_mode: str = "lockstep",
        progress: bool = True,
        domain_id: int | None = None,
    ) -> None:
        self.config = config
        self.engine = Engine(config, path, strategy, seed=seed, cutting=cutting)
        self.path, self.strategy, self.seed, self.cutting = path, strategy, seed, cutting
        self.record = record
        self.clock_mode = clock_mode
        self.progress = progress
        self.domain_id = pick_domain_id() if domain_id is None else domain_id
        self.children: list[ChildProcess] = []
        self.shutdown: dict[str, str] = {}

    @property
    def ticks(self) -> int:
        return self.engine.interpolator.num_samples

    def _env(self) -> dict[str, str]:
        env = dict(os.environ)
        env["ROS_DOMAIN_ID"] = str(self.domain_id)
        env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
        env["PYTHONUNBUFFERED"] = "1"
        return env

    def _start(self, name: str, kind: str, args: list[str], workdir: Path) -> None:
        package, exe = EXECUTABLES[kind]
        log = workdir / f"{name}.log"
        with open(log, "wb") as out:
            popen = subprocess.Popen(
                [find_executable(package, exe), *args],
                stdin=subprocess.DEVNULL,
                stdout=out,
                stderr=subprocess.STDOUT,
                env=self._env(),
                # Its own process group (we signal it and all it starts), but not its own session: with
                # Linux's autogroups every session is scheduled as a group of its own, and a nice value
                # ranks a process only within its group, so the background nodes' nice 19 below would
                # give the critical path nothing (measured: 0.71x -> 0.93x real time, median of 5 each).
                process_group=0,
            )
        if kind in self.BACKGROUND:
            # The lockstep's critical path is plant -> servos -> plant; the nodes that only have to keep
            # up yield the CPU to it (two cores, six processes: otherwise a servo waits for a time slice).
            with contextlib.suppress(OSError):
                os.setpriority(os.PRIO_PROCESS, popen.pid, self.BACKGROUND_NICENESS)
        self.children.append(ChildProcess(name, popen, log))

    def stop_all(self) -> None:
        """Stop every child: SIGINT (the recorder last, so it drains what the others sent), then SIGTERM
        and finally SIGKILL for a process still running after its grace period. ``self.shutdown`` says,
        per node, which signal ended it."""
        nodes = [c for c in self.children if c.name != "recorder"]
        recorder = [c for c in self.children if c.name == "recorder"]
        for group in (nodes, recorder):
            self._signal_and_wait(group, signal.SIGINT, self.GRACE_S)
        for sig, grace in ((signal.SIGTERM, 3.0), (signal.SIGKILL, 10.0)):
            left = [c for c in self.children if c.popen.poll() is None]
            if not left:
                break
            self._signal_and_wait(left, sig, grace)

    def _signal_and_wait(self, group: list[ChildProcess], sig: int, grace_s: float) -> None:
        for c in group:
            if c.popen.poll() is None:
                self.shutdown[c.name] = signal.Signals(sig).name
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(c.popen.pid, sig)
        deadline = time.monotonic() + grace_s
        for c in group:
            with contextlib.suppress(subprocess.TimeoutExpired):
                c.popen.wait(timeout=max(0.0, deadline - time.monotonic()))

    def run(self) -> GraphRun:
        """Start the graph, run the program, stop the graph, and report.

        The node logs and parameter file live in a temporary directory: removed after a good run, kept
        (and named in the error) after a failed one.
        """
        workdir = Path(tempfile.mkdtemp(prefix="cnc-run-"))
        try:
            run = self._run(workdir)
        except GraphError as exc:
            raise GraphError(f"{exc}\n(node logs kept in {workdir})") from exc
        except KeyboardInterrupt:  # Ctrl-C: stopped on purpose, nothing to look into
            shutil.rmtree(workdir, ignore_errors=True)
            raise
        except BaseException:
            print(f"cnc run: node logs kept in {workdir}", file=sys.stderr)
            raise
        shutil.rmtree(workdir, ignore_errors=True)
        return run

    def _run(self, workdir: Path) -> GraphRun:
        recording = self.record if self.record is not None else workdir / "run.mcap"
        if recording.exists():
            raise GraphError(f"{recording} exists: refusing to overwrite a recording")
        start_point = tuple(float(v) for v in self.engine.interpolator.position_mm[0])
        axes = self.config.axis_names
        params = node_parameters(
            self.config,
            path=self.path,
            strategy=self.strategy,
            seed=self.seed,
            cutting=self.cutting,
            ticks=self.ticks,
            start_mm=start_point,
            clock_mode=self.clock_mode,
            wait_for_subscribers=len(axes) + 2,
            delay_steps=self.engine.delay_steps,
        )
        params_file = write_parameter_file(params, workdir / "nodes.yaml")
        ros = ["--ros-args", "--params-file", str(params_file)]
        import rclpy

        context = rclpy.Context()
        rclpy.init(context=context, domain_id=self.domain_id)
        watcher = None
        try:
            watcher = _ProgressWatcher(context, self.config.sample_period_s)
            self._start("recorder", "recorder", ["--ros-args", "-p", f"output:={recording}"], workdir)
            self._start("monitor", "monitor", ros, workdir)
            self._start("interpolator", "interpolator", ros, workdir)
            for a in axes:
                self._start(
                    f"servo_{a}", "servo", [*ros, "-r", f"__ns:=/axis_{a}", "-p", f"axis:={a}"], workdir
                )
            # The plant, which starts the ticks, comes last: only once the recorder has matched every
            # other publisher, so that the first messages of every topic are recorded.
            self._wait_for_recorder(
                watcher, [f"/axis_{a}/{t}" for a in axes for t in ("command", "estimate")]
            )
            self._start("plant", "plant", ros, workdir)
            wall_s = self._follow(watcher)
            diagnostics = watcher.diagnostics
        finally:
            self.stop_all()
            if watcher is not None:
                watcher.destroy()
            rclpy.shutdown(context=context)
        # A node that ignored SIGINT after the run and had to be terminated or killed by stop_all() did
        # not fail the run: everything it sent is in the recording (checked below). Seen now and then
        # with a servo whose rclpy/FastDDS shutdown hangs; reported, not hidden.
        forced = {n: sig for n, sig in self.shutdown.items() if sig in ("SIGTERM", "SIGKILL")}
        failed = [
            c
            for c in self.children
            if c.popen.returncode not in (0, -signal.SIGINT, 130) and c.name not in forced
        ]
        if failed:
            c = failed[0]
            raise GraphError(f"{c.name} exited with {c.popen.returncode}:\n{c.tail()}")
        for name, sig in forced.items():
            print(f"cnc run: {name} did not exit on SIGINT after the run; ended with {sig}", file=sys.stderr)
        summary = self._report(recording, wall_s, diagnostics)
        summary["forced_shutdown"] = forced
        return GraphRun(summary, None if self.record is None else recording)

    def _raise_if_a_node_exited(self) -> None:
        for c in self.children:
            if c.popen.poll() is not None:
                raise GraphError(f"{c.name} exited early with {c.popen.returncode}:\n{c.tail()}")

    def _wait_for_recorder(self, watcher: _ProgressWatcher, topics: list[str]) -> None:
        topics = [*topics, "/cnc/reference", "/monitor/contour_error", "/monitor/tracking_error"]
        deadline = time.monotonic() + self.START_TIMEOUT_S
        while not all(watcher.recorder_publishers.get(t, 0) >= 1 for t in topics):
            watcher.spin_once(0.05)
            self._raise_if_a_node_exited()
            if time.monotonic() > deadline:
                unmatched = [t for t in topics if watcher.recorder_publishers.get(t, 0) < 1]
                raise GraphError(f"the recorder matched no publisher of {', '.join(unmatched)}")

    def _follow(self, watcher: _ProgressWatcher) -> float:
        """Wait until the plant has run every tick and the recorder holds every message; returns the
        plant's wall time of the ticks. Progress comes from the recorder (5 Hz): the runner subscribes
        to no per-tick topic, so it costs the graph nothing per tick."""
        end_tick = self.ticks
        started = time.monotonic()
        bar = _ProgressBar(end_tick * self.config.sample_period_s, enabled=self.progress)
        last_progress = (watcher.clock_ticks, time.monotonic())
        cpu_at_start: dict[str, float] | None = None
        while "wall_s" not in watcher.diagnostics:
            watcher.spin_once(0.05)
            if cpu_at_start is None and watcher.clock_ticks > 0:
                cpu_at_start = {c.name: _cpu_seconds(c.popen.pid) for c in self.children}
            if watcher.clock_ticks != last_progress[0]:
                last_progress = (watcher.clock_ticks, time.monotonic())
            elif watcher.clock_ticks > 0 and time.monotonic() - last_progress[1] > self.STALL_TIMEOUT_S:
                if watcher.clock_ticks > end_tick:
                    raise GraphError(
                        f"the plant ran every tick (the recorder holds {watcher.clock_ticks} /clock) but its "
                        f"final /diagnostics did not reach the runner within {self.STALL_TIMEOUT_S:.0f} s"
                    )
                raise GraphError(
                    f"the graph stalled at tick {watcher.clock_ticks}: "
                    f"no progress for {self.STALL_TIMEOUT_S:.0f} s"
                )
            self._raise_if_a_node_exited()
            if watcher.clock_ticks == 0 and time.monotonic() - started > self.START_TIMEOUT_S:
                raise GraphError(f"no /clock within {self.START_TIMEOUT_S:.0f} s: the graph did not start")
            bar.update(min(watcher.clock_ticks, end_tick) * self.config.sample_period_s, watcher.rtf())
        bar.close()
        # Stop nothing until the recorder holds every tick of every per-tick topic: samples a reliable
        # publisher has not yet delivered are lost when its process ends.
        expected = dict.fromkeys(["/drive/feedback", "/drive/true_state", "/monitor/contour_error"], end_tick)
        for a in self.config.axis_names:
            expected[f"/axis_{a}/command"] = expected[f"/axis_{a}/estimate"] = end_tick
        expected["/monitor/tracking_error"] = end_tick - self.engine.delay_steps
        expected["/monitor/statistics"] = -(-end_tick // 100)  # every 100 ticks, the last one final
        expected["/clock"] = end_tick + 1
        # And every reference the interpolator sends for the last clock (the end point held 0.5 s on):
        # stopping it earlier would make the recording depend on how far it had got.
        from cnc_interpolator.interpolator_node import (
            DEFAULT_HOLD_LOOKAHEAD_TICKS,
            DEFAULT_LOOKAHEAD_TICKS,
            last_tick_allowed,
        )

        expected["/cnc/reference"] = 1 + last_tick_allowed(
            end_tick, end_tick, DEFAULT_LOOKAHEAD_TICKS, DEFAULT_HOLD_LOOKAHEAD_TICKS
        )
        deadline = time.monotonic() + self.DRAIN_TIMEOUT_S
        while time.monotonic() < deadline:
            if all(watcher.recorded.get(t, 0) >= n for t, n in expected.items()):
                break
            watcher.spin_once(0.05)
        # CPU each node spent on the ticks (start-up excluded), in µs per tick: where the time goes.
        cpu_at_end = {c.name: _cpu_seconds(c.popen.pid) for c in self.children}
        start_cpu = cpu_at_start or dict.fromkeys(cpu_at_end, 0.0)
        self.cpu_us_per_tick = {n: 1e6 * (cpu_at_end[n] - start_cpu[n]) / end_tick for n in cpu_at_end}
        return float(watcher.diagnostics["wall_s"])

    def _report(self, recording: Path, wall_s: float, diagnostics: dict[str, str]) -> dict[str, Any]:
        from contour_monitor.analysis import read_recording

        rec = read_recording(recording, self.config.sample_period_s)
        n = self.ticks
        import numpy as np

        def first(arr):
            return (
                arr[:n]
                if len(arr) >= n
                else np.vstack([arr, np.full((n - len(arr), *arr.shape[1:]), np.nan)])
            )

        fb = first(rec.feedback_position_mm)
        dropped = int(np.sum(np.any(np.isnan(fb), axis=1)))
        missing = {
            topic: int(np.sum(np.any(np.isnan(first(arr).reshape(n, -1)), axis=1)))
            for topic, arr in (
                ("/drive/feedback", rec.feedback_position_mm),
                ("/drive/true_state", rec.true_position_mm),
                ("/cnc/reference", rec.reference_mm),
                ("/axis_*/command", rec.command_v),
                ("/axis_*/estimate", rec.estimate),
            )
        }
        if self.clock_mode == "wall":
            # A wall-clock tick does not wait for the servos: a late command is a deadline miss (the
            # plant holds the previous one and counts it), not a gap in the recording.
            missing.pop("/axis_*/command")
            missing.pop("/axis_*/estimate")
        if any(missing.values()):
            text = ", ".join(f"{t}: {k}" for t, k in missing.items() if k)
            raise GraphError(f"ticks missing from the recording {recording} (of {n}): {text}")
        time_s = np.arange(n) * self.config.sample_period_s
        result = self.engine.evaluate(
            time_s,
            first(rec.reference_mm),
            fb,
            first(rec.feedback_velocity_rad_s),
            first(rec.true_position_mm),
            first(rec.true_velocity_rad_s),
            first(rec.disturbance_torque_nm),
            first(rec.command_v),
            first(rec.estimate),
        )
        summary = result.summary()
        sim_s = n * self.config.sample_period_s
        summary.update(
            {
                "wall_s": wall_s,
                "sim_s": sim_s,
                "rtf": sim_s / wall_s if wall_s > 0 else float("inf"),
                "dropped_ticks": dropped,
                "clock": self.clock_mode,
                "message_counts": rec.message_counts,
                "domain_id": self.domain_id,
                "cpu_us_per_tick": getattr(self, "cpu_us_per_tick", {}),
            }
        )
        if diagnostics:
            summary["tick_period"] = diagnostics
        if self.record is not None:
            summary["recording"] = str(recording)
        return summary


def _cpu_seconds(pid: int) -> float:
    """User + system CPU time of a running process (s), from /proc; NaN when unavailable."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return float("nan")


class _ProgressWatcher:
    """A small rclpy node of the runner: the recorder's progress and the plant's /diagnostics."""

    def __init__(self, context, sample_period_s: float) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from std_msgs.msg import String

        self.node = Node("cnc_run", context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.period_s = sample_period_s
        self.first_wall: float | None = None
        self.last_wall = 0.0
        self.diagnostics: dict[str, str] = {}
        self.recorded: dict[str, int] = {}
        self.recorder_publishers: dict[str, int] = {}
        # The plant's /diagnostics is latched (transient local): its final status reaches this node
        # even when this reader matched the plant's writer only after the run ended.
        from drive_plant_sim.plant_node import DIAGNOSTICS_QOS

        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, DIAGNOSTICS_QOS)
        self.node.create_subscription(String, "/recorder/progress", self._on_progress, 10)

    @property
    def clock_ticks(self) -> int:
        """Ticks the recorder has seen on /clock."""
        return self.recorded.get("/clock", 0)

    def _on_progress(self, msg) -> None:
        progress = json.loads(msg.data)
        self.recorded = progress["counts"]
        self.recorder_publishers = progress["publishers"]
        now = time.monotonic()
        if self.clock_ticks and self.first_wall is None:
            self.first_wall = now
        self.last_wall = now

    def _on_diagnostics(self, msg) -> None:
        for status in msg.status:
            if status.name == "plant":
                self.diagnostics.update({kv.key: kv.value for kv in status.values})

    def rtf(self) -> float:
        if self.first_wall is None or self.last_wall <= self.first_wall:
            return 0.0
        return self.clock_ticks * self.period_s / (self.last_wall - self.first_wall)

    def spin_once(self, timeout_s: float) -> None:
        self.executor.spin_once(timeout_sec=timeout_s)

    def destroy(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()


class _ProgressBar:
    """Simulated time on stderr: a bar on a terminal, a line every ~10 % otherwise."""

    def __init__(self, total_s: float, enabled: bool) -> None:
        self.total = total_s
        self.enabled = enabled
        self.tty = sys.stderr.isatty()
        self.last_decile = -1

    def update(self, sim_s: float, rtf: float) -> None:
        if not self.enabled:
            return
        frac = min(sim_s / self.total, 1.0) if self.total else 1.0
        if self.tty:
            width = 30
            filled = int(frac * width)
            sys.stderr.write(
                f"\r[{'#' * filled}{'.' * (width - filled)}] {sim_s:6.3f}/{self.total:.3f} s sim, {rtf:4.2f}x"
            )
            sys.stderr.flush()
        elif int(frac * 10) > self.last_decile:
            self.last_decile = int(frac * 10)
            print(f"cnc run: {sim_s:.3f}/{self.total:.3f} s simulated, {rtf:.2f}x real time", file=sys.stderr)

    def close(self) -> None:
        if self.enabled and self.tty:
            sys.stderr.write("\n")
