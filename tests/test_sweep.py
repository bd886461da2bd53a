"""`cnc sweep` (issue #11, point 2): the grid, its refusals, the table, and Dask clusters.

A row of a sweep equals `cnc sim --json --set` of the same point key for key, as JSON prints it (to the
last digit); the same sweep through a real `dask scheduler` with two `dask worker` processes and on the
default local cluster gives the same table byte for byte. A bad key or value of the grid is refused with
one line, exit 2, before any cluster starts.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from cnc_bringup import sweep as sweep_module
from cnc_bringup.cli import build_parser, main
from cnc_bringup.sweep import best_row, build_sweep, flat_row, parse_param, write_table
from cnc_core.config import load_config

BIN = Path(sys.executable).parent
ALPHA = "axes.*.friction_compensation_alpha"
#: A grid that changes the servo design (bandwidth) and the feedforward (α): 2 × 2 × 2 seeds.
GRID = ["--param", f"{ALPHA}=0.3,0.9", "--param", "controller.bandwidth_hz=30,36", "--seeds", "2"]
GRID += ["--path", "circle", "--strategy", "zpetc+ppc+dc+ffric", "--no-progress", "--json"]


def _json(argv: list[str]) -> dict:
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(argv) == 0
    return json.loads(out.getvalue())


# ------------------------------------------------------------------------------------- the grid
def test_a_list_a_span_and_the_axis_wildcard():
    config = load_config()
    listed = parse_param("controller.bandwidth_hz=30, 40,1e1", config)
    assert listed.keys == ("controller.bandwidth_hz",) and listed.values == ("30", "40", "1e1")
    # 0:1:11 is 0, 0.1, ..., 1 as written by hand, not 0.30000000000000004 (3 · 0.1 in binary).
    span = parse_param(f"{ALPHA}=0:1:11", config)
    assert span.keys == tuple(f"axes.{a}.friction_compensation_alpha" for a in config.axis_names)
    assert [float(v) for v in span.values] == [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0]
    assert parse_param("simulation.plant_substeps=2:8:4", config).values == ("2", "4", "6", "8")
    assert parse_param("controller.damping_ratio=0.7:0.7:1", config).values == ("0.7",)


@pytest.mark.parametrize(
    "argv, names",
    [
        (["--param", "controller.bandwith_hz=30"], "controller.bandwith_hz: unknown key"),
        (["--param", "controller.bandwidth_hz=30,600"], "600 Hz is at or above the Nyquist limit"),
        (["--param", f"{ALPHA}=0.5,abc"], "expected float, got the string 'abc'"),
        # One ':' is not start:stop:n but a list of the one value "0:1", which the schema refuses.
        (["--param", f"{ALPHA}=0:1"], "expected float, got the string '0:1'"),
        (["--param", f"{ALPHA}=0:1:x"], "is not start:stop:n"),
        (["--param", "simulation.plant_substeps=1:2:3"], "non-integer values for an integer key"),
        (["--param", "controller.bandwidth_hz"], "is not key=v1,v2"),
        (["--strategy", "ppc,pid"], "--strategy: 'pid' is not one of"),
        # Without --strategy each point runs its own switches, which must be a strategy of Table 2.
        (["--param", "controller.disturbance_cancellation=true,false"], "zpetc+ppc+ffric, not one of"),
        (["--seeds", "0"], "--seeds: expected at least 1"),
        (["--path", "no_such_program.ngc"], "no_such_program.ngc"),
    ],
)
def test_a_bad_grid_is_one_line_and_exit_2_before_any_cluster(argv, names, capsys, monkeypatch):
    def no_cluster(*_args):
        raise AssertionError("a cluster was started for a bad grid")

    monkeypatch.setattr(sweep_module, "_client", no_cluster)
    code = main(["sweep", *argv])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and err.startswith("cnc sweep: ") and names in err, err


def test_without_strategy_each_point_runs_the_switches_of_its_configuration():
    args = build_parser().parse_args(["sweep", "--param", "controller.friction_feedforward=true,false"])
    points = build_sweep(args).points
    assert [(combination, strategy) for combination, _, strategy, _ in points] == [
        (0, "zpetc+ppc+dc+ffric"),
        (1, "zpetc+ppc+dc"),
    ]


def test_best_is_the_smallest_magnitude_and_the_first_of_equals():
    rows = [
        {"seed": 0, "rest_error_um": {"after": {"x": -0.5}}, "contour_error_um": {"max": 3.0}},
        {"seed": 1, "rest_error_um": {"after": {"x": 0.7}}, "contour_error_um": {"max": 2.0}},
        {"seed": 2, "rest_error_um": {"after": {"x": 0.9}}, "contour_error_um": {"max": 2.0}},
        {"seed": 3, "rest_error_um": {"after": {"x": float("nan")}}, "contour_error_um": {"max": 9.0}},
    ]
    assert best_row(rows, "contour_error_um.max")["seed"] == 1
    assert best_row(rows, "rest_error_um.after.x")["seed"] == 0
    assert flat_row(rows[0]) == {"seed": 0, "rest_error_um.after.x": -0.5, "contour_error_um.max": 3.0}
    from cnc_bringup.preflight import InputError

    with pytest.raises(InputError, match="not a metric"):
        best_row(rows, "contour_error_um.mean")


def test_the_table_has_every_column_of_every_row(tmp_path):
    rows = [
        {"seed": 0, "path": "diamond"},
        {"seed": 1, "path": "circle", "ballbar": {"F_um": 2.5, "note": None}},
    ]
    parquet, text = write_table(rows, tmp_path / "t")
    expected = [
        {"seed": 0, "path": "diamond", "ballbar.F_um": None, "ballbar.note": None},
        {"seed": 1, "path": "circle", "ballbar.F_um": 2.5, "ballbar.note": None},
    ]
    assert pq.read_table(parquet).to_pylist() == expected
    with text.open() as f:
        assert [list(r) for r in csv.DictReader(f)] == [list(expected[0])] * 2


# ----------------------------------------------------------------------------- real clusters
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def _dask_cluster(workers: int):
    """A `dask scheduler` and ``workers`` `dask worker` processes on this host; every process group
    they started is stopped on the way out."""
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    common = dict(stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    procs = [
        subprocess.Popen(
            [str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
            **common,
        )
    ]
    try:
        for _ in range(workers):
            worker = [str(BIN / "dask"), "worker", address, "--nworkers", "1", "--nthreads", "1"]
            procs.append(subprocess.Popen([*worker, "--no-dashboard", "--host", "127.0.0.1"], **common))
        from distributed import Client

        deadline = time.monotonic() + 120
        while True:
            try:
                with Client(address, timeout="5s") as client:
                    client.wait_for_workers(workers, timeout=max(deadline - time.monotonic(), 1))
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.5)
        yield address
    finally:
        for p in procs:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()


def test_a_sweep_on_a_dask_cluster_equals_the_local_default_and_cnc_sim(tmp_path):
    with _dask_cluster(workers=2) as address:
        remote = _json(["sweep", *GRID, "--scheduler", address, "--output", str(tmp_path / "remote")])
    local = _json(["sweep", *GRID, "--output", str(tmp_path / "local")])
    assert remote["runs"] == local["runs"] == 8 and remote["workers"] == 2
    assert remote["rows"] == local["rows"]
    for ext in ("csv", "parquet"):
        assert (tmp_path / f"remote.{ext}").read_bytes() == (tmp_path / f"local.{ext}").read_bytes()
    assert set(remote) >= {"runs", "wall_s", "sim_s_per_wall_s", "rows"}
    # Grid order: α outermost, then bandwidth, then the seeds.
    points = [
        (r["axes.x.friction_compensation_alpha"], r["controller.bandwidth_hz"], r["seed"])
        for r in local["rows"]
    ]
    assert points == [(a, b, s) for a in (0.3, 0.9) for b in (30, 36) for s in (0, 1)]
    assert all(
        r["axes.y.friction_compensation_alpha"] == r["axes.x.friction_compensation_alpha"]
        for r in local["rows"]
    )

    # Every row is `cnc sim --set` of its point, to the last digit of what JSON prints.
    for row in (local["rows"][0], local["rows"][-1]):
        sets = [
            f"axes.{a}.friction_compensation_alpha={row['axes.x.friction_compensation_alpha']}" for a in "xy"
        ]
        sets.append(f"controller.bandwidth_hz={row['controller.bandwidth_hz']}")
        argv = [
            "sim",
            "--json",
            "--path",
            "circle",
            "--strategy",
            "zpetc+ppc+dc+ffric",
            "--seed",
            str(row["seed"]),
        ]
        sim = _json([*argv, *(x for s in sets for x in ("--set", s))])
        assert {k: json.dumps(row[k]) for k in sim} == {k: json.dumps(v) for k, v in sim.items()}
    # The bandwidth changes the design and α the feedforward: no two points give the same error.
    assert len({r["contour_error_um"]["max"] for r in local["rows"]}) == 8

    # The table holds the JSON rows, flattened to dotted columns, floats to the last digit.
    with (tmp_path / "local.csv").open() as f:
        table = list(csv.DictReader(f))
    parquet = pq.read_table(tmp_path / "local.parquet").to_pylist()
    for row, text, typed in zip(local["rows"], table, parquet, strict=True):
        flat = flat_row(row)
        assert list(text) == list(flat) == list(typed)
        assert typed == flat
        assert float(text["contour_error_um.max"]) == flat["contour_error_um.max"]


def _messages(path: Path) -> dict[str, list[tuple[int, bytes]]]:
    """Every message of an MCAP file by topic: (log time, payload)."""
    from mcap.reader import make_reader

    out: dict[str, list[tuple[int, bytes]]] = {}
    with path.open("rb") as f:
        for _, channel, message in make_reader(f).iter_messages(log_time_order=False):
            out.setdefault(channel.topic, []).append((message.log_time, message.data))
    return out


def test_record_writes_one_bag_per_run_as_cnc_sim_record_does(tmp_path):
    bags = tmp_path / "bags"
    bags.mkdir()
    argv = ["sweep", "--param", f"{ALPHA}=0.4", "--seeds", "2", "--workers", "1", "--record", str(bags)]
    report = _json([*argv, "--json", "--no-progress"])
    names = sorted(p.name for p in bags.iterdir())
    assert names == ["0000_circle_zpetc+ppc+dc+ffric_seed0.mcap", "0001_circle_zpetc+ppc+dc+ffric_seed1.mcap"]
    assert [Path(r["record"]).name for r in report["rows"]] == names
    sets = [f"--set=axes.{a}.friction_compensation_alpha=0.4" for a in "xy"]
    single = tmp_path / "sim.mcap"
    _json(["sim", "--json", "--seed", "1", *sets, "--record", str(single)])
    swept, alone = _messages(bags / names[1]), _messages(single)
    assert swept.keys() == alone.keys() and len(swept["/drive/feedback"]) == 3200
    # Every message the same, but the plant's closing /diagnostics, which carries the run's wall time.
    assert {t: m for t, m in swept.items() if t != "/diagnostics"} == {
        t: m for t, m in alone.items() if t != "/diagnostics"
    }
    # An existing file is not overwritten: refused before any run.
    assert main([*argv, "--no-progress"]) == 2


def test_batches_cover_the_grid_once_in_order():
    for runs, workers in ((1, 2), (7, 2), (200, 2), (420, 3), (16, 1)):
        batches = sweep_module._batches(runs, workers)
        assert [i for b in batches for i in range(runs)[b]] == list(range(runs))
        assert len(batches) <= workers * sweep_module.BATCHES_PER_WORKER


def test_a_batch_stops_at_its_first_failing_run_and_says_which(tmp_path):
    config = load_config()
    points = [(0, "diamond", "ppc", 0, None), (0, str(tmp_path / "gone.ngc"), "ppc", 1, None)]
    points.append((0, "circle", "ppc", 2, None))
    failed = sweep_module.run_batch({0: config}, points, False, "auto")
    assert isinstance(failed, sweep_module._RunFailed) and failed.index == 1
    assert failed.error.startswith("FileNotFoundError") and "gone.ngc" in failed.error
    rows = sweep_module.run_batch({0: config}, points[:1], False, "python")
    assert rows == [sweep_module.run_point(config, "diamond", "ppc", 0, False)]
