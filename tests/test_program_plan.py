"""The program plan of a run, computed once (cnc_bringup.plan.plan_program), against closed forms.

The run rests dwell_before_s at the start point, moves, and rests dwell_after_s at the end point
(machine.yaml, read here with plain YAML). A rest-to-rest jerk-limited move of length L under the feed
F, acceleration A and jerk J of Section 5 (F > A²/J, L long enough to reach F) lasts
T = L/F + F/A + A/J. The engine and the graph runner run from the same plan.
"""

import math

import numpy as np
import pytest
import yaml

from cnc_bringup.engine import Engine
from cnc_bringup.graph import GraphRunner
from cnc_bringup.plan import plan_program
from cnc_core.config import default_config_path, load_config

MACHINE = yaml.safe_load(default_config_path().read_text())
TS = MACHINE["sample_period_s"]
# Section 5: the circle of radius 35 mm and the diamond of side 49.497 mm, both from the bottom.
RADIUS_MM, SIDE_MM = 35.0, 49.497


def _move_s(length_mm: float) -> float:
    t = MACHINE["trajectory"]
    F, A, J = t["feed_mm_s"], t["acceleration_mm_s2"], t["jerk_mm_s3"]
    assert F > A * A / J and length_mm > F * (F / A + A / J)  # the closed form's conditions
    return length_mm / F + F / A + A / J


def _expected(motion_s: float) -> tuple[int, int, int]:
    """(ticks, motion start tick, motion end tick) of a run whose motion lasts ``motion_s``."""
    sim = MACHINE["simulation"]
    before, after = round(sim["dwell_before_s"] / TS), round(sim["dwell_after_s"] / TS)
    # The last tick of the motion is the first at rest: ceil, plus that tick.
    return before + math.ceil(motion_s / TS) + 1 + after, before, before + round(motion_s / TS)


@pytest.mark.parametrize(
    ("path", "strategy", "motion_s", "start_mm", "delay"),
    [
        # ZPETC on: its causal form lags the reference by its preview, 2 samples (Eq. 31).
        ("circle", "zpetc+ppc+dc+ffric", _move_s(2 * math.pi * RADIUS_MM), (0.0, -RADIUS_MM), 2),
        # The diamond comes to rest at each of its four corners: four moves of one side.
        ("diamond", "ppc", 4 * _move_s(SIDE_MM), (0.0, -SIDE_MM / math.sqrt(2)), 0),
        ("diamond", "ppc+dc", 4 * _move_s(SIDE_MM), (0.0, -SIDE_MM / math.sqrt(2)), 0),
        ("circle", "zpetc+ppc+dc", _move_s(2 * math.pi * RADIUS_MM), (0.0, -RADIUS_MM), 2),
    ],
    ids=lambda v: v if isinstance(v, str) else "",
)
def test_plan_against_the_closed_form(path, strategy, motion_s, start_mm, delay):
    plan = plan_program(load_config(), path, strategy)
    ticks, start, end = _expected(motion_s)
    assert (plan.ticks, plan.motion_start_tick, plan.motion_end_tick) == (ticks, start, end)
    assert plan.start_mm == pytest.approx(start_mm, abs=1e-9)
    assert plan.delay_steps == delay
    assert (plan.path, plan.strategy, plan.axes, plan.sample_period_s) == (path, strategy, ("x", "y"), TS)


def test_the_circle_is_the_readmes_run():
    # README: "circle, zpetc+ppc+dc+ffric, seed 0: 3200 ticks, motion 1.419 s, ZPETC delay 2 ticks".
    plan = plan_program(load_config(), "circle", "zpetc+ppc+dc+ffric")
    assert (plan.ticks, round(plan.duration_s, 3), plan.delay_steps) == (3200, 1.419, 2)


def test_engine_and_runner_run_the_same_plan():
    config = load_config()
    engine = Engine(config, "circle", "zpetc+ppc+dc+ffric", seed=1)
    runner = GraphRunner(config, "circle", "zpetc+ppc+dc+ffric", seed=1, progress=False, domain_id=99)
    assert runner.plan == engine.plan == plan_program(config, "circle", "zpetc+ppc+dc+ffric")
    result = engine.run()
    assert result.ticks == engine.plan.ticks
    # Tick 0 is before any step: the table where the plan puts it, initial_offset_mm short of the start.
    offset = MACHINE["simulation"]["initial_offset_mm"]
    np.testing.assert_allclose(
        result.record.true_position_mm[0], [0.0 - offset, -RADIUS_MM - offset], rtol=0, atol=1e-12
    )
    # The servos hold the start point: the reference of tick 0.
    np.testing.assert_allclose(result.record.reference_mm[0], [0.0, -RADIUS_MM], rtol=0, atol=1e-12)


def test_runner_expects_every_message_of_the_run():
    runner = GraphRunner(load_config(), "circle", "zpetc+ppc+dc+ffric", progress=False, domain_id=99)
    n = 3200
    expected = runner.expected_counts()
    for topic in ("/drive/feedback", "/drive/true_state", "/monitor/contour_error"):
        assert expected[topic] == n, topic
    for axis in ("x", "y"):
        assert expected[f"/axis_{axis}/command"] == expected[f"/axis_{axis}/estimate"] == n
    assert expected["/clock"] == n + 1  # and the clock at the end of the last tick
    assert expected["/monitor/tracking_error"] == n - 2  # reference(k - d) exists from tick d = 2 on
    assert expected["/monitor/statistics"] == 32  # every 100 ticks, the last at tick 3199
    # The interpolator sends the program (3200 ticks) and then holds the end point 500 ticks ahead of
    # the final clock: ticks 0 .. 3700 (README: "the circle's 3 701 references").
    assert expected["/cnc/reference"] == 3701
    assert "/cnc/program_info" not in expected and "/diagnostics" not in expected
