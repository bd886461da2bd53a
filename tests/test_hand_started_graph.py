"""The README's lines for starting the nodes by hand, run exactly as written: each node its own process
with the shipped parameter file, no runner.

The plant must run the circle to its end and stop by itself (the shipped nodes.yaml holds the circle's
ticks), and the recording must equal what `cnc run` records for the circle with the same seed and
strategy, topic by topic and payload by payload. Own ROS_DOMAIN_ID (85-86), localhost discovery; every
process is stopped at the end and none may be left.
"""

import shlex
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader

from cnc_bringup.graph import GraphRunner, RunProgress, publishers_before_the_plant
from cnc_core.config import load_config
from cnc_ros.harness import NodeGraph, NodeProcess, domain_processes, stop_processes

from repository import REPO

pytestmark = pytest.mark.slow

#: The README's lines, from the repository's root, each in its own terminal (the recorder first, the
#: plant, which starts the ticks once its peers are there, last).
README_LINES = (
    ".venv/bin/recorder --ros-args --params-file src/cnc_bringup/config/nodes.yaml",
    ".venv/bin/monitor --ros-args --params-file src/cnc_bringup/config/nodes.yaml",
    ".venv/bin/interpolator --ros-args --params-file src/cnc_bringup/config/nodes.yaml",
    ".venv/bin/servo --ros-args --params-file src/cnc_bringup/config/nodes.yaml -r __ns:=/axis_x",
    ".venv/bin/servo --ros-args --params-file src/cnc_bringup/config/nodes.yaml -r __ns:=/axis_y",
    ".venv/bin/plant --ros-args --params-file src/cnc_bringup/config/nodes.yaml",
)
#: What the shipped nodes.yaml runs (its header says so; tests/test_node_parameters.py checks it).
PATH, STRATEGY, SEED, RECORDING = "circle", "zpetc+ppc+dc+ffric", 0, "circle.mcap"
#: Generous: a busy two-core machine runs the circle at 0.5-1.5x real time, after seconds of start-up.
RUN_TIMEOUT_S = 300.0
DRAIN_TIMEOUT_S = 120.0
#: Topics whose payloads depend on the wall clock (the plant's timing report), not on the run.
WALL_CLOCK_TOPICS = {"/diagnostics"}


def test_readme_shows_these_lines():
    readme = (REPO / "README.md").read_text()
    for line in README_LINES:
        assert line in readme, f"README.md lacks the line {line!r}"


def _messages(path: Path) -> dict[str, list[tuple[int, bytes]]]:
    out: dict[str, list[tuple[int, bytes]]] = {}
    with open(path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages(log_time_order=True):
            out.setdefault(channel.topic, []).append((message.log_time, message.data))
    return out


def _start_as_written(workdir: Path, domain: int, lines: tuple[str, ...]) -> list[NodeProcess]:
    # The lines are relative to the repository's root; the recorder writes circle.mcap into its working
    # directory. A directory that links the root's .venv and src runs them verbatim without writing there.
    for link in (".venv", "src"):
        if not (workdir / link).exists():
            (workdir / link).symlink_to(REPO / link)
    procs = []
    for line in lines:
        args = shlex.split(line)
        name = f"{Path(args[0]).name}-{README_LINES.index(line)}"
        procs.append(NodeProcess(args, domain, name=name, log_path=workdir / f"{name}.log", cwd=workdir))
    return procs


def _wait_until_the_recorder_names_only_the_plant(graph, progress, procs: list[NodeProcess]) -> None:
    """As the README says: the plant last, once the recorder waits for none but the plant's topics."""
    topics = publishers_before_the_plant(("x", "y"))
    deadline = time.monotonic() + RUN_TIMEOUT_S
    while progress.unmatched(topics):
        assert time.monotonic() < deadline, f"the recorder did not match {topics}: " + procs[0].tail(30)
        graph.spin_until(lambda: False, 0.2)
        _fail_if_one_exited(procs)


def _fail_if_one_exited(procs: list[NodeProcess]) -> None:
    for p in procs:
        if p.poll() is not None:
            pytest.fail(f"{p.name} exited early with {p.returncode}:\n{p.tail(30)}")


def _run_by_hand(tmp_path: Path, domain: int, expected: dict[str, int]) -> Path:
    workdir = tmp_path / "by_hand"
    workdir.mkdir()
    graph = NodeGraph(domain, tmp_path)
    procs: list[NodeProcess] = []
    try:
        progress = RunProgress(graph.node)
        procs = _start_as_written(workdir, domain, README_LINES[:-1])
        _wait_until_the_recorder_names_only_the_plant(graph, progress, procs)
        procs += _start_as_written(workdir, domain, README_LINES[-1:])
        deadline = time.monotonic() + RUN_TIMEOUT_S
        while "wall_s" not in progress.diagnostics:  # the plant's report at the end of its ticks
            assert time.monotonic() < deadline, "the plant did not finish the circle: " + procs[-1].tail(30)
            graph.spin_until(lambda: "wall_s" in progress.diagnostics, 1.0)
            _fail_if_one_exited(procs)
        assert int(progress.diagnostics["ticks"]) == expected["/drive/feedback"]
        # The plant stops by itself: no tick beyond its last, however long we wait for the recorder. What
        # never arrives is named by the comparison with `cnc run`'s recording.
        graph.spin_until(lambda: progress.holds(expected), DRAIN_TIMEOUT_S)
        _fail_if_one_exited(procs)
    finally:
        # As the runner does: SIGINT to the plant (the last line), then to each other node, then to the
        # recorder (the first line), so that it drains what the others sent; one at a time.
        stop_processes([[p] for p in procs[-1:] + procs[1:-1] + procs[:1]], grace_s=10.0)
        graph.close()
    for p in procs:
        assert p.ended_by == "SIGINT" and p.returncode in (0, -2, 130), (
            f"{p.name}:\n{p.tail(30)}\n{p.stack_report()}"
        )
    return workdir / RECORDING


def test_readme_lines_run_the_circle_as_cnc_run_does(tmp_path):
    config = load_config()
    runner = GraphRunner(
        config, PATH, STRATEGY, seed=SEED, record=tmp_path / "cnc_run.mcap", progress=False, domain_id=86
    )
    expected = runner.expected_counts()
    by_hand = _messages(_run_by_hand(tmp_path, 85, expected))
    assert domain_processes(85) == [], "a node started by hand is still running"
    try:
        runner.run()
    finally:
        runner.stop_all()
    cnc_run = _messages(tmp_path / "cnc_run.mcap")
    assert set(by_hand) == set(cnc_run)
    assert all(len(cnc_run[t]) == n for t, n in expected.items()), "cnc run's own recording is incomplete"
    differ = [_difference(t, by_hand[t], cnc_run[t]) for t in sorted(set(cnc_run) - WALL_CLOCK_TOPICS)]
    differ = [d for d in differ if d]
    assert not differ, "the hand-started graph recorded otherwise than cnc run:\n" + "\n".join(differ)


def _difference(topic: str, by_hand: list[tuple[int, bytes]], cnc_run: list[tuple[int, bytes]]) -> str:
    """What differs between two recordings of ``topic`` (log time in ns, payload), or ''."""
    if by_hand == cnc_run:
        return ""
    missing = sorted({t for t, _ in cnc_run} - {t for t, _ in by_hand})
    extra = sorted({t for t, _ in by_hand} - {t for t, _ in cnc_run})
    return (
        f"{topic}: {len(by_hand)} messages, cnc run {len(cnc_run)}; missing at {missing[:5]} ns, "
        f"extra at {extra[:5]} ns" + ("" if missing or extra else "; same stamps, other payloads")
    )
