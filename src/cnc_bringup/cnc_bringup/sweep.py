"""`cnc sweep`: a grid of in-process engine runs on a Dask cluster, and one table of their results.

The grid is the product of the values of every ``--param`` (in the order given), the paths, the
strategies and the seeds. Each point is the configuration ``cnc sim --set`` builds from the same
``key=value`` texts (:func:`cnc_core.config.apply_overrides`, after the sweep's own ``--set``), and
every point is validated on the client before any run, so that a bad key or value is refused with one
line. Each run is ``cnc sim``'s: an :class:`~cnc_bringup.engine.Engine` on the point's configuration,
path, strategy and seed, whose summary is the row's metrics; a row therefore equals ``cnc sim --json
--set ...`` of its point to the last digit.

The runs go to a Dask cluster: by default a local one of worker processes (the engine is pure Python
and holds the GIL), or an existing one at ``--scheduler tcp://host:8786`` whose workers run this same
installation. Dask and pyarrow are imported when a sweep runs, not when ``cnc`` starts. Nothing here
imports rclpy.
"""

from __future__ import annotations

import argparse
import csv
import itertools
import json
import math
import os
import sys
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cnc_core.config import (
    ConfigError,
    Field,
    MachineConfig,
    apply_overrides,
    dotted_items,
    load_config,
    machine_fields,
    parse_override,
)
from cnc_core.strategy import STRATEGY_NAMES

from .preflight import InputError, add_kernels_argument, check_kernels, check_record_path, check_seed

__all__ = ["Dimension", "Sweep", "add_sweep_arguments", "best_row", "flat_row", "parse_param", "run_point"]

#: The axis wildcard of ``--param``: ``axes.*.<key>`` sets ``<key>`` of every configured axis alike.
AXIS_WILDCARD = "axes.*."

#: Significant digits of the values of ``start:stop:n``, so that 0:1:11 gives 0.3, not 0.30000000000000004.
SPAN_DIGITS = 12


@dataclass(frozen=True)
class Dimension:
    """One ``--param``: the dotted keys it sets together and their values, as texts ``--set`` takes."""

    keys: tuple[str, ...]
    values: tuple[str, ...]


def _span(text: str, field: Field | None, key: str) -> tuple[str, ...] | None:
    """The values of ``start:stop:n`` (n evenly spaced, both ends included), or None for another form."""
    parts = text.split(":")
    if len(parts) != 3:
        return None
    try:
        start, stop, n = float(parts[0]), float(parts[1]), int(parts[2])
    except ValueError:
        raise ConfigError("--param", None, key, f"{text!r} is not start:stop:n (e.g. 0:1:11)") from None
    if n < 1:
        raise ConfigError("--param", None, key, f"{text!r}: n must be at least 1")
    values = [start] if n == 1 else [start + (stop - start) * i / (n - 1) for i in range(n)]
    values = [float(f"{v:.{SPAN_DIGITS}g}") for v in values]
    if field is not None and field.kind is int:
        if any(v != round(v) for v in values):
            raise ConfigError("--param", None, key, f"{text!r} gives non-integer values for an integer key")
        return tuple(str(round(v)) for v in values)
    return tuple(repr(v) for v in values)


def parse_param(text: str, config: MachineConfig) -> Dimension:
    """``key=v1,v2,...`` or ``key=start:stop:n``; ``axes.*.<key>`` names that key of every axis.

    Only the form is checked here; the keys and values are checked by the schema with the grid.
    """
    key, sep, values = text.partition("=")
    key, values = key.strip(), values.strip()
    if not sep or not key or not values:
        raise ConfigError("--param", None, "", f"{text!r} is not key=v1,v2,... or key=start:stop:n")
    if key.startswith(AXIS_WILDCARD):
        leaf = key[len(AXIS_WILDCARD) :]
        keys = tuple(f"axes.{a}.{leaf}" for a in config.axis_names)
    else:
        keys = (key,)
    span = _span(values, machine_fields(config.axis_names).get(keys[0]), key)
    items = span if span is not None else tuple(v.strip() for v in values.split(","))
    if not all(items):
        raise ConfigError("--param", None, key, f"{values!r} has an empty value")
    return Dimension(keys, items)


@dataclass(frozen=True)
class Sweep:
    """The validated grid: the configuration of every combination of ``--param`` values, the paths,
    strategies and seeds, and what every run shares (``--cutting``)."""

    dimensions: tuple[Dimension, ...]
    overrides: tuple[tuple[str, ...], ...]  #: the ``key=value`` texts of each combination
    configs: tuple[MachineConfig, ...]  #: the configuration of each combination, as ``cnc sim --set``'s
    paths: tuple[str, ...]
    strategies: tuple[str | None, ...]  #: None: the switches of each combination's configuration
    seeds: tuple[int, ...]
    cutting: bool
    record: Path | None = None  #: ``--record DIR``: one MCAP file per run there
    kernels: str = "auto"  #: what the engine steps with (:meth:`cnc_bringup.engine.Engine.run`)

    def record_path(self, index: int, path: str, strategy: str, seed: int) -> Path | None:
        """Where run ``index`` (its place in grid order) is recorded, if ``--record`` is given."""
        if self.record is None:
            return None
        return self.record / f"{index:04d}_{Path(path).stem}_{strategy}_seed{seed}.mcap"

    @property
    def points(self) -> list[tuple[int, str, str, int]]:
        """(combination, path, strategy, seed) of every run, in grid order (the table's row order)."""
        grid = itertools.product(range(len(self.configs)), self.paths, self.strategies, self.seeds)
        return [(c, path, s or _default_strategy(self.configs[c]), seed) for c, path, s, seed in grid]

    def row_overrides(self, combination: int) -> dict[str, Any]:
        """The overridden keys of a combination by dotted name, with their values as ``--set`` reads them."""
        return dict(parse_override(text) for text in self.overrides[combination])


def _combination_config(
    loaded: MachineConfig, sets: Sequence[str], overrides: Sequence[str]
) -> MachineConfig:
    """``cnc sim --config F --set S... --set O...``'s configuration (``loaded`` is F's); a refusal of a
    value of the grid names ``--param`` (``sets`` alone were checked before)."""
    try:
        return apply_overrides(loaded, [*sets, *overrides])
    except ConfigError as exc:
        if exc.path != "--set" and not exc.path.endswith(" with --set"):
            raise
        raise ConfigError(f"--param {' '.join(overrides)}", None, exc.key, exc.message) from None


def _default_strategy(config: MachineConfig) -> str:
    """The strategy ``cnc sim`` runs without ``--strategy``: the configuration's switches, if Table 2's."""
    name = config.default_strategy().name
    if name not in STRATEGY_NAMES:
        raise ConfigError(
            config.path,
            None,
            "controller",
            f"the switches select {name}, not one of {', '.join(STRATEGY_NAMES)}",
        )
    return name


def _strategies(given: Sequence[str] | None) -> tuple[str | None, ...]:
    if not given:
        return (None,)
    names = tuple(s.strip() for text in given for s in text.split(","))
    for name in names:
        if name not in STRATEGY_NAMES:
            raise InputError(f"--strategy: {name!r} is not one of {', '.join(STRATEGY_NAMES)}")
    return names


def _record_directory(record: Path | None) -> Path | None:
    """``--record DIR`` as an absolute path (workers elsewhere write there), if it is a directory."""
    if record is None:
        return None
    if not record.is_dir():
        raise InputError(f"--record {record}: not a directory")
    return record.resolve()


def build_sweep(args: argparse.Namespace) -> Sweep:
    """Every point of the grid of ``args``, each configuration validated, before any run.

    Raises :class:`~cnc_core.config.ConfigError` for a bad key or value (also one that only a
    combination makes bad, such as a bandwidth at Nyquist), :class:`InputError` for a bad strategy or
    seed count, and :class:`~cnc_interpolator.gcode.GCodeError` or ``OSError`` for a bad program.
    """
    from cnc_interpolator.build import build_interpolator

    check_kernels(args.kernels, args.cutting)
    loaded = load_config(args.config)
    base = apply_overrides(loaded, args.overrides)
    dimensions = tuple(parse_param(text, base) for text in args.param)
    combos = [
        tuple(f"{key}={value}" for dim, value in zip(dimensions, values, strict=True) for key in dim.keys)
        for values in itertools.product(*(d.values for d in dimensions))
    ]
    configs = tuple(_combination_config(loaded, args.overrides, c) for c in combos)
    if args.seeds < 1:
        raise InputError(f"--seeds: expected at least 1, got {args.seeds}")
    try:
        check_seed(args.seeds - 1)
    except InputError as exc:
        raise InputError(f"--seeds {args.seeds}: the last seed: {exc}") from None
    paths = tuple(args.path or ["circle"])
    for path in dict.fromkeys(paths):
        build_interpolator(path, base)  # a G-code error is refused here, not on a worker
    sweep = Sweep(
        dimensions=dimensions,
        overrides=tuple(combos),
        configs=configs,
        paths=paths,
        strategies=_strategies(args.strategy),
        seeds=tuple(range(args.seeds)),
        cutting=args.cutting,
        record=_record_directory(args.record),
        kernels=args.kernels,
    )
    if sweep.record is not None:
        for i, (_, path, strategy, seed) in enumerate(sweep.points):  # before any run, as cnc sim does
            check_record_path(sweep.record_path(i, path, strategy, seed))
    if None in sweep.strategies:
        for config in configs:  # switches that are no strategy of Table 2 are refused here, not on a worker
            _default_strategy(config)
    return sweep


# ------------------------------------------------------------------------------------------ a run
def run_point(
    config: MachineConfig,
    path: str,
    strategy: str,
    seed: int,
    cutting: bool,
    record: str | None = None,
    kernels: str = "python",
) -> dict[str, Any]:
    """The summary ``cnc sim --json`` prints for this point, and with ``record`` the MCAP file ``cnc sim
    --record`` writes: one run of the grid (a worker runs them in batches, :func:`run_batch`).

    A worker designs the servo of a machine once (:mod:`axis_servo.design_cache`: the design depends on
    the axis model and the design settings, not on the path, strategy, seed or α). ``kernels``: what
    the engine steps with (:meth:`Engine.run`; the compiled kernels give the same bits).
    """
    from .engine import prepare_run

    return _run_prepared(prepare_run(config, path, strategy, seed, cutting), seed, record, kernels)


def _run_prepared(prepared, seed: int, record: str | None, kernels: str) -> dict[str, Any]:
    """The summary of an engine on ``prepared`` seeded ``seed`` (and its MCAP file with ``record``)."""
    from .engine import Engine

    engine = Engine.from_prepared(prepared, seed)
    started = time.perf_counter()
    result = engine.run(kernels)
    if record is not None:
        from .sim_record import record_engine_run

        record_engine_run(engine, result, Path(record), time.perf_counter() - started)
    return result.summary()


@dataclass(frozen=True)
class _RunFailed:
    """A run of a batch raised: which one (its place in the batch) and the exception's line."""

    index: int
    error: str


def run_batch(
    configs: dict[int, MachineConfig],
    points: Sequence[tuple[int, str, str, int, str | None]],
    cutting: bool,
    kernels: str,
) -> list[dict[str, Any]] | _RunFailed:
    """What :func:`run_point` gives for each ``(combination, path, strategy, seed, record)`` in turn,
    on the configurations by combination; the task a Dask worker runs. One task per run cost a compiled run's
    time again in Dask's scheduling and in sending the configuration; a batch sends each configuration
    once, and its runs that differ only in the seed share the program, the reference and the plan
    (:meth:`Engine.from_prepared`). The first run that raises ends the batch (:class:`_RunFailed`)."""
    from .engine import prepare_run

    prepared: dict[tuple[int, str, str], Any] = {}
    rows = []
    for i, (combination, path, strategy, seed, record) in enumerate(points):
        try:
            key = (combination, path, strategy)
            if key not in prepared:
                prepared[key] = prepare_run(configs[combination], path, strategy, seed, cutting)
            rows.append(_run_prepared(prepared[key], seed, record, kernels))
        except Exception as exc:  # reported on the client, naming the point
            return _RunFailed(i, f"{type(exc).__name__}: {exc}")
    return rows


# ------------------------------------------------------------------------------------------ rows
def flat_row(row: dict[str, Any]) -> dict[str, Any]:
    """A row with its nested metrics as dotted columns (``contour_error_um.max``), as the table holds it."""
    return dotted_items(row)


def _metric(row: dict[str, Any], metric: str) -> float | None:
    value = flat_row(row).get(metric)
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    return float(value)


def check_metric(row: dict[str, Any], metric: str) -> None:
    """:class:`InputError` unless ``metric`` names a number of the row (a dotted column)."""
    if _metric(row, metric) is None:
        numeric = [
            k for k, v in flat_row(row).items() if isinstance(v, int | float) and not isinstance(v, bool)
        ]
        raise InputError(f"--best: {metric!r} is not a metric of the rows (one of: {', '.join(numeric)})")


def best_row(rows: Sequence[dict[str, Any]], metric: str) -> dict[str, Any]:
    """The row with the smallest |metric|: every metric of ``cnc sim`` is an error (smaller is better;
    the signed rest errors by their size). NaN never wins; ties go to the first row in grid order."""
    check_metric(rows[0], metric)
    scored = [(abs(v), i) for i, row in enumerate(rows) if (v := _metric(row, metric)) is not None and v == v]
    if not scored:
        raise InputError(f"--best: {metric} is NaN in every row")
    return rows[min(scored)[1]]


def write_table(rows: Sequence[dict[str, Any]], prefix: Path) -> tuple[Path, Path]:
    """``PREFIX.parquet`` and ``PREFIX.csv``: one row per run, dotted columns, floats to the last digit."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    flat = [flat_row(r) for r in rows]
    columns = list(dict.fromkeys(k for r in flat for k in r))
    parquet, text = prefix.with_name(prefix.name + ".parquet"), prefix.with_name(prefix.name + ".csv")
    # Columns named explicitly: from_pylist would take them from the first row only, and a row may lack
    # a key others have (the ballbar figures of circular programs).
    pq.write_table(pa.table({c: [r.get(c) for r in flat] for c in columns}), parquet)
    with text.open("w", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, fieldnames=columns)
        writer.writeheader()
        writer.writerows({k: repr(v) if isinstance(v, float) else v for k, v in r.items()} for r in flat)
    return parquet, text


# ------------------------------------------------------------------------------------------ Dask
class _Progress:
    """Runs done on stderr: a bar on a terminal, a line every ~10 % otherwise."""

    def __init__(self, total: int, enabled: bool) -> None:
        self.total, self.enabled, self.tty = total, enabled, sys.stderr.isatty()
        self.start = time.perf_counter()
        self.shown = -1

    def update(self, done: int, sim_s: float) -> None:
        if not self.enabled:
            return
        wall = time.perf_counter() - self.start
        rate = sim_s / wall if wall > 0 else 0.0
        text = f"{done}/{self.total} runs, {wall:.1f} s, {rate:.1f} sim-s/wall-s"
        if self.tty:
            filled = done * 30 // self.total
            sys.stderr.write(f"\r[{'#' * filled}{'.' * (30 - filled)}] {text}")
            if done == self.total:
                sys.stderr.write("\n")
            sys.stderr.flush()
        elif done * 10 // self.total > self.shown or done == self.total:
            self.shown = done * 10 // self.total
            print(f"cnc sweep: {text}", file=sys.stderr)


def _client(scheduler: str | None, workers: int | None):
    """A Dask client of the cluster at ``scheduler``, or of a new local cluster of worker processes."""
    import logging

    from distributed import Client, LocalCluster

    if scheduler is not None:
        if workers is not None:
            raise InputError("--workers: the cluster at --scheduler has its own workers")
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise InputError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
        try:
            client.wait_for_workers(1, timeout=30)
        except TimeoutError:
            client.close()
            raise InputError(f"--scheduler {scheduler}: no worker joined the cluster within 30 s") from None
        return client
    n = workers if workers is not None else len(os.sched_getaffinity(0))
    if n < 1:
        raise InputError(f"--workers: expected at least 1, got {n}")
    cluster = LocalCluster(
        n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None, silence_logs=logging.ERROR
    )
    return Client(cluster)


class SweepError(RuntimeError):
    """A run failed on a worker; ``str()`` names the point and the worker's error."""


def run_sweep(
    sweep: Sweep, client, *, best: str | None = None, progress: bool = True
) -> list[dict[str, Any]]:
    """Every point of ``sweep`` on ``client``'s cluster; the rows in grid order.

    A row is the point's overrides by dotted key, then ``cnc sim --json``'s summary (``path``,
    ``strategy``, ``seed``, ... and every metric). ``best`` is checked against the first row that
    arrives, so a misspelt metric stops the sweep there.
    """
    from distributed import as_completed

    points = sweep.points
    records = [None if (r := sweep.record_path(i, *p[1:])) is None else str(r) for i, p in enumerate(points)]
    batches = _batches(len(points), _worker_count(client))
    futures = client.map(
        run_batch,
        [{c: sweep.configs[c] for c, *_ in points[b]} for b in batches],
        [[(*points[i], records[i]) for i in range(len(points))[b]] for b in batches],
        [sweep.cutting] * len(batches),
        [sweep.kernels] * len(batches),
        pure=False,
    )
    index = {f.key: b for f, b in zip(futures, batches, strict=True)}
    rows: list[dict[str, Any] | None] = [None] * len(points)
    bar, sim_s, done = _Progress(len(points), progress), 0.0, 0
    for future in as_completed(futures):
        batch = index[future.key]
        try:
            summaries = future.result()
        except Exception as exc:  # the worker itself failed (a run's own error comes as _RunFailed)
            client.cancel(futures)
            raise SweepError(
                f"runs {batch.start}-{batch.stop - 1} of the grid: {type(exc).__name__}: {exc}"
            ) from None
        if isinstance(summaries, _RunFailed):
            client.cancel(futures)
            combination, path, strategy, seed = points[batch.start + summaries.index]
            raise SweepError(
                f"run {path}, {strategy}, seed {seed} {' '.join(sweep.overrides[combination])}: "
                f"{summaries.error}"
            )
        for i, summary in zip(range(len(points))[batch], summaries, strict=True):
            rows[i] = {**sweep.row_overrides(points[i][0]), **summary}
            if records[i] is not None:
                rows[i]["record"] = records[i]
            done += 1
            if best is not None and done == 1:
                check_metric(rows[i], best)
            sim_s += summary["ticks"] * summary["sample_period_s"]
        bar.update(done, sim_s)
    return rows


#: Batches per worker: enough for the progress bar and for an even finish, few enough that Dask's
#: cost per task stays small beside the runs.
BATCHES_PER_WORKER = 8


def _worker_count(client) -> int:
    return max(len(client.scheduler_info(n_workers=-1)["workers"]), 1)


def _batches(runs: int, workers: int) -> list[slice]:
    """Consecutive slices of the grid's runs, about :data:`BATCHES_PER_WORKER` per worker."""
    size = max(math.ceil(runs / (workers * BATCHES_PER_WORKER)), 1)
    return [slice(start, min(start + size, runs)) for start in range(0, runs, size)]


def _count(n: int, noun: str, plural: str = "") -> str:
    return f"{n} {noun}" if n == 1 else f"{n} {plural or noun + 's'}"


def _describe(sweep: Sweep) -> str:
    sizes = [
        f"{_count(len(d.values), 'value')} of {d.keys[0] if len(d.keys) == 1 else ', '.join(d.keys)}"
        for d in sweep.dimensions
    ]
    sizes += [_count(len(sweep.paths), "path"), _count(len(sweep.strategies), "strategy", "strategies")]
    sizes.append(_count(len(sweep.seeds), "seed"))
    return " x ".join(sizes)


def format_rows(sweep: Sweep, rows: Iterable[dict[str, Any]]) -> list[str]:
    """One line per run: its overrides, path, strategy, seed and the contour error (µm)."""
    keys = [k for d in sweep.dimensions for k in d.keys]
    head = [f"{k:>12s}" for k in keys] + [f"{'path':8s} {'strategy':20s} {'seed':>4s}"]
    lines = [" ".join(head) + " | contour max    rms | Table 2 window max    rms"]
    for r in rows:
        c, w = r["contour_error_um"], r["table2_error_um"]["contour_error_um"]
        cells = [f"{r[k]!s:>{max(12, len(k))}s}" for k in keys] + [
            f"{r['path']:8s} {r['strategy']:20s} {r['seed']:4d}"
        ]
        lines.append(
            " ".join(cells) + f" | {c['max']:11.3f} {c['rms']:6.3f} | {w['max']:18.3f} {w['rms']:6.3f}"
        )
    return lines


def add_sweep_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``cnc sweep`` beside ``--config`` and ``--set`` (which apply to every run)."""
    p.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="KEY=V1,V2,...|KEY=START:STOP:N",
        help="a grid dimension over one configuration key (repeatable; the grid is their product); "
        "axes.*.KEY sets KEY of every axis",
    )
    p.add_argument("--path", action="append", default=None, help="circle, diamond or FILE.ngc (repeatable)")
    p.add_argument(
        "--strategy", action="append", default=None, help="repeatable or a comma list (default: the file's)"
    )
    p.add_argument("--seeds", type=int, default=1, help="seeds 0..N-1 of every point (default 1)")
    p.add_argument("--cutting", action="store_true", help="apply the Section 5.2 milling force in every run")
    p.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT", help="an existing Dask cluster")
    p.add_argument(
        "--workers", type=int, default=None, help="local cluster: worker processes (default: cores)"
    )
    p.add_argument(
        "--output", type=Path, default=None, metavar="PREFIX", help="write PREFIX.parquet, PREFIX.csv"
    )
    p.add_argument(
        "--record", type=Path, default=None, metavar="DIR", help="one MCAP per run here, as cnc sim --record"
    )
    p.add_argument("--best", default=None, metavar="METRIC", help="print the row of smallest |METRIC|")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    add_kernels_argument(p, default="auto")


def _warm_up(kernels: str) -> None:
    """Import the engine on a worker before the clock starts (its first run would pay for it), and
    with compiled kernels load their code from numba's cache (or compile it) with one short run."""
    from . import engine

    if kernels != "python":
        engine.Engine(load_config(), "diamond", "ppc").run("compiled")


def _run_on_cluster(sweep: Sweep, args: argparse.Namespace) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """The rows, and the cluster's figures: ``startup_s`` (cluster up, engine imported on every worker),
    ``wall_s`` (first run submitted to last row in), ``sim_s`` and ``sim_s_per_wall_s``."""
    start = time.perf_counter()
    client = _client(args.scheduler, args.workers)
    try:
        client.run(_warm_up, sweep.kernels)
        startup_s = time.perf_counter() - start
        workers = _worker_count(client)
        start = time.perf_counter()
        rows = run_sweep(sweep, client, best=args.best, progress=not args.no_progress)
        wall_s = time.perf_counter() - start
    finally:
        cluster = client.cluster
        client.close()
        if cluster is not None:
            cluster.close()
    sim_s = sum(r["ticks"] * r["sample_period_s"] for r in rows)
    return rows, {
        "runs": len(rows),
        "workers": workers,
        "scheduler": args.scheduler or "local",
        "startup_s": startup_s,
        "wall_s": wall_s,
        "sim_s": sim_s,
        "sim_s_per_wall_s": sim_s / wall_s if wall_s > 0 else math.inf,
    }


def sweep_command(args: argparse.Namespace) -> int:
    """`cnc sweep`: validate the grid, run it on the cluster, print and write the table."""
    sweep = build_sweep(args)
    if args.output is not None and not args.output.parent.is_dir():
        raise InputError(f"--output: no directory {str(args.output.parent)!r}")
    try:
        rows, report = _run_on_cluster(sweep, args)
    except SweepError as exc:
        print(f"cnc sweep: {exc}", file=sys.stderr)
        return 1
    if args.output is not None:
        report["table"] = [str(p) for p in write_table(rows, args.output)]
    if args.best is not None:
        report["best"] = best_row(rows, args.best)
    if args.json:
        print(json.dumps({**report, "rows": rows}))
        return 0
    print(
        f"cnc sweep: {_describe(sweep)} = {_count(len(rows), 'run')} "
        f"on {_count(report['workers'], 'worker')} ({report['scheduler']})"
    )
    print("\n".join(format_rows(sweep, rows)))
    print(
        f"runs {len(rows)}, startup_s {report['startup_s']:.3f}, wall_s {report['wall_s']:.3f}, "
        f"sim_s {report['sim_s']:.3f}, sim_s_per_wall_s {report['sim_s_per_wall_s']:.1f}"
    )
    for path in report.get("table", []):
        print(f"wrote {path}")
    if args.best is not None:
        print(f"best by {args.best} (smallest |value|):")
        print(json.dumps(report["best"]))
    return 0
