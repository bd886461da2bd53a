"""What `cnc run` prints beside the metrics: rounded figures, a progress bar that ends on its final
value, and the plant's wall-clock timing as numbers (no graph is started here)."""

import sys

from cnc_bringup.engine import Engine
from cnc_bringup.graph import _number, _ProgressBar
from cnc_bringup.reports import format_run
from cnc_core.config import load_config


def test_text_report_rounds_the_graph_figures():
    summary = Engine(load_config(), "circle", "ppc+dc").run().summary()
    sim_text = format_run(summary)
    # The figures of a graph run as the plant and the runner measure them, unrounded.
    summary.update({"wall_s": 1.8229437659999803, "sim_s": 3.2, "rtf": 3.2 / 1.8229437659999803})
    summary["dropped_ticks"] = 0
    lines = format_run(summary).splitlines()
    # The metrics' lines are `cnc sim`'s, unchanged; the graph's figures follow, rounded.
    assert lines[: len(sim_text.splitlines())] == sim_text.splitlines()
    assert lines[-4:] == ["  wall_s: 1.823", "  sim_s: 3.200", "  rtf: 1.76", "  dropped_ticks: 0"]
    assert "wall_s" not in sim_text  # `cnc sim` has no wall time


def test_progress_ends_on_its_final_value(capsys, monkeypatch):
    monkeypatch.setattr(sys.stderr, "isatty", lambda: False)
    bar = _ProgressBar(3.2, enabled=True)
    for sim_s in (0.0, 1.6, 2.81):  # the recorder's last progress message before the plant finished
        bar.update(sim_s, 1.5)
    bar.finish(1.62)
    lines = capsys.readouterr().err.splitlines()
    assert lines[-2] == "cnc run: 2.810/3.200 s simulated, 1.50x real time"
    assert lines[-1] == "cnc run: 3.200/3.200 s simulated, 1.62x real time"


def test_progress_on_a_terminal_ends_full(capsys, monkeypatch):
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)
    bar = _ProgressBar(3.2, enabled=True)
    bar.update(2.81, 1.5)
    bar.finish(1.62)
    err = capsys.readouterr().err
    assert err.endswith(f"\r[{'#' * 30}]  3.200/3.200 s sim, 1.62x\n")


def test_disabled_progress_prints_nothing(capsys):
    bar = _ProgressBar(3.2, enabled=False)
    bar.update(1.0, 1.0)
    bar.finish(1.0)
    assert capsys.readouterr().err == ""


def test_diagnostic_figures_become_numbers():
    # The plant's /diagnostics carries key-value strings (diagnostic_msgs/KeyValue).
    assert _number("2961") == 2961 and isinstance(_number("2961"), int)
    assert _number("1.05") == 1.05
    assert _number("15.2346") == 15.2346
    assert _number("3.6e-05") == 3.6e-05
