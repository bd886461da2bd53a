"""Many consecutive ``cnc run``s of the circle: does every run print its JSON and end every node cleanly?

Issue #9 point 7. Each run is ``cnc run --path circle --json --no-progress`` on its own ROS domain, with
its stdout and stderr kept under ``--keep``. While a run goes, the script watches the run's node
processes (children of ``cnc``, read from /proc); once the plant has exited (the end of the ticks), any
node still alive ``--dump-after`` seconds later is dumped with ``py-spy dump`` (Python and native stacks)
into the run's folder: that is the evidence of a hang. Prints one JSON object: runs, runs with their JSON,
runs with a forced shutdown, runs with a node whose teardown hit its deadline, exit codes, dumps taken,
and the median wall time.

    .venv/bin/python bench/shutdown_loop.py --runs 200 [--keep out/shutdown_loop]
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent


def _children(pid: int) -> dict[int, str]:
    """Descendant pids of ``pid`` with their command lines (Linux /proc)."""
    parents: dict[int, int] = {}
    commands: dict[int, str] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            commands[int(entry.name)] = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        parents[int(entry.name)] = int(stat.rsplit(")", 1)[1].split()[1])
    found: dict[int, str] = {}
    frontier = [pid]
    while frontier:
        parent = frontier.pop()
        for child, ppid in parents.items():
            if ppid == parent and child not in found:
                found[child] = commands.get(child, "")
                frontier.append(child)
    return found


def _node_name(command: str) -> str:
    """``plant``, ``servo /axis_x``, ...: the node's executable in its command line. A console script runs
    as ``.../python3.11 .../bin/plant ...`` (its shebang): the interpreter is not the name."""
    words = command.split()
    scripts = [w for w in words if not Path(w).name.startswith("python")]
    executable = Path(scripts[0]).name if scripts else ""
    return f"{executable} {command.split('__ns:=')[1].split()[0]}" if "__ns:=" in command else executable


def _one_run(index: int, folder: Path, domain: int, dump_after_s: float, py_spy: str | None) -> dict:
    folder.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    start = time.monotonic()
    with (folder / "stdout").open("wb") as out, (folder / "stderr").open("wb") as err:
        proc = subprocess.Popen(
            [str(BIN / "cnc"), "run", "--path", "circle", "--json", "--no-progress"],
            stdout=out,
            stderr=err,
            env=env,
            cwd=folder,
        )
        plant_seen = False
        plant_gone_at = None
        dumped: set[int] = set()
        while proc.poll() is None:
            nodes = _children(proc.pid)
            plant_alive = any(_node_name(c) == "plant" for c in nodes.values())
            plant_seen = plant_seen or plant_alive
            if plant_seen and not plant_alive and plant_gone_at is None:
                plant_gone_at = time.monotonic()
            if plant_gone_at is not None and time.monotonic() - plant_gone_at > dump_after_s and py_spy:
                for pid, command in nodes.items():
                    if pid in dumped or "python" not in command and "/bin/" not in command:
                        continue
                    dumped.add(pid)
                    name = _node_name(command).replace(" ", "_").replace("/", "")
                    with (folder / f"py-spy_{name}_{pid}.txt").open("wb") as dump:
                        subprocess.run(
                            [py_spy, "dump", "--native", "--pid", str(pid)], stdout=dump, stderr=dump
                        )
            time.sleep(0.05)
    wall_s = time.monotonic() - start
    text = (folder / "stdout").read_text(errors="replace").strip()
    summary = None
    try:
        summary = json.loads(text.splitlines()[-1]) if text else None
    except json.JSONDecodeError:
        summary = None
    return {
        "run": index,
        "returncode": proc.returncode,
        "json": summary is not None,
        "forced_shutdown": (summary or {}).get("forced_shutdown") or {},
        "teardown_cut": (summary or {}).get("teardown_cut") or [],
        "dumps": len(dumped),
        "wall_s": wall_s,
        "shutdown_s": (summary or {}).get("shutdown_s"),
        "node_stop_s": (summary or {}).get("node_stop_s"),
    }


def _slow(node_stop_s: dict[str, float] | None) -> dict[str, float]:
    """The nodes whose stop took longer than the runner's ``SLOW_STOP_S`` (it kept their logs then)."""
    from cnc_bringup.graph import GraphRunner

    return {name: s for name, s in (node_stop_s or {}).items() if s > GraphRunner.SLOW_STOP_S}


def _commit() -> str:
    """The revision whose code ran: the commit of this script's checkout, "+dirty" with local changes."""
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=REPO, capture_output=True, text=True).stdout
    dirty = subprocess.run(["git", "status", "--porcelain"], cwd=REPO, capture_output=True, text=True).stdout
    return head.strip() + ("+dirty" if dirty.strip() else "")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=200)
    parser.add_argument("--keep", type=Path, default=REPO / "out" / "shutdown_loop")
    parser.add_argument(
        "--domain", type=int, default=220 + os.getpid() % 12, help="above the tests' fixed domains"
    )
    parser.add_argument("--dump-after", type=float, default=2.0, help="seconds after the plant's exit")
    parser.add_argument("--output", type=Path, default=None, help="also write the JSON here")
    args = parser.parse_args()
    py_spy = shutil.which("py-spy", path=str(BIN)) or shutil.which("py-spy")
    runs = []
    for i in range(args.runs):
        runs.append(_one_run(i, args.keep / f"run_{i:03d}", args.domain, args.dump_after, py_spy))
        print(json.dumps(runs[-1]), file=sys.stderr, flush=True)
    report = {
        "runs": len(runs),
        "with_json": sum(r["json"] for r in runs),
        "forced_shutdown": sum(bool(r["forced_shutdown"]) for r in runs),
        "forced_nodes": dict(collections.Counter(n for r in runs for n in r["forced_shutdown"])),
        "teardown_cut": sum(bool(r["teardown_cut"]) for r in runs),
        "teardown_cut_nodes": dict(collections.Counter(n for r in runs for n in r["teardown_cut"])),
        "returncodes": dict(collections.Counter(str(r["returncode"]) for r in runs)),
        "runs_with_dumps": [r["run"] for r in runs if r["dumps"]],
        "median_wall_s": statistics.median(r["wall_s"] for r in runs) if runs else None,
        # Runs in which a node was slow to stop after its SIGINT (cnc run then keeps the node logs).
        "slow_stops": {r["run"]: slow for r in runs if (slow := _slow(r["node_stop_s"]))},
        "py_spy": py_spy is not None,
        "commit": _commit(),
    }
    print(json.dumps(report))
    if args.output is not None:
        args.output.write_text(json.dumps({"report": report, "runs": runs}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
