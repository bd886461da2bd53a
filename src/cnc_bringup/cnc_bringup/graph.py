"""`cnc run`: the node graph, every node its own process over DDS, run to the end of a program.

The runner plans the program (:func:`cnc_bringup.plan.plan_program`: ticks, start point, ZPETC delay),
writes the nodes' parameter file from that plan, starts the recorder, monitor, interpolator, one servo
per axis and the plant (the plant last: it waits for its peers before the first tick), follows the
recorder's progress, and when the plant has run the program's ticks and the recorder holds every
message, stops every process (:func:`cnc_ros.harness.stop_processes`). The metrics come from the
recording through the same code as `cnc sim` (:meth:`cnc_bringup.engine.RunSetup.evaluate`), so the two
reports are comparable key for key.

There is no `launch` or `ros2` CLI on PyPI; this module does what `ros2 launch cnc_bringup
cnc.launch.py` does in a full ROS install, with the processes' lifetimes under its control.
"""

from __future__ import annotations

import contextlib
import os
import random
import resource
import select
import shutil
import signal
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from mcap.writer import MCAP0_MAGIC as MCAP_MAGIC

from axis_servo.following_error import first_trip
from cnc_core.config import MachineConfig
from cnc_core.parameters import RUN_PARAMETERS
from cnc_interpolator.lookahead import last_tick_allowed
from cnc_ros.contract import axis_topic, contract_topics, read_recorder_progress
from cnc_ros.harness import NodeProcess, find_executable, stop_processes, stop_processes_within
from cnc_ros.process import TEARDOWN_DEADLINE_S, TEARDOWN_SIGNAL

from .engine import prepare_run
from .node_parameters import RunOptions, servo_namespace, write_parameter_file
from .preflight import compiled_kernels_pay, domain_id

#: Node executables: (package, executable).
EXECUTABLES = {
    "recorder": ("contour_monitor", "recorder"),
    "monitor": ("contour_monitor", "monitor"),
    "interpolator": ("cnc_interpolator", "interpolator"),
    "servo": ("axis_servo", "servo"),
    "plant": ("drive_plant_sim", "plant"),
    "composed": ("cnc_bringup", "composed_graph"),
}
#: The one process of a composed graph (``compose``): every node in it, on one thread.
COMPOSED = "composed"
#: The processes that write the recording, and those that hold the plant, by their names.
RECORDING_PROCESSES = frozenset({"recorder", COMPOSED})
PLANT_PROCESSES = frozenset({"plant", COMPOSED})
#: Exit codes of a node that ended cleanly, on its own or on SIGINT.
CLEAN_EXITS = (0, -signal.SIGINT, 130)


def publishers_before_the_plant(axes: tuple[str, ...] | list[str]) -> list[str]:
    """The topics whose publishers the recorder must have matched before the plant starts the ticks.

    The per-tick topics are volatile: a publisher the recorder has not matched by tick 0 loses its
    first messages to the recording (the plant's own topics are covered by its start gate).
    """
    return [
        *(axis_topic(t, a) for a in axes for t in ("/axis_{axis}/command", "/axis_{axis}/estimate")),
        "/cnc/reference",
        "/monitor/contour_error",
        "/monitor/tracking_error",
    ]


#: The plant's per-tick topics: the runner activates it once the recorder has matched these too.
PLANT_PUBLISHED = ("/clock", "/drive/feedback", "/drive/true_state")


class GraphError(RuntimeError):
    """The graph could not run the program (a node faulted, an executable is missing, a timeout)."""


def pick_domain_id() -> int:
    """ROS_DOMAIN_ID from the environment (checked: :func:`cnc_bringup.preflight.domain_id`), else a
    random one, so that parallel runs do not cross-talk."""
    value = domain_id()
    if value is not None:
        return value
    return random.SystemRandom().randint(110, 200)


def _number(text: str) -> int | float:
    """A figure of the plant's /diagnostics (key-value strings) as the number it is."""
    try:
        return int(text)
    except ValueError:
        return float(text)


@dataclass
class GraphRun:
    """Outcome of one `cnc run`."""

    summary: dict[str, Any]
    recording: Path | None


class GraphRunner:
    """Runs one program through the node graph.

    Parameters
    ----------
    config, path, strategy
        As for :func:`cnc_bringup.engine.prepare_run`.
    program
        ``seed`` and ``cutting``, as for :func:`cnc_bringup.engine.prepare_run`.
    record
        Where to write the MCAP recording; a temporary file (deleted afterwards) when None.
    clock_mode
        ``"lockstep"`` (default) or ``"wall"`` (1 kHz wall timer on the plant).
    progress
        Draw a progress bar of simulated time on stderr.
    domain_id
        The graph's ROS_DOMAIN_ID (default: :func:`pick_domain_id`).
    feedback_frozen_from_tick
        Fault injection: the plant's sensors freeze from this tick on (0: never).
    compose
        Every node in one process on one thread (:mod:`cnc_bringup.container`), as a component
        container runs them, instead of a process per node; lockstep only.
    """

    #: Seconds to wait for discovery and the first tick.
    START_TIMEOUT_S = 60.0
    #: Nodes off the critical path, and their scheduling priority (nice value).
    BACKGROUND = frozenset({"recorder", "monitor", "interpolator"})
    BACKGROUND_NICENESS = 19
    #: Whether this process may give its nodes nice 0 again (root, or RLIMIT_NICE of 20): without
    #: that, the background nodes are not niced at all. The 2 s exit after a node's death comes first:
    #: niced 19 through a failing stop, a node took 0.7-1.4 s to die beside a CPU hog.
    background_nice_undone = os.geteuid() == 0 or resource.getrlimit(resource.RLIMIT_NICE)[0] >= 20
    #: Wall clock: the plant's and servos' SCHED_RR priority while the plant ticks, as LinuxCNC runs its
    #: servo thread real-time, and the CPU time (soft, hard; µs) one of them may take without blocking
    #: (RLIMIT_RTTIME: SIGXCPU, then SIGKILL). Each blocks every tick; the limit is for a loop that
    #: would otherwise hold a core from everything else (this host does not throttle real-time tasks).
    REALTIME_PRIORITY = 10
    REALTIME_CPU_LIMIT_US = (1_000_000, 2_000_000)
    #: Seconds without a new tick, once started, after which the run is declared stalled.
    STALL_TIMEOUT_S = 30.0
    #: Seconds to wait, after the last tick, for the recorder to receive everything.
    DRAIN_TIMEOUT_S = 120.0
    #: Of which at most this long for the /diagnostics sent last.
    DIAGNOSTICS_DRAIN_S = 5.0
    #: After Ctrl-C: at most this long for the plant to stop and the recorder to take what was sent,
    #: and how long its counts must stand still to be complete (three of its 5 Hz reports).
    INTERRUPT_DRAIN_S = 60.0
    QUIET_S = 0.6
    #: Seconds each group of processes gets to exit after SIGINT.
    GRACE_S = 10.0
    #: A failed run's error says how long each node took to stop when all of them took longer; a good
    #: run keeps the node logs when one of them took longer.
    SLOW_STOP_S = 1.0
    #: In a failing run (stop_all): seconds the plant's teardown may hold back the others' SIGINT;
    #: seconds after the first SIGINT from which a node still running is SIGKILLed (the recorder once its
    #: file is closed); and the recorder's own limit, closed or not.
    FAILING_NEXT_AFTER_S = 0.25
    FAILING_KILL_AFTER_S = 0.6
    FAILING_RECORDER_KILL_AFTER_S = 1.2

    def __init__(
        self,
        config: MachineConfig,
        path: str,
        strategy: str,
        *,
        record: Path | None = None,
        clock_mode: str = "lockstep",
        progress: bool = True,
        domain_id: int | None = None,
        feedback_frozen_from_tick: int = 0,
        compose: bool = False,
        **program: Any,
    ) -> None:
        if compose and clock_mode != "lockstep":
            raise GraphError("a composed graph (--compose) runs in lockstep only, not with --clock wall")
        run = prepare_run(config, path, strategy, **program)
        self.config, self.program, self.plan, self.setup = run.config, run.program, run.plan, run.setup
        self.feedback_frozen_from_tick = feedback_frozen_from_tick
        self.record = record
        self.clock_mode = clock_mode
        self.compose = compose
        self.progress = progress
        self.domain_id = pick_domain_id() if domain_id is None else domain_id
        self.processes: list[NodeProcess] = []
        self.killed_in_teardown: list[str] = []  #: nodes a failing run's bounded stop had to SIGKILL
        self.recording_cut = False  #: ... the recorder among them, before it had closed its file
        self.realtime: bool | None = None  #: wall clock: the plant and servos ran SCHED_RR
        self._recording: Path | None = None  #: the file the recorder writes (``record`` or the run's own)
        self._moments: dict[str, float] = {}
        self.cpu_us_per_tick: dict[str, float] = {}
        self.peak_rss_mb: dict[str, float] = {}

    def _start(self, name: str, kind: str, args: list[str], workdir: Path) -> None:
        package, exe = EXECUTABLES[kind]
        try:
            command = [find_executable(exe, package), *args]
        except FileNotFoundError as exc:
            raise GraphError(str(exc)) from None
        log = workdir / f"{name}.log"
        self.processes.append(NodeProcess(command, self.domain_id, name=name, log_path=log))

    def _background_nice(self, nice: int) -> None:
        """The nice value of the nodes off the critical path (:attr:`BACKGROUND`). The lockstep's critical
        path is plant -> servos -> plant; the nodes that only have to keep up yield the CPU to it while
        it ticks (two cores, six processes: otherwise a servo waits for a time slice). Not before, nor
        after: niced 19 on a loaded host, a node took 0.7-1.4 s of its own start-up, or of its death by
        SIGKILL (the kernel's exit runs in the dying process's time slices), to be seen gone."""
        if not self.background_nice_undone:
            return  # niced, they would stay so through a failing run's stop (background_nice_undone)
        for p in self.processes:
            if p.name in self.BACKGROUND:
                p.renice(nice)

    def _realtime(self, on: bool) -> None:
        """Wall clock: the critical path (plant -> servos -> plant within one 1 ms period) real-time
        (``on``) or back to the default policy. Measured side by side here, 12 runs of the circle each:
        without it, 384-1 127 of the 3 200 ticks missed a command and an axis' commands stopped for up
        to 20 ms (the command watchdog's limit); with it, 3-92 and at most 6.8 ms. Where it is refused
        (no CAP_SYS_NICE, RLIMIT_RTPRIO 0) the run goes on without, and says so."""
        if self.clock_mode != "wall" or self.REALTIME_PRIORITY <= 0:  # 0: the default policy (a benchmark's)
            return
        critical = [p for p in self.processes if p.name in PLANT_PROCESSES or p.name.startswith("servo_")]
        if not on:
            for p in critical:
                p.set_scheduling(os.SCHED_OTHER)
            return
        granted = [
            p.set_scheduling(os.SCHED_RR, self.REALTIME_PRIORITY, self.REALTIME_CPU_LIMIT_US)
            for p in critical
        ]
        self.realtime = bool(granted) and all(granted)
        if not self.realtime:
            print(
                "cnc run: wall clock without real-time scheduling (SCHED_RR refused: it needs CAP_SYS_NICE "
                "or RLIMIT_RTPRIO): the plant's deadlines and its command watchdog are at the mercy of the "
                "host's load",
                file=sys.stderr,
            )

    def stop_all(self, failing: bool = False) -> None:
        """Stop every node. A good run: one at a time, SIGINT to the plant, then to each other node, then
        to the recorder (last, so that it drains what the others sent); then SIGTERM and SIGKILL for a
        process still running after its grace period. A failing run: bounded (below).

        One at a time because FastDDS's teardown is not safe against a peer's teardown at the same
        moment. A participant's deletion can livelock while a discovery callback, announcing a peer's
        reader gone, is in flight (a servo found spinning in ``DomainParticipant::set_listener`` for
        20 min, by py-spy and gdb; eProsima/Fast-DDS#6513), and the plant died of SIGSEGV destroying a
        publisher in 2 of 200 runs of ``bench/shutdown_loop.py`` while its readers were being destroyed.
        Alone, a node's goodbye meets no other one. Each node also bounds its own teardown
        (:func:`cnc_ros.process.bound_the_teardown`).

        When the run is ``failing`` (a node died: `cnc run` must exit within 2 s), the stop is bounded
        (:func:`cnc_ros.harness.stop_processes_within`): SIGINT to the plant, then, once it is gone or
        ``FAILING_NEXT_AFTER_S`` later, to every other node and the recorder at once; from
        ``FAILING_KILL_AFTER_S`` after the first SIGINT a node still running is SIGKILLed, the recorder
        once its file is closed (its footer written) or at ``FAILING_RECORDER_KILL_AFTER_S``, when the
        file is left cut short (still read, up to its last whole chunk). After a node's SIGKILL, the
        others' DDS teardown can wait 2-3 s: on the CI machine the monitor, the interpolator, a servo and
        the recorder all ended together 3.0 s after their SIGINTs, and once the recorder took 2 s to
        close its file; with FastDDS's UDP transport alone (no shared memory) the same was seen here.
        What the nodes owed was published by then; the names of the nodes killed so go into the run's
        error (:attr:`killed_in_teardown`, :attr:`recording_cut`).
        """
        plant = [p for p in self.processes if p.name == "plant"]
        if failing:  # first of all: on the wall clock the ticks and the amplifiers end with it
            for p in plant:
                p.send_signal(signal.SIGINT)
        self._background_nice(0)  # their teardown is the run's end now (a lower value may be refused)
        self._realtime(False)
        recorder = [p for p in self.processes if p.name in RECORDING_PROCESSES]
        nodes = [p for p in self.processes if p not in plant and p not in recorder]
        if not failing:
            stop_processes([[p] for p in plant + nodes + recorder], grace_s=self.GRACE_S)
            return
        began = time.monotonic()

        def may_kill(proc: NodeProcess) -> bool:
            late = time.monotonic() - began >= self.FAILING_RECORDER_KILL_AFTER_S
            return proc.name not in RECORDING_PROCESSES or late or self._recording_closed()

        killed = stop_processes_within(
            [plant, nodes + recorder],
            self.FAILING_KILL_AFTER_S,
            may_kill=may_kill,
            next_after_s=self.FAILING_NEXT_AFTER_S,
            grace_s=self.GRACE_S,
        )
        self.killed_in_teardown = [p.name for p in killed]
        self.recording_cut = (
            any(p.name in RECORDING_PROCESSES for p in killed) and not self._recording_closed()
        )

    def _recording_closed(self) -> bool:
        """The ``--record`` file (or the run's own) ends with the MCAP magic: the recorder wrote its footer,
        or it never opened one."""
        path = self._recording
        if path is None or not path.exists():
            return True
        with open(path, "rb") as f:
            f.seek(0, os.SEEK_END)
            if f.tell() < 2 * len(MCAP_MAGIC):
                return False
            f.seek(-len(MCAP_MAGIC), os.SEEK_END)
            return f.read() == MCAP_MAGIC

    def run(self) -> GraphRun:
        """Start the graph, run the program, stop the graph, and report.

        The node logs and parameter file live in a temporary directory: removed after a good run, kept
        (and named in the error) after a failed one, and after a good one in which a node took longer
        than ``SLOW_STOP_S`` to stop (named in a warning).
        """
        workdir = Path(tempfile.mkdtemp(prefix="cnc-run-"))
        there_before = self.record is not None and self.record.exists()  # refused: never this run's
        try:
            run = self._run(workdir)
        except GraphError as exc:
            recorded = "" if there_before else self._what_was_recorded()
            raise GraphError(f"{exc}\n{recorded}{self._slow_stop()}(node logs kept in {workdir})") from exc
        except KeyboardInterrupt:  # Ctrl-C: stopped on purpose, nothing to look into
            shutil.rmtree(workdir, ignore_errors=True)
            raise
        except BaseException:
            print(f"cnc run: node logs kept in {workdir}", file=sys.stderr)
            raise
        slow = {name: s for name, s in run.summary["node_stop_s"].items() if s > self.SLOW_STOP_S}
        if slow:  # a good run, but a node slow to stop: its log (a stack report at 3 s) says why
            print(
                f"cnc run: slow to stop after SIGINT: {_stop_times(slow)}; node logs kept in {workdir}",
                file=sys.stderr,
            )
        else:
            shutil.rmtree(workdir, ignore_errors=True)
        return run

    def node_stop_s(self) -> dict[str, float]:
        """Seconds each node took to exit after its first signal, in the order they were stopped."""
        stopped = [p for p in self.processes if p.stop_s is not None]
        return {p.name: round(p.stop_s, 3) for p in sorted(stopped, key=lambda p: p.signalled_at)}

    def _slow_stop(self) -> str:
        """After a failed run: a line on the graph's stop when it took longer than ``SLOW_STOP_S``, and
        one naming the nodes its bounded stop SIGKILLed."""
        at, out = self._moments, ""
        if "stopped" in at and at["stopped"] - at["stopping"] > self.SLOW_STOP_S:
            each = _stop_times(self.node_stop_s())
            out = f"stopping the graph took {at['stopped'] - at['stopping']:.1f} s ({each})\n"
        if self.killed_in_teardown:
            out += (
                f"still running {self.FAILING_KILL_AFTER_S:g} s or more after the stop began, "
                f"SIGKILLed: {', '.join(self.killed_in_teardown)}\n"
            )
        if self.recording_cut:
            out += (
                f"the recorder had not closed its file {self.FAILING_RECORDER_KILL_AFTER_S:g} s after the "
                "stop began: the recording is cut short (no footer; read up to its last whole chunk)\n"
            )
        return out

    def _what_was_recorded(self) -> str:
        """After a failed run: a line on the ``--record`` file (kept up to the fault, or never opened)."""
        if self.record is None:
            return ""
        if not self.record.exists():
            return f"no recording: the run ended before the recorder opened {self.record}\n"
        return f"recording up to the fault kept in {self.record}\n"

    def _run(self, workdir: Path) -> GraphRun:
        self._moments = {"launch": time.monotonic()}  #: monotonic seconds of the run's stages
        recording = self._recording = self.record if self.record is not None else workdir / "run.mcap"
        if recording.exists():
            raise GraphError(f"{recording} exists: refusing to overwrite a recording")
        options = RunOptions(
            self.setup.seed,
            self.setup.cutting,
            self.clock_mode,
            str(recording),
            self.feedback_frozen_from_tick,
            plant_autostart=False,
        )
        params = write_parameter_file(self.config, self.plan, options, workdir / "nodes.yaml")
        import rclpy
        from rclpy.signals import SignalHandlerOptions

        from cnc_ros.process import use_the_shipped_dds_profile

        use_the_shipped_dds_profile()
        context = rclpy.Context()
        # Python's own SIGINT handling: Ctrl-C is a KeyboardInterrupt here, and this context stays up to
        # end the run in order (_interrupt_the_run).
        rclpy.init(context=context, domain_id=self.domain_id, signal_handler_options=SignalHandlerOptions.NO)
        watcher = None
        try:
            watcher = _ProgressWatcher(context, self.config.sample_period_s)
            self._start_graph(watcher, ["--ros-args", "--params-file", str(params)], workdir)
            wall_s = self._follow(watcher)
            diagnostics = watcher.diagnostics
        except KeyboardInterrupt:
            if watcher is not None:
                self._interrupt_the_run(watcher)
            raise
        finally:
            self._moments["stopping"] = time.monotonic()
            self.stop_all(failing=isinstance(sys.exc_info()[1], GraphError))
            self._moments["stopped"] = time.monotonic()
            if watcher is not None:
                watcher.destroy()
            rclpy.shutdown(context=context)
        forced, teardown_cut = self._check_exits()
        summary = self._report(recording, wall_s, diagnostics)
        summary["forced_shutdown"] = forced
        summary["teardown_cut"] = teardown_cut
        # Seen through the recorder's 5 Hz progress: each figure is late by up to 0.2 s.
        at = self._moments
        summary["startup_s"] = at.get("first_tick", at["last_tick"]) - at["launch"]
        summary["shutdown_s"] = at["stopped"] - at["last_tick"]  # the drain and the nodes' exits
        summary["node_stop_s"] = self.node_stop_s()
        return GraphRun(summary, None if self.record is None else recording)

    def _start_graph(self, watcher: _ProgressWatcher, ros: list[str], workdir: Path) -> None:
        axes = self.plan.axes
        if self.compose:
            self._start(COMPOSED, COMPOSED, ros, workdir)
        else:
            self._start_nodes(ros, workdir)
        watcher.wake_on_exit([p.pid for p in self.processes])
        self._wait_for_recorder(watcher, [*publishers_before_the_plant(axes), *PLANT_PUBLISHED])
        self._background_nice(self.BACKGROUND_NICENESS)
        self._realtime(True)
        self._activate_plant(watcher)

    def _start_nodes(self, ros: list[str], workdir: Path) -> None:
        """One process per node."""
        self._start("recorder", "recorder", ros, workdir)
        self._start("monitor", "monitor", ros, workdir)
        self._start("interpolator", "interpolator", ros, workdir)
        for a in self.plan.axes:
            self._start(f"servo_{a}", "servo", [*ros, "-r", f"__ns:={servo_namespace(a)}"], workdir)
        # The plant starts with the others, unconfigured (autostart off), so that its import and set-up
        # overlap theirs; the ticks start only with its activation, once the recorder has matched every
        # publisher of the graph (the plant's own included), so that the first messages of every topic
        # are recorded.
        self._start("plant", "plant", ros, workdir)

    def _interrupt_the_run(self, watcher: _ProgressWatcher) -> None:
        """Ctrl-C or SIGTERM: end the ticks by the plant's lifecycle shutdown (its publishers stay up
        and deliver what they sent), then give the recorder until its counts stand still, so that the
        bag holds every message published; a second Ctrl-C stops at once."""
        from lifecycle_msgs.msg import State, Transition

        deadline = time.monotonic() + self.INTERRUPT_DRAIN_S
        with _PlantLifecycleClient(watcher.node) as plant:
            if not plant.ready():
                return  # the plant is not up: nothing ticks
            shutdown = Transition(label="shutdown")
            if not plant.change(shutdown, State.PRIMARY_STATE_FINALIZED, watcher, deadline):
                return
        # The plant answers the shutdown after its "run interrupted" went out, and says nothing when no
        # tick had: interrupted between its activation and the first tick seen, wait for it briefly.
        # (That wait was the whole INTERRUPT_DRAIN_S: seen with the composed graph, Ctrl-C 1 s after
        # its start.)
        said_by = deadline if "first_tick" in self._moments else time.monotonic() + self.QUIET_S
        while "interrupted" not in watcher.diagnostics and time.monotonic() < said_by:
            watcher.spin_once(0.02)
        if "interrupted" not in watcher.diagnostics and "first_tick" not in self._moments:
            return  # no tick went out: nothing to drain
        # Every tick 0 .. T the plant published, T from its "run interrupted": a sample the recorder
        # missed comes again only on the writer's next heartbeat (FastDDS: every 3 s), so counts
        # that stand still are not enough.
        while "interrupted" not in watcher.diagnostics and time.monotonic() < deadline:
            watcher.spin_once(0.02)
        ticks = int(watcher.diagnostics.get("ticks", -1)) + 1
        print(
            f"cnc run: stopping: the plant ended its ticks at tick {ticks - 1}; waiting for the "
            "recorder to hold what was sent (Ctrl-C again to stop at once)",
            file=sys.stderr,
            flush=True,
        )
        expected = dict.fromkeys(("/drive/feedback", "/drive/true_state", "/clock"), ticks)
        # And the "run interrupted" itself, with whatever else went to /diagnostics (one test run's bag
        # lacked it: the recorder was stopped once it held the ticks).
        expected["/diagnostics"] = watcher.diagnostics_received
        self._drain(watcher, expected, deadline)
        last, since = dict(watcher.recorded), time.monotonic()
        while time.monotonic() < deadline and time.monotonic() - since < self.QUIET_S:
            watcher.spin_once(0.05)
            if watcher.recorded != last:
                last, since = dict(watcher.recorded), time.monotonic()

    def _activate_plant(self, watcher: _ProgressWatcher) -> None:
        """Drive the plant's lifecycle: configure (the drives built), activate (the amplifiers on; tick 0
        goes out once its peers are matched)."""
        from lifecycle_msgs.msg import State, Transition

        deadline = time.monotonic() + self.START_TIMEOUT_S

        def wait(condition, what: str) -> None:
            while not condition():
                watcher.spin_once(0.02)
                self._raise_if_a_node_exited()
                if time.monotonic() > deadline:
                    raise GraphError(f"{what} within {self.START_TIMEOUT_S:.0f} s")

        with _PlantLifecycleClient(watcher.node) as plant:
            wait(plant.ready, "the plant's /plant/change_state did not appear")
            for label, transition, goal in (
                ("configure", Transition.TRANSITION_CONFIGURE, State.PRIMARY_STATE_INACTIVE),
                ("activate", Transition.TRANSITION_ACTIVATE, State.PRIMARY_STATE_ACTIVE),
            ):
                if label == "activate":  # the latched program info recorded before tick 0: log time 0
                    held = lambda: watcher.recorded.get("/cnc/program_info", 0) >= 1  # noqa: E731
                    wait(held, "the recorder did not receive /cnc/program_info")
                reached = plant.change(
                    Transition(id=transition), goal, watcher, deadline, self._raise_if_a_node_exited
                )
                if reached is None:
                    raise GraphError(
                        f"the plant did not answer its lifecycle transition {label} within "
                        f"{self.START_TIMEOUT_S:.0f} s"
                    )
                if not reached:
                    node = next(p for p in self.processes if p.name in PLANT_PROCESSES)
                    raise GraphError(f"the plant refused its lifecycle transition {label}:\n{node.tail()}")

    def _check_exits(self) -> tuple[dict[str, str], list[str]]:
        """Raise for a node that failed; return the nodes that ignored SIGINT after the run (with the
        signal that ended each) and those whose teardown its own deadline cut short.

        A node that had to be terminated or killed after the run did not fail it: everything it sent is
        in the recording (checked by the report). Nor did one whose teardown was cut
        (:func:`cnc_ros.process.bound_the_teardown`): FastDDS's participant deletion can livelock, the
        cause of the servos once seen deaf to SIGINT here. Both are reported, not hidden.
        """
        forced = {p.name: p.ended_by for p in self.processes if p.ended_by in ("SIGTERM", "SIGKILL")}
        cut = [p for p in self.processes if p.returncode == -TEARDOWN_SIGNAL and p.name not in forced]
        failed = [
            p
            for p in self.processes
            if p.returncode not in CLEAN_EXITS and p.name not in forced and p not in cut
        ]
        if failed:
            p = failed[0]
            raise GraphError(f"{p.name} exited with {p.returncode}:\n{p.tail()}")
        for p in cut:
            print(
                f"cnc run: {p.name}'s DDS teardown outlasted {TEARDOWN_DEADLINE_S:g} s and was cut short "
                "(FastDDS's participant deletion livelock, eProsima/Fast-DDS#6513; what it sent is "
                "recorded)",
                file=sys.stderr,
            )
            print(p.stack_report(), file=sys.stderr)
        for p in self.processes:
            if p.name in forced:
                print(
                    f"cnc run: {p.name} did not exit on SIGINT after the run; ended with {p.ended_by}",
                    file=sys.stderr,
                )
                print(p.stack_report(), file=sys.stderr)
        return forced, sorted(p.name for p in cut)

    def _raise_if_a_node_exited(self) -> None:
        for p in self.processes:
            if p.poll() is not None:
                raise GraphError(f"{p.name} exited early with {p.returncode}:\n{p.tail()}")

    def _wait_for_recorder(self, watcher: _ProgressWatcher, topics: list[str]) -> None:
        deadline = time.monotonic() + self.START_TIMEOUT_S
        while watcher.unmatched(topics):
            watcher.spin_once(0.05)
            self._raise_if_a_node_exited()
            if time.monotonic() > deadline:
                missing = ", ".join(watcher.unmatched(topics))
                raise GraphError(f"the recorder matched no publisher of {missing}")

    def _follow(self, watcher: _ProgressWatcher) -> float:
        """Wait until the plant has run every tick and the recorder holds every message; returns the
        plant's wall time of the ticks. Progress comes from the recorder (5 Hz): the runner subscribes
        to no per-tick topic, so it costs the graph nothing per tick."""
        Ts, end_tick = self.config.sample_period_s, self.plan.ticks
        bar = _ProgressBar(end_tick * Ts, enabled=self.progress)
        stall = _StallCheck(self.START_TIMEOUT_S, self.STALL_TIMEOUT_S, end_tick)
        cpu_at_start: dict[str, float] | None = None
        while "wall_s" not in watcher.diagnostics:
            watcher.spin_once(0.05)
            if cpu_at_start is None and watcher.clock_ticks > 0:
                cpu_at_start = {p.name: _cpu_seconds(p.pid) for p in self.processes}
                self._moments["first_tick"] = time.monotonic()
            stall.check(watcher.clock_ticks)
            self._raise_if_a_node_exited()
            bar.update(min(watcher.clock_ticks, end_tick) * Ts, watcher.rtf())
        self._moments["last_tick"] = time.monotonic()
        wall_s = float(watcher.diagnostics["wall_s"])
        bar.finish(end_tick * Ts / wall_s if wall_s > 0 else 0.0)
        # Stop nothing until the recorder holds every message: samples a reliable publisher has not yet
        # delivered are lost when its process ends.
        expected = self.expected_counts()
        deadline = time.monotonic() + self.DRAIN_TIMEOUT_S
        self._drain(watcher, expected, deadline)
        # And every /diagnostics this runner received (the plant's closing status among them), for a
        # few seconds more: the count is this runner's, not the contract's (a status the recorder
        # matched too late for is not worth the whole drain timeout).
        expected["/diagnostics"] = watcher.diagnostics_received
        self._drain(watcher, expected, min(deadline, time.monotonic() + self.DIAGNOSTICS_DRAIN_S))
        # CPU each node spent on the ticks (start-up excluded), in µs per tick: where the time goes.
        cpu_at_end = {p.name: _cpu_seconds(p.pid) for p in self.processes}
        start_cpu = cpu_at_start or dict.fromkeys(cpu_at_end, 0.0)
        self.cpu_us_per_tick = {n: 1e6 * (cpu_at_end[n] - start_cpu[n]) / end_tick for n in cpu_at_end}
        # Once the recorder holds everything, before any node stops: each process's peak so far.
        self.peak_rss_mb = {p.name: _peak_rss_mb(p.pid) for p in self.processes}
        return wall_s

    def _drain(self, watcher: _ProgressWatcher, expected: dict[str, int], deadline: float) -> None:
        while time.monotonic() < deadline and not watcher.holds(expected):
            watcher.spin_once(0.05)
            self._raise_if_a_node_exited()  # a recorder that dies now must not leave the runner waiting

    def expected_counts(self) -> dict[str, int]:
        """Messages per topic that a complete recording of the run holds."""
        plan = self.plan
        monitor, interp = RUN_PARAMETERS["monitor"], RUN_PARAMETERS["interpolator"]
        topics = contract_topics(plan.axes)
        expected = {t: plan.ticks for t, spec in topics.items() if spec.per_tick}
        expected["/clock"] += 1  # the final clock, at the end of the last tick
        expected["/monitor/tracking_error"] -= plan.delay_steps  # from tick d on: reference(k - d)
        # Every statistics period and at the end, the last one final.
        expected["/monitor/statistics"] = -(-plan.ticks // monitor["statistics_period_ticks"].default)
        # Every reference the interpolator sends for the last clock (the end point held on): stopping
        # it earlier would make the recording depend on how far it had got.
        lookahead = interp["lookahead_ticks"].default, interp["hold_lookahead_ticks"].default
        expected["/cnc/reference"] = 1 + last_tick_allowed(plan.ticks, plan.ticks, *lookahead)
        return expected

    def _report(self, recording: Path, wall_s: float, diagnostics: dict[str, str]) -> dict[str, Any]:
        from contour_monitor.analysis import RUN_SIGNALS, read_recording

        rec = read_recording(recording, self.config.sample_period_s)
        n = self.plan.ticks
        signals = {name: _first_ticks(getattr(rec, name), n) for name in RUN_SIGNALS}
        dropped = int(np.sum(np.any(np.isnan(signals["feedback_position_mm"]), axis=1)))
        self._raise_if_ticks_missing(recording, signals)
        # The fault is read back from the recording, where a servo's trip is recorded.
        fault = first_trip(rec.diagnostics, self.plan.axes)
        time_s = np.arange(n) * self.config.sample_period_s
        # A long program's errors and windows through the compiled kernels (the same bits; README
        # "Speed"): in Python they took longer than the ticks themselves.
        compiled = compiled_kernels_pay(n)
        result = self.setup.evaluate(time_s, *signals.values(), fault=fault, compiled=compiled)
        summary = result.summary()
        summary.update(
            {
                "wall_s": wall_s,
                "sim_s": self.plan.sim_s,
                "rtf": self.plan.sim_s / wall_s if wall_s > 0 else float("inf"),
                "dropped_ticks": dropped,
                "clock": self.clock_mode,
                "composed": self.compose,
                "message_counts": rec.message_counts,
                "domain_id": self.domain_id,
                "cpu_us_per_tick": self.cpu_us_per_tick,
                "peak_rss_mb": self.peak_rss_mb,
            }
        )
        if self.clock_mode == "wall":
            summary["tick_period"] = {k: _number(v) for k, v in diagnostics.items()}
            summary["realtime_scheduling"] = bool(self.realtime)
        else:
            summary["recorder_waits"] = int(diagnostics.get("recorder_waits", 0))
        if self.record is not None:
            summary["recording"] = str(recording)
        return summary

    def _raise_if_ticks_missing(self, recording: Path, signals: dict[str, np.ndarray]) -> None:
        n = self.plan.ticks
        topics = {
            "/drive/feedback": "feedback_position_mm",
            "/drive/true_state": "true_position_mm",
            "/cnc/reference": "reference_mm",
            "/axis_*/command": "command_v",
            "/axis_*/estimate": "estimate",
        }
        if self.clock_mode == "wall":
            # A wall-clock tick does not wait for the servos: a late command is a deadline miss (the
            # plant holds the previous one and counts it), not a gap in the recording.
            del topics["/axis_*/command"], topics["/axis_*/estimate"]
        missing = {
            topic: int(np.sum(np.any(np.isnan(signals[name].reshape(n, -1)), axis=1)))
            for topic, name in topics.items()
        }
        if any(missing.values()):
            text = ", ".join(f"{t}: {k}" for t, k in missing.items() if k)
            raise GraphError(f"ticks missing from the recording {recording} (of {n}): {text}")


def _stop_times(stops: dict[str, float]) -> str:
    """``plant 0.01 s, monitor 1.69 s``: each node's stop, for a line on stderr."""
    return ", ".join(f"{name} {s:.2f} s" for name, s in stops.items())


def _first_ticks(arr: np.ndarray, n: int) -> np.ndarray:
    """The first ``n`` ticks of a per-tick array, NaN where the recording ends early."""
    if len(arr) >= n:
        return arr[:n]
    return np.vstack([arr, np.full((n - len(arr), *arr.shape[1:]), np.nan)])


def _cpu_seconds(pid: int) -> float:
    """User + system CPU time of a running process (s), from /proc; NaN when unavailable."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return float("nan")


def _peak_rss_mb(pid: int) -> float:
    """Peak resident memory of a running process so far (MB: its ``VmHWM``), from /proc; NaN when
    unavailable."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    except (OSError, IndexError, ValueError):
        pass
    return float("nan")


class _StallCheck:
    """Raises :class:`GraphError` when the graph does not start, or stops ticking, in time."""

    def __init__(self, start_timeout_s: float, stall_timeout_s: float, end_tick: int) -> None:
        self.start_timeout_s, self.stall_timeout_s, self.end_tick = start_timeout_s, stall_timeout_s, end_tick
        self.started = time.monotonic()
        self.last = (0, self.started)

    def check(self, clock_ticks: int) -> None:
        now = time.monotonic()
        if clock_ticks != self.last[0]:
            self.last = (clock_ticks, now)
        elif clock_ticks == 0 and now - self.started > self.start_timeout_s:
            raise GraphError(f"no /clock within {self.start_timeout_s:.0f} s: the graph did not start")
        elif clock_ticks > 0 and now - self.last[1] > self.stall_timeout_s:
            if clock_ticks > self.end_tick:
                raise GraphError(
                    f"the plant ran every tick (the recorder holds {clock_ticks} /clock) but its final "
                    f"/diagnostics did not reach the runner within {self.stall_timeout_s:.0f} s"
                )
            raise GraphError(
                f"the graph stalled at tick {clock_ticks}: no progress for {self.stall_timeout_s:.0f} s"
            )


class _PlantLifecycleClient:
    """The runner's client of the plant's lifecycle: ``/plant/change_state`` and, as the answer when the
    service's own is lost, ``/plant/transition_event`` (the answer is lost while the plant's service has
    not yet matched this client's response reader; seen in CI: "failed to send response (timeout)")."""

    def __init__(self, node) -> None:
        from lifecycle_msgs.msg import TransitionEvent
        from lifecycle_msgs.srv import ChangeState

        self._node, self._request = node, ChangeState.Request
        self._client = node.create_client(ChangeState, "/plant/change_state")
        self._reached: list[int] = []  #: the goal state of every transition the plant announced
        self._events = node.create_subscription(
            TransitionEvent, "/plant/transition_event", lambda m: self._reached.append(m.goal_state.id), 10
        )

    def __enter__(self) -> _PlantLifecycleClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self._node.destroy_client(self._client)
        self._node.destroy_subscription(self._events)

    def ready(self) -> bool:
        """The service and the transition events are matched."""
        return self._client.service_is_ready() and self._events.get_publisher_count() > 0

    def change(self, transition, goal: int, watcher, deadline: float, check=lambda: None) -> bool | None:
        """Request ``transition`` (lifecycle_msgs/Transition), spinning ``watcher`` and calling ``check``
        meanwhile: True when the plant reached state ``goal``, False when it refused, None when nothing
        came by ``deadline`` (monotonic s)."""
        seen = len(self._reached)
        future = self._client.call_async(self._request(transition=transition))
        while not (future.done() or goal in self._reached[seen:]):
            if time.monotonic() > deadline:
                return None
            watcher.spin_once(0.02)
            check()
        return goal in self._reached[seen:] or future.result().success


class RunProgress:
    """How far a run is, as ``node`` reads it: the plant's /diagnostics and the recorder's progress.

    The runner follows its runs through it, and so does a test that starts the nodes by hand.
    """

    def __init__(self, node) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from std_msgs.msg import String

        from cnc_ros.contract import reader_qos, serialized_reader

        self.diagnostics: dict[str, str] = {}  #: the plant's status: key -> value
        self.recorded: dict[str, int] = {}  #: messages the recorder holds, per topic
        self.recorder_publishers: dict[str, int] = {}  #: publishers the recorder matched, per topic
        self.diagnostics_received = 0  #: /diagnostics messages this node received
        # The plant's /diagnostics is latched (transient local): its final status reaches this node
        # even when this reader matched the plant's writer only after the run ended.
        node.create_subscription(
            DiagnosticArray, "/diagnostics", self._on_diagnostics, reader_qos("/diagnostics")
        )
        serialized_reader(node, String, "/recorder/progress", self._on_progress)

    @property
    def clock_ticks(self) -> int:
        """Ticks the recorder has seen on /clock."""
        return self.recorded.get("/clock", 0)

    def holds(self, expected: dict[str, int]) -> bool:
        """The recorder has at least the ``expected`` number of messages of every topic."""
        return all(self.recorded.get(t, 0) >= n for t, n in expected.items())

    def unmatched(self, topics: list[str]) -> list[str]:
        """The ``topics`` of which the recorder has matched no publisher yet."""
        return [t for t in topics if self.recorder_publishers.get(t, 0) < 1]

    def _on_progress(self, data: bytes) -> None:
        with contextlib.suppress(ValueError):  # not the recorder's: the last good report stands
            progress = read_recorder_progress(data)
            self.recorded, self.recorder_publishers = progress.counts, progress.publishers

    def _on_diagnostics(self, msg) -> None:
        self.diagnostics_received += 1
        for status in msg.status:
            if status.name == "plant":
                self.diagnostics.update({kv.key: kv.value for kv in status.values})


class _ProgressWatcher(RunProgress):
    """The runner's own small rclpy node reading the progress, and the real-time factor it shows."""

    def __init__(self, context, sample_period_s: float) -> None:
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node

        self.node = Node("cnc_run", context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.period_s = sample_period_s
        self.first_wall: float | None = None
        self.last_wall = 0.0
        self._watch_thread: threading.Thread | None = None
        super().__init__(self.node)

    def _on_progress(self, data: bytes) -> None:
        super()._on_progress(data)
        now = time.monotonic()
        if self.clock_ticks and self.first_wall is None:
            self.first_wall = now
        self.last_wall = now

    def rtf(self) -> float:
        if self.first_wall is None or self.last_wall <= self.first_wall:
            return 0.0
        return self.clock_ticks * self.period_s / (self.last_wall - self.first_wall)

    def spin_once(self, timeout_s: float) -> None:
        self.executor.spin_once(timeout_sec=timeout_s)

    def wake_on_exit(self, pids: Sequence[int]) -> None:
        """Wake :meth:`spin_once` as soon as one of ``pids`` ends (a thread polls a pidfd of each), so
        that the runner stops the plant within milliseconds of a node's death, not at its next message
        or poll: on the wall clock the ticks and the amplifiers end with that stop."""
        fds = []
        for pid in pids:
            with contextlib.suppress(OSError):  # already gone: the next check sees it
                fds.append(os.pidfd_open(pid))
        guard = self.node.create_guard_condition(lambda: None)
        self._stop_watch = os.pipe()

        def watch() -> None:
            poller = select.poll()
            for fd in (*fds, self._stop_watch[0]):
                poller.register(fd, select.POLLIN)
            ready = {fd for fd, _ in poller.poll()}
            if self._stop_watch[0] not in ready:
                guard.trigger()
            for fd in fds:
                os.close(fd)

        self._watch_thread = threading.Thread(target=watch, name="cnc-run-exits", daemon=True)
        self._watch_thread.start()

    def destroy(self) -> None:
        if self._watch_thread is not None:  # ended before the guard condition goes
            os.write(self._stop_watch[1], b"x")
            self._watch_thread.join()
            for fd in self._stop_watch:
                os.close(fd)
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

    def finish(self, rtf: float) -> None:
        """The final value (the recorder's 5 Hz progress lags the plant), then the end of the bar."""
        if not self.enabled:
            return
        self.last_decile = -1  # a line is due even when the last one fell in the same decile
        self.update(self.total, rtf)
        if self.tty:
            sys.stderr.write("\n")
