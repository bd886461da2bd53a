"""The `cnc` command line: design reports now; simulation and the node graph as they land.

Exit codes: 0 success, 2 bad input (configuration, arguments), 1 a run that faulted.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import gc
import importlib
import json
import os
import signal
import sys
import time
from pathlib import Path

from cnc_core.config import ConfigError, MachineConfig, apply_overrides, load_config

from .preflight import (
    InputError,
    add_kernels_argument,
    check_kernels,
    check_record_path,
    check_run_environment,
    check_seed,
)


def _add_config(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", type=Path, default=None, help="machine configuration YAML (default: shipped)")
    _add_set(p)


def _add_set(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--set",
        action="append",
        default=[],
        dest="overrides",
        metavar="KEY=VALUE",
        help="override one configuration key by its dotted name (repeatable), "
        "e.g. axes.x.friction_compensation_alpha=0.5",
    )


def _config(args: argparse.Namespace) -> MachineConfig:
    """The configuration of ``--config`` with every ``--set`` applied, checked as a file is."""
    return apply_overrides(load_config(args.config), args.overrides)


def _add_design(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("design", help="servo design of one axis (Sections 2-3 of the paper)")
    p.add_argument("--axis", required=True, help="axis name from the configuration (x or y)")
    _add_config(p)
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the report")
    p.add_argument(
        "--plot", type=Path, default=None, metavar="DIR", help="write the Bode plots of Fig. 2 here"
    )
    p.set_defaults(run=_run_design)


def _run_design(args: argparse.Namespace) -> int:
    from axis_servo.build import design_for_axis

    from .design_report import design_summary, format_report, write_bode_plots

    config = _config(args)
    design = design_for_axis(config, args.axis)
    summary = design_summary(design, args.axis)
    if args.json:
        print(json.dumps(summary))
    else:
        print(format_report(summary, config.path))
    if args.plot is not None:
        for path in write_bode_plots(design, args.axis, args.plot):
            print(f"wrote {path}", file=sys.stderr)
    return 0


def _add_program(p: argparse.ArgumentParser) -> None:
    from cnc_core.strategy import STRATEGY_NAMES

    p.add_argument("--path", default="circle", help="circle, diamond, or a G-code file (.ngc)")
    p.add_argument(
        "--strategy", default=None, choices=STRATEGY_NAMES, help="default: the configuration's switches"
    )
    p.add_argument("--cutting", action="store_true", help="apply the Section 5.2 milling force")
    p.add_argument("--seed", type=int, default=0, help="seed of the plant's random generator")


def _add_sim(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sim", help="run a program through the in-process engine (no middleware)")
    _add_program(p)
    _add_config(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--plot", type=Path, default=None, metavar="DIR", help="write the run's figures here")
    p.add_argument(
        "--record", type=Path, default=None, metavar="FILE.mcap", help="write the run as `cnc run` records it"
    )
    add_kernels_argument(p, default="auto")
    p.set_defaults(run=_run_sim)


def _strategy_or_default(args: argparse.Namespace, config) -> str:
    if args.strategy is not None:
        return args.strategy
    try:
        return config.default_strategy().name
    except ValueError as exc:
        raise ConfigError(config.path, None, "controller", str(exc)) from None


def _preflight(config: MachineConfig, path: str) -> None:
    """Refuse a program the machine cannot run (travel, feed, duration) before the servo design and
    rclpy are imported, which take seconds: the refusal takes the time of reading the program."""
    from cnc_interpolator.build import build_interpolator

    build_interpolator(path, config)


def _program_run(args: argparse.Namespace, config: MachineConfig) -> dict:
    """The program options of `cnc sim` and `cnc run` as the engine and the graph runner take them."""
    return {
        "path": args.path,
        "strategy": _strategy_or_default(args, config),
        "seed": check_seed(args.seed),
        "cutting": args.cutting,
    }


def _run_sim(args: argparse.Namespace) -> int:
    check_record_path(args.record)
    check_kernels(args.kernels, args.cutting)
    config = _config(args)
    _preflight(config, args.path)
    from .engine import Engine
    from .reports import format_run

    engine = Engine(config, **_program_run(args, config))
    _print_warnings(args, engine.program)
    started = time.perf_counter()
    result = engine.run(args.kernels)
    if args.record is not None:
        from .sim_record import record_engine_run

        record_engine_run(engine, result, args.record, time.perf_counter() - started)
    summary = result.summary()
    print(json.dumps(summary) if args.json else format_run(summary))
    if args.plot is not None:
        from .plots import write_run_plots

        for path in write_run_plots(result, args.plot):
            print(f"wrote {path}", file=sys.stderr)
    return _fault_exit("sim", summary)


def _fault_exit(command: str, summary: dict) -> int:
    """Exit code of a run that printed its report: 1, with one line naming it, after a trip."""
    if "fault" not in summary:
        return 0
    from axis_servo.following_error import trip_line

    print(f"cnc {command}: {trip_line(summary['fault'])}", file=sys.stderr)
    return 1


def _print_warnings(args: argparse.Namespace, program) -> None:
    """A program's warnings (clamped feeds, ``G64 P``, ...), one line each on stderr, before it runs."""
    for warning in program.warnings if program is not None else ():
        print(f"cnc {args.command}: warning: {warning}", file=sys.stderr)


def _add_compare(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("compare", help="every row of Table 2, emulated, beside the paper's measurements")
    p.add_argument("--seeds", type=int, default=5, help="runs per row (seeds 0..N-1); medians are reported")
    _add_config(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--plot", type=Path, default=None, metavar="DIR", help="write every run's figures here")
    p.set_defaults(run=_run_compare)


def _run_compare(args: argparse.Namespace) -> int:
    from .reports import compare_table2, format_comparison

    config = _config(args)
    if args.seeds < 1:
        print("cnc compare: --seeds must be at least 1", file=sys.stderr)
        return 2
    rows, results = compare_table2(config, seeds=range(args.seeds))
    print(
        json.dumps({"seeds": list(range(args.seeds)), "rows": rows}) if args.json else format_comparison(rows)
    )
    if args.plot is not None:
        from .plots import write_run_plots

        for result in results:
            for path in write_run_plots(result, args.plot):
                print(f"wrote {path}", file=sys.stderr)
    return 0


def _add_run(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="run a program through the ROS 2 node graph, one process per node")
    _add_program(p)
    p.add_argument(
        "--record", type=Path, default=None, metavar="FILE.mcap", help="keep the MCAP recording here"
    )
    p.add_argument(
        "--clock", choices=("lockstep", "wall"), default="lockstep", help="lockstep (default) or 1 kHz wall"
    )
    p.add_argument(
        "--compose",
        action="store_true",
        help="every node in one process on one thread, as a component container (lockstep only)",
    )
    _add_config(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.set_defaults(run=_run_graph)


def _run_graph(args: argparse.Namespace) -> int:
    if args.compose and args.clock != "lockstep":
        raise InputError("--compose: a composed graph runs in lockstep only (drop --clock wall)")
    # Before .graph is imported: loading rclpy's librcl exits at once (code 102) on an unknown RMW.
    check_seed(args.seed)
    check_run_environment(args.record)
    config = _config(args)
    _preflight(config, args.path)
    from .graph import GraphError, GraphRunner
    from .reports import format_run

    runner = GraphRunner(
        config,
        **_program_run(args, config),
        record=args.record,
        clock_mode=args.clock,
        progress=not args.no_progress,
        compose=args.compose,
    )
    _print_warnings(args, runner.program)
    try:
        with _stdout_to_stderr():
            result = runner.run()
    except GraphError as exc:
        print(f"cnc run: {exc}", file=sys.stderr)
        return 1
    print(json.dumps(result.summary) if args.json else format_run(result.summary))
    return _fault_exit("run", result.summary)


@contextlib.contextmanager
def _stdout_to_stderr():
    """Send what DDS (or any C library) writes to file descriptor 1 to stderr: stdout carries the report."""
    sys.stdout.flush()
    saved = os.dup(1)
    os.dup2(2, 1)
    try:
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


def _add_sweep(sub: argparse._SubParsersAction) -> None:
    from .sweep import add_sweep_arguments, sweep_command

    p = sub.add_parser("sweep", help="a grid of engine runs over keys, paths, strategies, seeds, on Dask")
    _add_config(p)
    add_sweep_arguments(p)
    p.set_defaults(run=sweep_command)


def _add_params(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("params", help="write the nodes' ROS parameter file generated from the configuration")
    _add_program(p)
    p.add_argument(
        "--clock", choices=("lockstep", "wall"), default="lockstep", help="lockstep (default) or 1 kHz wall"
    )
    p.add_argument(
        "--record",
        default=None,
        metavar="FILE.mcap",
        help="the recorder's output (default: <path>.mcap in the recorder's working directory)",
    )
    _add_config(p)
    p.add_argument("--output", type=Path, default=None, help="file to write (default: stdout)")
    p.set_defaults(run=_run_params)


def _run_params(args: argparse.Namespace) -> int:
    from .node_parameters import RunOptions, parameter_file_text
    from .plan import plan_program, program_machine

    config, _ = program_machine(_config(args), args.path)
    plan = plan_program(config, args.path, _strategy_or_default(args, config))
    record = args.record if args.record is not None else f"{Path(args.path).stem}.mcap"
    run = RunOptions(seed=check_seed(args.seed), cutting=args.cutting, clock_mode=args.clock, record=record)
    text = parameter_file_text(config, plan, run)
    if args.output is None:
        sys.stdout.write(text)
    else:
        args.output.write_text(text)
    return 0


def _add_strategy_seed_output(p: argparse.ArgumentParser, plot_help: str) -> None:
    """--strategy, --seed, --json and --plot of the commands that run one strategy (ballbar, bode)."""
    from cnc_core.strategy import STRATEGY_NAMES

    p.add_argument(
        "--strategy", default=None, choices=STRATEGY_NAMES, help="default: the configuration's switches"
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the plant's random generator")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--plot", type=Path, default=None, metavar="DIR", help=plot_help)
    _add_config(p)


def _run_module(module: str, args: argparse.Namespace) -> int:
    """A command whose logic is ``run_command(args, config, strategy)`` of ``cnc_bringup.<module>``."""
    config = _config(args)
    run_command = importlib.import_module(f"{__package__}.{module}").run_command
    return run_command(args, config, _strategy_or_default(args, config))


def _add_ballbar(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("ballbar", help="virtual ballbar: the circle both ways (G3, G2), ISO 230-4 figures")
    p.add_argument(
        "--radius", type=float, default=35.0, metavar="MM", help="circle radius (default: the paper's)"
    )
    p.add_argument(
        "--overrun", type=float, default=90.0, metavar="DEG", help="arc before and after the data circle"
    )
    p.add_argument(
        "--measure",
        choices=("true_position", "encoder"),
        default="true_position",
        help="what the ballbar reads: the table's true position (default) or the encoder",
    )
    _add_strategy_seed_output(p, "write the polar plot here")
    p.set_defaults(run=functools.partial(_run_module, "ballbar_command"))


def _add_bode(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bode", help="measured frequency response of one axis beside the model (Fig. 2)")
    p.add_argument("--axis", required=True, help="axis name from the configuration (x or y)")
    _add_strategy_seed_output(p, "write the measured Fig. 2 here")
    p.set_defaults(run=functools.partial(_run_module, "bode"))


def _add_replay(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "replay", help="republish a recording's messages at their recorded times (ros2 bag play)"
    )
    p.add_argument("bag", type=Path, help="a .mcap file or a rosbag2 bag directory")
    p.add_argument("--rate", type=float, default=1.0, help="speed factor on the recorded times (default 1)")
    p.add_argument("--topics", nargs="+", default=None, metavar="T", help="replay only these topics")
    p.add_argument("--loop", action="store_true", help="play again from the start until Ctrl-C")
    p.add_argument("--clock", action="store_true", help="publish /clock from the recorded log times")
    p.add_argument("--delay", type=float, default=0.0, metavar="S", help="seconds before the first message")
    p.add_argument(
        "--wait-for-subscribers", action="store_true", help="start once every topic has a subscriber"
    )
    p.set_defaults(run=lambda args: importlib.import_module(f"{__package__}.replay").run_command(args))


def _add_analyze(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "analyze", help="report of a recording (cnc run / cnc sim --record), from the bag alone"
    )
    p.add_argument("bag", type=Path, help="an .mcap file or a rosbag2 bag directory")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--plot", type=Path, default=None, metavar="DIR", help="write the figures (PNG) here")
    p.add_argument("--html", type=Path, default=None, metavar="FILE", help="write a self-contained page")
    p.set_defaults(run=_run_analyze)


def _run_analyze(args: argparse.Namespace) -> int:
    from .analyze import main as analyze_main

    return analyze_main(args)


def _add_resim(sub: argparse._SubParsersAction) -> None:
    from cnc_core.strategy import STRATEGY_NAMES

    p = sub.add_parser(
        "resim", help="a recording's run through the engine again, with changed gains or strategy"
    )
    p.add_argument(
        "bag", type=Path, help="a .mcap file or a rosbag2 bag directory of cnc run / cnc sim --record"
    )
    p.add_argument(
        "--strategy",
        default=None,
        choices=STRATEGY_NAMES,
        help="default: the recorded one (its switches after --set)",
    )
    _add_set(p)
    p.add_argument("--record", type=Path, default=None, metavar="FILE.mcap", help="write the new run here")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    resim = functools.partial(importlib.import_module, f"{__package__}.resim")
    p.set_defaults(run=lambda args: _fault_exit("resim", resim().run_command(args)))


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="cnc", description="CNC feed-drive emulator (Erkorkmaz & Altintas 2001)"
    )
    sub = parser.add_subparsers(dest="command", required=True)
    _add_design(sub)
    _add_sim(sub)
    _add_compare(sub)
    _add_run(sub)
    _add_params(sub)
    _add_ballbar(sub)
    _add_bode(sub)
    _add_sweep(sub)
    _add_replay(sub)
    _add_analyze(sub)
    _add_resim(sub)
    return parser


def _terminate(_signum, _frame):  # SIGTERM ends a run as Ctrl-C does: processes are stopped on the way out
    raise KeyboardInterrupt


def _error_kinds() -> dict[type[Exception], str]:
    """How each refusal is introduced on its one line (exit code 2). Imported only when one is raised:
    the G-code parser brings numpy, which ``cnc --help`` has no use for (0.1 s of its 0.3 s)."""
    from cnc_interpolator.gcode import GCodeError

    return {ConfigError: "configuration error: ", GCodeError: "G-code error: ", InputError: ""}


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    args.as_program = argv is None  # a command line, not a caller in its own process (a test)
    signal.signal(signal.SIGTERM, _terminate)
    try:
        return args.run(args)
    except KeyboardInterrupt:
        print(f"cnc {args.command}: interrupted", file=sys.stderr)
        return 130
    except tuple(_error_kinds()) as exc:  # evaluated only when an exception comes this far
        print(f"cnc {args.command}: {_error_kinds()[type(exc)]}{exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # the reader of stdout went away (`cnc ... | head`): nothing is wrong
        with contextlib.suppress(OSError):
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as exc:
        print(f"cnc {args.command}: {exc.strerror or exc}: {exc.filename or ''}", file=sys.stderr)
        return 2
    finally:
        # The command is done. The interpreter's collection at exit would scan every object that numpy,
        # scipy, python-control and rclpy left, for none of which a finalizer matters: py-spy saw a
        # `cnc run` whose node had died spend its last 0.5-1.5 s in gc_collect_main on a loaded host.
        # Frozen objects are left out of that collection. Only as the program (argv from the command
        # line): a caller of main() in its own process keeps its collector.
        if argv is None:
            gc.freeze()


if __name__ == "__main__":
    sys.exit(main())
