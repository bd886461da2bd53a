"""Fuzz (hypothesis) of G-code programs, read and planned as ``cnc sim`` does before its first tick.

Each program is written to a file and taken through :func:`cnc_bringup.plan.program_machine` (read for
the shipped machine, its spindle checked) and :func:`cnc_interpolator.build.build_interpolator` (the
feed profile planned and the ``program.max_duration_s`` pre-flight): it is planned, or refused with one
:class:`GCodeError` line naming the file, a line of it and (where there is one) the column. Any other
exception is a crash, and a case that takes more than a second of CPU is a failure (:data:`CASE_LIMIT_CPU_S`):
a program that would run for hours must be refused by the pre-flight, not sampled.

Cases: 1400 programs of the supported words with random numbers, 600 random texts, 200 random byte
strings, 200 very slow or very long programs (2400 in all; README, "Fuzzing").
"""

from __future__ import annotations

import atexit
import shutil
import tempfile
import time
from pathlib import Path

from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from cnc_bringup.plan import program_machine
from cnc_core.config import load_config
from cnc_interpolator.build import build_interpolator
from cnc_interpolator.gcode import GCodeError

CONFIG = load_config()
TRAVEL_MM = 250.0
#: The limit of one case's reading and planning, in CPU seconds of this process: hypothesis's own deadline
#: is wall time, which a loaded machine stretched 900-fold for a 1.6 ms case (1.47 s, seen with six test runs
#: on two cores).
CASE_LIMIT_CPU_S = 1.0
PLAN = settings(deadline=None, suppress_health_check=[HealthCheck.too_slow])
_DIR = Path(tempfile.mkdtemp(prefix="cnc-fuzz-gcode-"))
atexit.register(shutil.rmtree, _DIR, ignore_errors=True)


def _plan_or_refusal(program: bytes) -> GCodeError | None:
    """Plan ``program`` as `cnc sim` does; the GCodeError that refuses it, or None when it is planned."""
    path = _DIR / "fuzz.ngc"
    path.write_bytes(program)
    lines = max(program.count(b"\n") + 1, 1)
    started_s = time.process_time()
    try:
        config, parsed = program_machine(CONFIG, str(path))
        interp = build_interpolator(str(path), config, parsed)
    except GCodeError as err:
        assert time.process_time() - started_s < CASE_LIMIT_CPU_S, "refusing took over a second"
        text = str(err)
        assert "\n" not in text and text.startswith(f"{path}:{err.line}"), text
        assert 1 <= err.line <= lines, (text, lines)
        assert err.column is None or err.column >= 1, text
        assert len(text) < 1000, text
        return err
    assert time.process_time() - started_s < CASE_LIMIT_CPU_S, "planning took over a second"
    assert interp.duration_s <= CONFIG.raw["program"]["max_duration_s"]
    for move in parsed.moves:  # a planned program stays inside the travel
        assert all(abs(v) <= TRAVEL_MM for v in move.end_mm[:2]), move
    return None


# Numbers as a program may hold them: ordinary, huge, tiny, many digits, signs, and not numbers at all.
_NUMBERS = st.one_of(
    st.integers(-300, 300).map(str),
    st.floats(-400, 400, allow_nan=False).map(lambda v: f"{v:.4f}"),
    st.integers(1, 5000).map(lambda n: "9" * n),
    st.integers(1, 400).map(lambda n: "0." + "0" * n + "1"),
    st.integers(0, 3000).map(lambda n: "1." + "3" * n),
    st.sampled_from(
        ["", "-", "+", ".", "1e5", "nan", "inf", "-0", "+.5", "1..2", "--1", "١٢", "٣.5", "0x10"]
    ),
)
_LETTERS = st.sampled_from(list("GGGGMXXYYFFIJRSNPTQKZ") + ["A", "E", "g", "x", "O"])
_G_CODES = (
    0,
    1,
    2,
    3,
    4,
    17,
    18,
    19,
    20,
    21,
    40,
    41,
    43,
    49,
    54,
    59,
    61,
    61.1,
    64,
    80,
    81,
    90,
    91,
    90.1,
    91.1,
    93,
    94,
)
_M_CODES = (0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 30, 99)
_CODES = st.sampled_from([f"G{g}" for g in _G_CODES] + [f"M{m}" for m in _M_CODES])
_EXTRAS = st.sampled_from(
    ["(comment)", "(", ")", ";", "%", "#1", "[1]", "\t", "\x00", "\x7f", "\u00e9", "\u2028", "\r", "\f", " "]
)
_WORD = st.one_of(_CODES, st.tuples(_LETTERS, _NUMBERS).map("".join), _EXTRAS)
_LINE = st.lists(_WORD, max_size=8).map(" ".join)
_PROGRAMS = st.builds(
    lambda head, lines, long_line: "\n".join([head, *lines, long_line]),
    st.sampled_from(["", "G21 G90 F600", "G90 G1 F6000 S10000 M3", "G20 F10", "%"]),
    st.lists(_LINE, max_size=12),
    st.sampled_from([""] * 8 + ["G1 X1 Y1 " * 200, "X" + "1" * 20000, "(" + "a" * 20000 + ")", "G0 " * 3000]),
)


@settings(PLAN, max_examples=1400)
@given(_PROGRAMS)
@example("G1 F600 X" + "1" * 5000)  # issue #9: a 5000-digit coordinate
@example("G" + "9" * 308)  # found by this test on CI: finite, but infinite times 10 (an OverflowError)
@example("G1 F600 X100000")  # issue #9: far beyond the travel
@example("G1 F0.001 X10")  # issue #9: runs without bound at a feed of 0.001
@example("G1 F600 X" + "\u0661\u0662")  # Arabic-Indic digits: str.isdigit() but no number of G-code
def test_programs_of_supported_words_plan_or_are_refused_with_one_line(program):
    _plan_or_refusal(program.encode("utf-8"))


@settings(PLAN, max_examples=600)
@given(st.text(max_size=300))
def test_random_text_plans_or_is_refused_with_one_line(text):
    _plan_or_refusal(text.encode("utf-8"))


@settings(PLAN, max_examples=200)
@given(st.binary(max_size=300))
@example(b"G1 F600 X10\n\xff\xfe")  # issue #9: a file that is not UTF-8
def test_random_bytes_plan_or_are_refused_with_one_line(data):
    _plan_or_refusal(data)


@settings(PLAN, max_examples=200)
@given(
    st.floats(1e-6, 1.0),  # feed, mm/min: hours for a few millimetres
    st.lists(st.tuples(st.floats(-TRAVEL_MM, TRAVEL_MM), st.floats(-TRAVEL_MM, TRAVEL_MM)), min_size=1),
)
def test_slow_programs_are_refused_by_the_pre_flight_not_planned(feed_mm_min, points):
    program = f"G1 F{feed_mm_min:.9f}\n" + "\n".join(f"X{x:.3f} Y{y:.3f}" for x, y in points)
    err = _plan_or_refusal(program.encode("utf-8"))
    length_mm = sum(
        ((x1 - x0) ** 2 + (y1 - y0) ** 2) ** 0.5
        for (x0, y0), (x1, y1) in zip([(0.0, 0.0), *points[:-1]], points, strict=True)
    )
    if length_mm / (feed_mm_min / 60.0) > 2 * CONFIG.raw["program"]["max_duration_s"]:
        assert err is not None and "program.max_duration_s" in err.message, (program[:200], err)
