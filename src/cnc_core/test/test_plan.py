import pytest

from cnc_core.plan import ProgramPlan


def _plan(**changes) -> ProgramPlan:
    # The paper's circle (Section 5): R = 35 mm from the bottom, 0.88 s at rest, 1.419 s of motion.
    values = {
        "path": "circle",
        "strategy": "zpetc+ppc+dc",
        "axes": ("x", "y"),
        "sample_period_s": 0.001,
        "ticks": 3200,
        "start_mm": (0.0, -35.0),
        "motion_start_tick": 880,
        "motion_end_tick": 2299,
        "delay_steps": 2,
    }
    return ProgramPlan(**{**values, **changes})


def test_durations_follow_from_the_ticks():
    plan = _plan()
    assert plan.duration_s == pytest.approx(1.419, abs=1e-12)
    assert plan.sim_s == pytest.approx(3.2, abs=1e-12)


def test_initial_positions_are_the_offset_short_of_the_start_in_metres():
    # 12 µm short of the start on each axis (Fig. 3a's rest error before the motion).
    x_m, y_m = _plan().initial_positions_m(0.012)
    assert x_m == pytest.approx(-12e-6, rel=1e-12)
    assert y_m == pytest.approx(-0.035012, rel=1e-12)
    # Back in mm by one multiplication, as the plant node converts them: exactly what the engine sets.
    assert y_m * 1e3 == ((-35.0 - 0.012) * 1e-3) * 1e3


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"start_mm": (0.0,)}, "1 values for the 2 axes"),
        ({"motion_end_tick": 3201}, "outside the run"),
        ({"motion_start_tick": 2300}, "outside the run"),
        ({"delay_steps": -1}, "negative"),
    ],
)
def test_inconsistent_plans_are_refused(changes, message):
    with pytest.raises(ValueError, match=message):
        _plan(**changes)


def test_a_plan_is_immutable():
    with pytest.raises(AttributeError):
        _plan().ticks = 1  # type: ignore[misc]
