"""What the interpolator node publishes ahead of the clock: each tick once, in order, at the right time."""

import math

import pytest

from cnc_interpolator.interpolator import Interpolator
from cnc_interpolator.lookahead import Program, ReferenceStream, held_from_tick, last_tick_allowed
from cnc_interpolator.toolpath import paper_circle

from .conftest import SETTINGS, TS, A, F, J

# The circle's motion: 2π·35 mm at F plus the ramps F/A + A/J (rest to rest) = 1.418597 s.
MOTION_S = 2 * math.pi * 35.0 / F + F / A + A / J
# 50 ticks at rest, the motion rounded up to a tick, the first tick at rest, 100 more at rest.
CIRCLE_TICKS = 50 + math.ceil(MOTION_S / TS) + 1 + 100
LOOKAHEAD, HOLD = 10_000, 500


def circle() -> Program:
    return Program("circle", Interpolator(paper_circle(), None, SETTINGS))


@pytest.mark.parametrize(
    ("clock", "end", "lookahead", "hold", "last"),
    [
        (-1, None, LOOKAHEAD, HOLD, 499),  # not started: the start point, hold ticks ahead
        (100, None, LOOKAHEAD, HOLD, 600),
        (-1, None, 10, HOLD, 9),  # the hold lookahead is capped at the lookahead
        (-1, 3200, LOOKAHEAD, HOLD, 3199),  # a program shorter than the lookahead: all before tick 0
        (2698, 3200, LOOKAHEAD, HOLD, 3199),  # nothing past the end until the clock is hold ticks short
        (2700, 3200, LOOKAHEAD, HOLD, 3200),  # then the end point at rest, hold ticks ahead
        (5000, 3200, LOOKAHEAD, HOLD, 5500),
        (-1, 20_000, LOOKAHEAD, HOLD, 9999),  # a longer program: the lookahead
        (15_000, 20_000, LOOKAHEAD, HOLD, 19_999),
    ],
)
def test_last_tick_allowed(clock, end, lookahead, hold, last):
    assert last_tick_allowed(clock, end, lookahead, hold) == last


def test_program_places_the_reference_on_the_tick_clock_in_si_units():
    interp = Interpolator(paper_circle(), None, SETTINGS)
    prog = Program("circle", interp)
    assert prog.num_samples == CIRCLE_TICKS
    assert prog.reference(0) == ([0.0, -0.035], [0.0, 0.0])  # the circle's bottom, before the start
    prog.start_tick = 7
    assert prog.end_tick == 7 + CIRCLE_TICKS
    assert prog.reference(6) == ([0.0, -0.035], [0.0, 0.0])
    for i in (0, 60, 700, CIRCLE_TICKS - 1):  # multiplied, never divided: as the engine converts
        assert prog.reference(7 + i) == (
            (interp.position_mm[i] * 1e-3).tolist(),
            (interp.velocity_mm_s[i] * 1e-3).tolist(),
        )
    end_position, end_velocity = prog.reference(7 + CIRCLE_TICKS + 1000)
    assert end_position == pytest.approx([0.0, -0.035], abs=1e-12) and end_velocity == [0.0, 0.0]


def test_each_tick_goes_out_once_in_order_whatever_clocks_are_seen():
    stream = ReferenceStream(circle(), 100, 20, autostart=True)
    sent: list[int] = []
    # A polled reader sees only the newest clock: some ticks are skipped, some seen twice.
    for clock in (-1, -1, 0, 3, 3, 50, 51, 400, 1000, CIRCLE_TICKS + 5, CIRCLE_TICKS + 6):
        sent.extend(stream.due(clock))
    assert sent == list(range(CIRCLE_TICKS + 6 + 20 + 1))


def test_start_at_the_first_unpublished_tick_and_program_info():
    stream = ReferenceStream(circle(), LOOKAHEAD, HOLD, autostart=False)
    info = stream.info()
    assert not info["started"]
    assert info["start_tick"] is info["num_samples"] is info["motion_start_tick"] is None
    assert info["motion_end_tick"] is None and info["program_ticks"] == CIRCLE_TICKS
    assert stream.due(-1) == range(0, HOLD)  # the start point, hold ticks ahead
    assert stream.due(3) == range(HOLD, HOLD + 4)
    assert stream.start() == (True, f"program 'circle' starts at tick {HOLD + 4}")
    ok, message = stream.start()
    assert not ok and "already started" in message
    assert stream.info() == {
        "path": "circle",
        "sample_period_s": TS,
        "started": True,
        "start_tick": HOLD + 4,
        "num_samples": HOLD + 4 + CIRCLE_TICKS,
        "motion_start_tick": HOLD + 4 + 50,
        "motion_end_tick": HOLD + 4 + 50 + round(MOTION_S / TS),
        "program_ticks": CIRCLE_TICKS,
        "lookahead_ticks": LOOKAHEAD,
        "hold_lookahead_ticks": HOLD,
    }
    assert stream.due(3) == range(HOLD + 4, HOLD + 4 + CIRCLE_TICKS)  # all of it: shorter than 10 000


def test_load_is_refused_while_a_program_runs():
    stream = ReferenceStream(circle(), 100, 20, autostart=True)
    stream.due(-1)
    refusal = stream.load_refusal()
    assert refusal is not None and "running (ticks up to" in refusal
    stream.due(CIRCLE_TICKS - 101)  # the clock 100 short of the end: its last tick goes out
    assert stream.next_tick == CIRCLE_TICKS and stream.load_refusal() is None
    assert (
        stream.load(circle(), autostart=True)
        == f"loaded 'circle': {CIRCLE_TICKS} ticks, started at tick {CIRCLE_TICKS}"
    )
    assert stream.running() and stream.info()["start_tick"] == CIRCLE_TICKS
    waiting = ReferenceStream(circle(), 100, 20, autostart=False)
    assert waiting.load_refusal() is None and not waiting.running()
    assert waiting.load(circle(), autostart=False).endswith("waiting for ~/start")


# ------------------------------------------------------------------------------------------------ abort
def _published(stream: ReferenceStream, clocks) -> dict[int, tuple[list[float], list[float]]]:
    """What the node publishes for each clock in ``clocks``, by tick (each tick once)."""
    out = {}
    for c in clocks:
        for k in stream.due(c):
            assert k not in out
            out[k] = stream.program.reference(k)
    return out


@pytest.mark.parametrize(
    ("abort_at", "first_held"),
    [
        (0, 201),  # the lookahead ahead of the abort's clock
        (300, 501),
        (900, 1101),
        (CIRCLE_TICKS - 70, CIRCLE_TICKS),  # the program's last tick was out: the ticks after it held
        (CIRCLE_TICKS - 2, CIRCLE_TICKS - 2 + 21),  # resting ticks were out 20 ahead already
    ],
)
def test_an_abort_holds_the_reference_of_its_tick_from_the_first_tick_not_yet_out(abort_at, first_held):
    """Lookahead 200, hold 20, clocks every 7 ticks, then the abort's own clock: the ticks due at that
    clock go out as the program has them; every later one holds the reference of the abort's tick at
    rest, for as long as the clock goes on; the stream's own bookkeeping and the engine's formula
    (held_from_tick) name the same first held tick."""
    program = circle()
    stream = ReferenceStream(program, 200, 20, autostart=True)
    sent = _published(stream, [-1, *range(0, abort_at, 7), abort_at])
    assert stream.next_tick == held_from_tick(abort_at, CIRCLE_TICKS, 200, 20) == first_held
    held_position = program.reference(abort_at)[0]
    assert "aborted at tick" in stream.abort(abort_at) and not stream.running()
    assert stream.load_refusal() is None  # a new program may be loaded
    later = _published(stream, range(abort_at + 1, CIRCLE_TICKS + 400))
    assert sorted(later) == list(range(first_held, CIRCLE_TICKS + 400 + 20))
    for k in later:
        assert later[k] == (held_position, [0.0, 0.0]), k
    unaborted = circle()
    unaborted.start_tick = 0
    for k in sent:  # what was out already is what the program has
        assert sent[k] == unaborted.reference(k), k
    assert stream.due(CIRCLE_TICKS + 399) == range(0)  # each tick once


def test_an_abort_of_no_running_program_changes_nothing():
    waiting = ReferenceStream(circle(), 200, 20, autostart=False)  # not started: the start point held
    assert waiting.abort(5).endswith("no program running, nothing to abort")
    assert waiting.program.held_from is None and waiting.start()[0]
    over = ReferenceStream(circle(), LOOKAHEAD, HOLD, autostart=True)
    over.due(CIRCLE_TICKS)  # the clock through the program's end
    assert "nothing to abort" in over.abort(CIRCLE_TICKS) and over.program.held_from is None
    over.due(CIRCLE_TICKS - 1)
    assert "aborted" in over.abort(CIRCLE_TICKS - 1)  # its last tick: not yet run through
    assert "nothing to abort" in over.abort(CIRCLE_TICKS - 1)  # once
