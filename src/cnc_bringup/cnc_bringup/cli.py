"""The `cnc` command line: design reports now; simulation and the node graph as they land.

Exit codes: 0 success, 2 bad input (configuration, arguments), 1 a run that faulted.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .config import ConfigError, load_config


def _add_design(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("design", help="servo design of one axis (Sections 2-3 of the paper)")
    p.add_argument("--axis", required=True, help="axis name from the configuration (x or y)")
    p.add_argument("--config", type=Path, default=None, help="machine configuration YAML (default: shipped)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the report")
    p.add_argument(
        "--plot", type=Path, default=None, metavar="DIR", help="write the Bode plots of Fig. 2 here"
    )
    p.set_defaults(run=_run_design)


def _run_design(args: argparse.Namespace) -> int:
    from .design_report import design_summary, format_report, servo_design_for_axis, write_bode_plots

    config = load_config(args.config)
    design = servo_design_for_axis(config, args.axis)
    summary = design_summary(design, args.axis)
    if args.json:
        print(json.dumps(summary))
    else:
        print(format_report(summary, config.path))
    if args.plot is not None:
        for path in write_bode_plots(design, args.axis, args.plot):
            print(f"wrote {path}", file=sys.stderr)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="cnc", description="CNC feed-drive emulator (Erkorkmaz & Altintas 2001)"
    )
    sub = parser.add_subparsers(dest="command", required=True)
    _add_design(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.run(args)
    except ConfigError as exc:
        print(f"cnc {args.command}: configuration error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
