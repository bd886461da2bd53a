"""An RS-274 (G-code) reader for the programs CAM writes, on a machine of the configuration's axes.

:func:`parse_gcode` turns program text into a :class:`GCodeProgram`: every move in machine coordinates
(x, y, z, mm: :attr:`GCodeProgram.moves`), the :class:`~cnc_interpolator.toolpath.Toolpath` the
interpolator follows (in XY, or in x, y, z on a machine with z) with the programmed feed of every
segment (mm/s), where the feed must come to rest and for how long (:attr:`GCodeProgram.rests_s`), the
spindle the milling model turns at, the machine events (tool, coolant, pauses) and the warnings. The
semantics follow LinuxCNC's G-code reference; the README's "Supported G-code" table lists every code
with its effect and its test.

Words and blocks
----------------
* ``N`` line numbers, ``( )`` and ``;`` comments, blank lines, ``%`` tape markers (the second ``%`` ends
  the program), upper or lower case, spaces inside words (``G 1 X 10``).
* Within a block the order of execution is LinuxCNC's (feed, spindle speed, tool, tool change,
  spindle, coolant, dwell, plane, work offset, path control, distance modes, motion, stop), except that
  the units come first, so that a block's ``F`` is read in its ``G20``/``G21`` (as before: a feed is a
  rate in mm/s once set, and a later change of units does not rescale it).

Codes
-----
* ``G0`` rapid (at ``rapid_feed_mm_s``), ``G1`` line, ``G2``/``G3`` clockwise / counter-clockwise arc in
  the active plane, by centre offsets (``I J`` in G17, ``I K`` in G18, ``J K`` in G19) or radius ``R``
  (``R > 0`` the arc of at most 180°, ``R < 0`` the longer one); a centre arc that ends where it starts
  is a full circle; a move of the axis normal to the plane during an arc makes a helix.
* ``G17``/``G18``/``G19`` select the plane (XY, ZX, YZ); an arc outside XY needs axis z.
* ``G20``/``G21`` inch / mm (inch values × 25.4), ``G90``/``G91`` absolute / incremental axis words,
  ``G90.1``/``G91.1`` absolute / incremental arc centres (``G91.1`` at the start).
* ``G4 P<s>`` dwell: the feed comes to rest and the tool holds its position P seconds.
* ``G40`` (cutter compensation off) and ``G49`` (tool length offset cancelled) are the only states this
  machine has; ``G41``/``G42`` (and ``.1``) and ``G43`` are refused: CAM must write the tool-centre path.
* ``G54``-``G59`` select a work offset of the configuration (``program.work_offsets_mm``); ``G54`` is
  active at the start. Machine position = program position + offset.
* Path control, as LinuxCNC: ``G61`` exact path (the feed comes to rest at every join that is not
  tangent, within :data:`TANGENT_JOIN_DEG`), ``G61.1`` exact stop (at the end of every move). ``G64``
  (the start mode) follows joins turning by up to ``corner_stop_angle_deg`` without stopping and comes
  to rest at sharper ones; ``G64 P Q`` is accepted with one warning naming the line: the path is never
  rounded within a tolerance, so it stays exact (README, "Supported G-code").
* ``G80`` (no canned cycle) and ``G94`` (feed per minute) are the only modes of their groups.
* ``F`` feed in program units per minute, converted to mm/s (``F600`` = 10 mm/s); must be > 0 and set
  before the first cutting move; above ``max_feed_mm_s`` it is clamped with a warning naming the line.
* ``S`` spindle speed (rpm, ≥ 0), ``M3``/``M4``/``M5`` spindle clockwise / counter-clockwise / stop:
  the speed and direction in effect at the first cutting move with the spindle on are the program's
  spindle (:attr:`GCodeProgram.spindle`), which the milling model turns at; a later change is a warning
  (the model turns at one speed per run).
* ``T`` selects a tool, ``M6`` changes to it (the feed comes to rest); ``M7``/``M8``/``M9`` coolant mist /
  flood / off; ``M0``/``M1`` pause (the feed comes to rest, and the emulator resumes at once);
  ``M2``/``M30`` end the program (what follows is not read).

Refused, each with one line naming the line and column (:class:`GCodeError`): LinuxCNC's own language
(``O`` words, ``#`` parameters, ``[ ]`` expressions), axes the machine lacks (``Z`` without axis z, ``A``
``B`` ``C`` ``U`` ``V`` ``W``), moves that leave the travel limits, unknown words and codes, and the
malformed: numbers, duplicate words, two codes of one modal group, arcs whose end is not on their circle
(within ``arc_tolerance_mm``, an absolute difference of the two radii, like common controls; within it
the centre is moved onto the bisector of the chord so that the arc passes through both points).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from os import PathLike
from typing import Any

from cnc_interpolator.toolpath import Arc, Helix, Line, Line3, Segment, Toolpath, turn_angle_deg

__all__ = [
    "DEFAULT_ARC_TOLERANCE_MM",
    "DEFAULT_RAPID_FEED_MM_S",
    "GCodeError",
    "GCodeProgram",
    "Move",
    "Spindle",
    "load_gcode",
    "machine_options",
    "parse_gcode",
]

#: Default tolerance (mm) on the difference between an arc's start and end radius.
DEFAULT_ARC_TOLERANCE_MM = 0.002
#: Default feed (mm/s) for ``G0`` rapid moves: the paper's feed of 170 mm/s.
DEFAULT_RAPID_FEED_MM_S = 170.0

MM_PER_INCH = 25.4
#: In G61 (exact path) a join turning by more than this (degrees) is not tangent: the feed comes to rest.
TANGENT_JOIN_DEG = 0.01
#: Moves shorter than this (mm) are zero-length and skipped; chords shorter than this close a full circle.
_ZERO_LENGTH_MM = 1e-9

_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)")
_AXES = ("x", "y", "z")

# G codes (value x 10, so G91.1 is 911) -> modal group.
_G_GROUPS = {
    0: "motion",
    10: "motion",
    20: "motion",
    30: "motion",
    40: "non-modal",
    170: "plane",
    180: "plane",
    190: "plane",
    200: "units",
    210: "units",
    900: "distance",
    910: "distance",
    901: "arc distance",
    911: "arc distance",
    940: "feed mode",
    400: "cutter compensation",
    490: "tool length offset",
    **{code: "coordinate system" for code in (540, 550, 560, 570, 580, 590)},
    610: "path control",
    611: "path control",
    640: "path control",
    800: "canned cycle",
}
_M_GROUPS = {
    0: "stopping",
    1: "stopping",
    2: "stopping",
    30: "stopping",
    3: "spindle",
    4: "spindle",
    5: "spindle",
    6: "tool change",
    7: "coolant",
    8: "coolant",
    9: "coolant",
}
#: G codes refused with a reason rather than as unknown.
_G_REFUSED = {
    410: "cutter radius compensation G41 is not supported: give the tool-centre path (CAM with G40)",
    420: "cutter radius compensation G42 is not supported: give the tool-centre path (CAM with G40)",
    411: "dynamic cutter compensation G41.1 is not supported: give the tool-centre path (CAM with G40)",
    421: "dynamic cutter compensation G42.1 is not supported: give the tool-centre path (CAM with G40)",
    430: "tool length offset G43 is not supported (this machine has no tool table; G49 is its state)",
    **{
        code: f"canned cycle G{code // 10} is not supported (CAM can write it as G0/G1 moves)"
        for code in (730, 810, 820, 830, 840, 850, 860, 870, 880, 890)
    },
}
_PLANES = {
    170: ("G17", (0, 1), ("I", "J")),
    180: ("G18", (2, 0), ("K", "I")),
    190: ("G19", (1, 2), ("J", "K")),
}
_PLANE_NAMES = {170: "XY", 180: "ZX", 190: "YZ"}
_AXIS_LETTERS = set("XYZ")
_ARC_LETTERS = ("I", "J", "K", "R")
_KNOWN_LETTERS = set("GMNFSTPQXYZIJKR")
_OTHER_AXES = set("ABCUVW")
_COORDINATE_SYSTEMS = {540: "g54", 550: "g55", 560: "g56", 570: "g57", 580: "g58", 590: "g59"}
_EVENT_NAMES = {
    0: "M0 pause",
    1: "M1 optional pause",
    6: "M6 tool change",
    7: "M7 mist coolant on",
    8: "M8 flood coolant on",
    9: "M9 coolant off",
    3: "M3 spindle clockwise",
    4: "M4 spindle counter-clockwise",
    5: "M5 spindle stop",
}


class GCodeError(ValueError):
    """A G-code program that cannot be read or run on the machine.

    Parameters
    ----------
    message
        What is wrong.
    line
        1-based line number in the source.
    column
        1-based column of the offending word or character, or ``None`` when the error concerns a
        whole block or the whole program.
    source_name
        Name of the program for the message (a file name, or ``"<string>"``).

    Notes
    -----
    ``str(error)`` reads ``"<source_name>:<line>:<column>: <message>"`` (without ``:<column>`` when
    it is ``None``), the usual compiler format.
    """

    def __init__(self, message: str, line: int, column: int | None = None, source_name: str = "<string>"):
        self.message = message
        self.line = line
        self.column = column
        self.source_name = source_name
        super().__init__(str(self))

    def __str__(self) -> str:
        where = f"{self.source_name}:{self.line}"
        if self.column is not None:
            where += f":{self.column}"
        return f"{where}: {self.message}"


@dataclass(frozen=True)
class Move:
    """One move of the program in machine coordinates (mm), with the third axis.

    Attributes
    ----------
    motion
        0 rapid, 1 line, 2 clockwise arc, 3 counter-clockwise arc.
    start_mm, end_mm
        (x, y, z) at the start and end of the move (mm).
    center_mm
        (x, y, z) of the arc's centre in its plane (the start's coordinate along the normal); None
        for a line.
    plane
        ``"XY"`` (G17), ``"ZX"`` (G18) or ``"YZ"`` (G19).
    line
        Source line.
    """

    motion: int
    start_mm: tuple[float, float, float]
    end_mm: tuple[float, float, float]
    center_mm: tuple[float, float, float] | None
    plane: str
    line: int


@dataclass(frozen=True)
class Spindle:
    """The spindle of a program's cuts: speed (rpm), direction, and the line of the first cut."""

    speed_rpm: float
    clockwise: bool
    line: int


@dataclass(frozen=True)
class GCodeProgram:
    """A parsed program.

    Attributes
    ----------
    toolpath
        The path (mm), named after the source. On a machine without z: in XY, one segment per move with
        an XY length. On a machine with z: in (x, y, z), one segment per move (``Line3`` and ``Helix``).
    feeds_mm_s
        Programmed feed (mm/s) of each segment, in order; ``rapid_feed_mm_s`` for ``G0`` moves.
    rapid
        ``True`` for each segment that came from a ``G0`` move.
    segment_lines
        Source line number of each segment.
    source_name
        The name given to :func:`parse_gcode`.
    moves
        Every move (3-D, machine coordinates), including those without an XY length.
    rests_s
        ``{i: seconds}``: after the first ``i`` segments the feed comes to rest and the tool holds its
        position this long (``G4`` dwells; 0 for the stops of ``G61``/``G61.1``, ``M0``/``M1``, ``M6``).
    spindle
        The spindle of the first cut with the spindle on, or None when no cut has it on.
    events
        ``(line, segments before, what)`` of each tool, spindle, coolant and pause code, in order.
    warnings
        One line each (``source:line:column: message``): clamped feeds, ``G64 P Q``, spindle changes.
    segment_columns
        Column of the word each segment's errors point at (its motion or first axis word).
    """

    toolpath: Toolpath | None
    feeds_mm_s: tuple[float, ...]
    rapid: tuple[bool, ...]
    segment_lines: tuple[int, ...]
    source_name: str = "<string>"
    moves: tuple[Move, ...] = ()
    rests_s: Mapping[int, float] | None = None
    spindle: Spindle | None = None
    events: tuple[tuple[int, int, str], ...] = ()
    warnings: tuple[str, ...] = ()
    segment_columns: tuple[int, ...] = ()


@dataclass(frozen=True)
class _Word:
    letter: str
    value: float
    text: str
    column: int

    @property
    def shown(self) -> str:
        """The number as a message quotes it (:func:`_clipped`)."""
        return _clipped(self.text)


def _clipped(text: str) -> str:
    """``text`` for a message: a number or word of 300 digits is shown by its first ones and its length."""
    return text if len(text) <= 24 else f"{text[:12]}...({len(text)} characters)"


def _spindle_text(speed_rpm: float, clockwise: bool | None) -> str:
    """``S10000 M3``, ``S8000 M4`` or ``stopped (M5)``."""
    return "stopped (M5)" if clockwise is None else f"S{speed_rpm:g} {'M3' if clockwise else 'M4'}"


def _shown(value: float) -> str:
    """A coordinate for a message: six significant digits, so that 300 digits stay one short line."""
    return f"{value:.6g}" if math.isfinite(value) else "out of range"


_LINUXCNC_CONSTRUCTS = {
    "#": "parameter '#' (LinuxCNC's numbered and named parameters) is not supported",
    "[": "expression '[ ]' (LinuxCNC's expressions) is not supported",
}


class _Lexer:
    """Words of one line; LinuxCNC's language and malformed words raise :class:`GCodeError`."""

    def __init__(self, source: str) -> None:
        self.source = source

    def error(self, message: str, line: int, column: int | None) -> GCodeError:
        return GCodeError(message, line, column, self.source)

    def tokenize(self, text: str, line: int) -> list[_Word]:
        words: list[_Word] = []
        i, n = 0, len(text)
        while i < n:
            c = text[i]
            if c in " \t\r\f\v":
                i += 1
            elif c == "(":
                close = text.find(")", i + 1)
                if close < 0:
                    raise self.error("unterminated comment: '(' without ')'", line, i + 1)
                i = close + 1
            elif c == ";":
                break
            elif c in _LINUXCNC_CONSTRUCTS:
                raise self.error(_LINUXCNC_CONSTRUCTS[c], line, i + 1)
            elif c in "oO":
                word = re.match(r"[oO]\s*(<[^>]*>|\d*)", text[i:]).group(0)
                what = "LinuxCNC's subroutines, loops and conditions"
                raise self.error(f"O-word '{_clipped(word.strip())}' ({what}) is not supported", line, i + 1)
            elif c.isascii() and c.isalpha():
                i = self._word(text, i, line, words)
            else:
                raise self.error(f"unexpected character {c!r}", line, i + 1)
        return words

    def _word(self, text: str, i: int, line: int, words: list[_Word]) -> int:
        """Read the word at ``text[i]`` (a letter) into ``words``; the index after it."""
        n = len(text)
        letter, column = text[i].upper(), i + 1
        i += 1
        while i < n and text[i] in " \t":
            i += 1
        if i < n and text[i] in _LINUXCNC_CONSTRUCTS:
            raise self.error(f"'{letter}' word: {_LINUXCNC_CONSTRUCTS[text[i]]}", line, i + 1)
        j = i
        while j < n and (text[j].isdigit() or text[j] in ".+-"):
            j += 1
        number = text[i:j]
        if not number and re.match(r"[A-Za-z]+\s*\[", text[i:]):
            function = re.match(r"[A-Za-z]+", text[i:]).group(0)
            raise self.error(
                f"'{letter}' word: function '{function}[ ]' (LinuxCNC's expressions) is not supported",
                line,
                i + 1,
            )
        if not number:
            raise self.error(f"malformed number: word '{letter}' has no value", line, column)
        if not _NUMBER.fullmatch(number):
            raise self.error(f"malformed number '{_clipped(number)}' in word '{letter}'", line, i + 1)
        value = float(number)
        if not math.isfinite(value):  # float() turns 400 digits into inf without a word
            raise self.error(f"number '{_clipped(number)}' in word '{letter}' is out of range", line, i + 1)
        words.append(_Word(letter, value, number, column))
        return j


class _Parser:
    def __init__(self, source_name: str, options: dict[str, Any]) -> None:
        self.source = source_name
        self.tol = options["arc_tolerance_mm"]
        self.rapid_feed = options["rapid_feed_mm_s"]
        self.max_feed = options["max_feed_mm_s"]
        self.axes = tuple(options["axes"])
        self.travel = options["travel_mm"]
        self.offsets = options["work_offsets_mm"]
        start = tuple(float(v) for v in options["start_mm"])
        self.pos = (*start, 0.0, 0.0)[:3]  # machine coordinates (mm); z 0 when not given
        self.motion: int | None = None  # 0, 1, 2, 3
        self.plane = 170
        self.inch = False
        self.incremental = False
        self.arc_incremental = True
        self.path_mode = 640  # G64; G61 exact path, G61.1 exact stop
        self.exact_path: list[bool] = []  # per segment: programmed in G61
        self.offset = self._offset("g54")
        self.feed_mm_s: float | None = None
        self.spindle_rpm = 0.0
        self.spindle_dir: bool | None = None  # True clockwise (M3), False (M4), None stopped
        self.spindle: Spindle | None = None
        self.spindle_warned: tuple[float, bool] | None = None
        self.segments: list[Segment] = []
        self.feeds: list[float] = []
        self.rapid: list[bool] = []
        self.lines: list[int] = []
        self.columns: list[int] = []
        self.moves: list[Move] = []
        self.rests: dict[int, float] = {}
        self.events: list[tuple[int, int, str]] = []
        self.warnings: list[str] = []
        self.ended = False

    def error(self, message: str, line: int, column: int | None = None) -> GCodeError:
        return GCodeError(message, line, column, self.source)

    def warn(self, message: str, line: int, column: int | None) -> None:
        self.warnings.append(str(GCodeError(message, line, column, self.source)))

    def _offset(self, system: str) -> tuple[float, float, float]:
        values = [0.0, 0.0, 0.0]
        for axis, v in zip(self.axes, self.offsets.get(system, ()), strict=False):
            if axis in _AXES:
                values[_AXES.index(axis)] = float(v)
        return tuple(values)

    def _rest(self, seconds: float = 0.0) -> None:
        """The feed comes to rest after the segments so far, and the tool holds ``seconds`` there."""
        n = len(self.segments)
        self.rests[n] = self.rests.get(n, 0.0) + seconds

    # -- one block --------------------------------------------------------------------------------
    def block(self, words: list[_Word], line: int) -> None:
        g_codes, m_codes, values = self._sort_words(words, line)
        self._check_line_number(values, line)
        self._check_p_q(g_codes, values, line)
        self._set_units(g_codes)
        scale = MM_PER_INCH if self.inch else 1.0
        self._set_feed(values, scale, line)
        self._machine_codes(m_codes, values, line)
        if "non-modal" in g_codes:  # G4
            self._dwell(values["P"], line)
        self._set_modes(g_codes, values, line)
        motion_word = None
        if "motion" in g_codes:
            self.motion, motion_word = g_codes["motion"][0] // 10, g_codes["motion"][1]
        self._move(values, motion_word, scale, line)
        if "stopping" in m_codes:
            code, _ = m_codes["stopping"]
            if code in (0, 1):
                self._rest()
                self.events.append((line, len(self.segments), _EVENT_NAMES[code]))
            else:
                self.ended = True

    def _sort_words(
        self, words: list[_Word], line: int
    ) -> tuple[dict[str, tuple[int, _Word]], dict[str, tuple[int, _Word]], dict[str, _Word]]:
        """Split a block into its G and M codes (by modal group) and its value words (by letter).

        One pass in source order: the leftmost refused word is reported, before any word's value is
        checked (``N``, ``F``, the plane).
        """
        g_codes: dict[str, tuple[int, _Word]] = {}
        m_codes: dict[str, tuple[int, _Word]] = {}
        values: dict[str, _Word] = {}
        for w in words:
            if w.letter in ("G", "M"):
                self._add_modal_code(w, g_codes if w.letter == "G" else m_codes, line)
            elif (refusal := self._unsupported_word(w, line)) is not None:
                raise refusal
            elif w.letter in values:
                raise self.error(f"duplicate word '{w.letter}' in block", line, w.column)
            else:
                values[w.letter] = w
        return g_codes, m_codes, values

    def _add_modal_code(self, w: _Word, seen: dict[str, tuple[int, _Word]], line: int) -> None:
        """Record a G or M word in ``seen`` under its modal group; unknown codes are errors."""
        scaled = w.value * 10
        if not math.isfinite(scaled):  # a finite number of 308 digits is infinite tenfold
            raise self.error(f"unknown {w.letter} code '{w.letter}{w.shown}'", line, w.column)
        code10 = round(scaled)
        table = _G_GROUPS if w.letter == "G" else _M_GROUPS
        key = code10 if w.letter == "G" else code10 // 10
        valid = abs(scaled - code10) < 1e-6 and (w.letter == "G" or code10 % 10 == 0)
        if valid and w.letter == "G" and code10 in _G_REFUSED:
            raise self.error(_G_REFUSED[code10], line, w.column)
        if not valid or key not in table:
            raise self.error(f"unknown {w.letter} code '{w.letter}{w.shown}'", line, w.column)
        group = table[key]
        if group in seen:
            first = seen[group][1]
            raise self.error(
                f"duplicate word: '{w.letter}{w.shown}' and '{first.letter}{first.shown}' are both in "
                f"the {group} group",
                line,
                w.column,
            )
        seen[group] = (key, w)

    def _unsupported_word(self, w: _Word, line: int) -> GCodeError | None:
        """The error for a word this reader refuses, or ``None`` for a known value word."""
        if (w.letter == "Z" and "z" not in self.axes) or w.letter in _OTHER_AXES:
            return self.error(
                f"axis {w.letter.lower()} is not on this machine (its axes: {', '.join(self.axes)})",
                line,
                w.column,
            )
        if w.letter not in _KNOWN_LETTERS:
            return self.error(f"unknown word '{w.letter}{w.shown}'", line, w.column)
        return None

    def _check_line_number(self, values: dict[str, _Word], line: int) -> None:
        if "N" in values:
            w = values["N"]
            if w.value < 0 or w.value != int(w.value) or "." in w.text:
                raise self.error(f"malformed line number 'N{w.shown}'", line, w.column)

    def _check_p_q(self, g_codes: dict[str, tuple[int, _Word]], values: dict[str, _Word], line: int) -> None:
        """``P`` belongs to ``G4`` or ``G64``, ``Q`` to ``G64``; ``G4`` needs ``P >= 0``."""
        dwell = "non-modal" in g_codes
        blend = g_codes.get("path control", (None,))[0] == 640
        if "P" in values and not (dwell or blend):
            raise self.error(
                "'P' word without G4 (dwell) or G64 (path tolerance); multi-turn arcs (G2/G3 P) are not "
                "supported",
                line,
                values["P"].column,
            )
        if "Q" in values and not blend:
            raise self.error("'Q' word without G64 (path tolerance)", line, values["Q"].column)
        if dwell:
            w = g_codes["non-modal"][1]
            if "P" not in values:
                raise self.error("G4 dwell needs a P word (seconds)", line, w.column)
            if values["P"].value < 0.0:
                raise self.error(f"dwell P{values['P'].shown} is negative", line, values["P"].column)

    def _set_units(self, g_codes: dict[str, tuple[int, _Word]]) -> None:
        if "units" in g_codes:
            self.inch = g_codes["units"][0] == 200

    def _set_feed(self, values: dict[str, _Word], scale: float, line: int) -> None:
        if "F" in values:
            w = values["F"]
            if w.value <= 0.0:
                raise self.error(f"feed must be > 0, got F{w.shown}", line, w.column)
            self.feed_mm_s = w.value * scale / 60.0
            if self.max_feed is not None and self.feed_mm_s > self.max_feed:
                self.warn(
                    f"F{w.shown} ({_shown(self.feed_mm_s)} mm/s) is above the machine's feed limit "
                    f"trajectory.feed_mm_s = {self.max_feed:g} mm/s: clamped to it",
                    line,
                    w.column,
                )

    def _machine_codes(self, m_codes: dict[str, tuple[int, _Word]], values: dict[str, _Word], line: int):
        """``S``, ``T``, ``M6``, ``M3``-``M5`` and ``M7``-``M9``: the spindle, the tool and the coolant."""
        if "S" in values:
            w = values["S"]
            if w.value < 0.0:
                raise self.error(f"spindle speed S{w.shown} is negative", line, w.column)
            self.spindle_rpm = w.value
        if "T" in values:
            w = values["T"]
            if w.value < 0 or w.value != int(w.value):
                raise self.error(f"malformed tool number 'T{w.shown}'", line, w.column)
            self.events.append((line, len(self.segments), f"T{int(w.value)} tool selected"))
        if "tool change" in m_codes:
            self._rest()
        for group in ("tool change", "spindle", "coolant"):
            if group in m_codes:
                code = m_codes[group][0]
                self.events.append((line, len(self.segments), _EVENT_NAMES[code]))
                if group == "spindle":
                    self.spindle_dir = {3: True, 4: False, 5: None}[code]

    def _dwell(self, w: _Word, line: int) -> None:
        self._rest(w.value)
        self.events.append((line, len(self.segments), f"G4 dwell {w.value:g} s"))

    def _set_modes(self, g_codes: dict[str, tuple[int, _Word]], values: dict[str, _Word], line: int) -> None:
        """Apply the block's plane, coordinate system, path control and distance codes."""
        if "plane" in g_codes:
            self.plane = g_codes["plane"][0]
        if "coordinate system" in g_codes:
            self.offset = self._offset(_COORDINATE_SYSTEMS[g_codes["coordinate system"][0]])
        if "path control" in g_codes:
            code, w = g_codes["path control"]
            self.path_mode = code
            if code == 640 and ("P" in values or "Q" in values):
                self.warn(
                    "G64 with a path tolerance: the path is not rounded within it; tangent joins are "
                    "followed without stopping and sharper joins come to rest (exact path)",
                    line,
                    w.column,
                )
        if "distance" in g_codes:
            self.incremental = g_codes["distance"][0] == 910
        if "arc distance" in g_codes:
            self.arc_incremental = g_codes["arc distance"][0] == 911

    # -- motion -----------------------------------------------------------------------------------
    def _move(self, values: dict[str, _Word], motion_word: _Word | None, scale: float, line: int) -> None:
        """Add the block's move, if it has axis or arc words, in the current motion mode."""
        axis_words = [values[k] for k in ("X", "Y", "Z") if k in values]
        arc_words = [values[k] for k in _ARC_LETTERS if k in values]
        if not (axis_words or arc_words):
            return
        col = self._check_move(axis_words + arc_words, arc_words, motion_word, line)
        end = tuple(self._target(values, letter, i, scale) for i, letter in enumerate(("X", "Y", "Z")))
        self._check_travel(end, values, line, col)
        if self.motion in (0, 1):
            self._add_line(end, line, col)
        else:
            self._arc(values, end, scale, line, col)
        self.pos = end

    def _check_move(
        self, move_words: list[_Word], arc_words: list[_Word], motion_word: _Word | None, line: int
    ) -> int:
        """Refuse a move the modal state cannot make; return the column block-level move errors point at.

        That column is the block's motion word, or its first axis or arc word when the motion mode comes
        from an earlier block.
        """
        first = move_words[0]
        if self.motion is None:
            raise self.error(
                f"'{first.letter}' word without a motion mode (G0, G1, G2 or G3)", line, first.column
            )
        col = motion_word.column if motion_word is not None else first.column
        if self.motion in (0, 1) and arc_words:
            w = arc_words[0]
            raise self.error(
                f"'{w.letter}' word needs G2 or G3 (motion mode is G{self.motion})", line, w.column
            )
        if self.motion != 0 and self.feed_mm_s is None:
            raise self.error(
                f"no feed programmed: G{self.motion} needs an F word before or on the first cut move",
                line,
                col,
            )
        return col

    def _target(self, values: dict[str, _Word], letter: str, index: int, scale: float) -> float:
        """End coordinate (mm, machine) of the move on one axis; an axis without a word stays put."""
        current = self.pos[index]
        if letter not in values:
            return current
        value = values[letter].value * scale
        return current + value if self.incremental else value + self.offset[index]

    def _check_travel(self, end: tuple[float, ...], values: dict[str, _Word], line: int, col: int) -> None:
        """Refuse an end point outside the software travel limits, at the word that puts it there."""
        for axis, (low, high) in self.travel.items():
            i = _AXES.index(axis)
            if not (math.isfinite(end[i]) and low <= end[i] <= high):
                word = values.get(axis.upper())
                raise self.error(
                    f"the move leaves the travel of axis {axis}: machine position {_shown(end[i])} mm, "
                    f"limits [{low:g}, {high:g}] mm (program.travel_min_mm, program.travel_max_mm)",
                    line,
                    word.column if word is not None else col,
                )

    def _cutting(self, line: int) -> None:
        """A cutting move: the first one with the spindle on sets the program's spindle; a later cut
        with another speed or direction, or with the spindle stopped, is a warning (once per change)."""
        if self.motion == 0:
            return
        state = (self.spindle_rpm, self.spindle_dir)
        if self.spindle is None:
            if self.spindle_dir is not None and self.spindle_rpm > 0.0:
                self.spindle = Spindle(self.spindle_rpm, self.spindle_dir, line)
            return
        first = self.spindle
        if state not in ((first.speed_rpm, first.clockwise), self.spindle_warned):
            was = _spindle_text(first.speed_rpm, first.clockwise)
            self.warn(
                f"spindle {_spindle_text(*state)} differs from {was} of the first cut (line {first.line}): "
                "the milling model turns at that one speed for the whole run",
                line,
                None,
            )
            self.spindle_warned = state  # once per change, not on every cut after it

    def _add_line(self, end: tuple[float, float, float], line: int, col: int) -> None:
        start = self.pos
        if math.dist(start, end) <= _ZERO_LENGTH_MM:
            return
        self._cutting(line)
        self.moves.append(Move(self.motion, start, end, None, "XY", line))
        if "z" in self.axes:  # the path of a machine with z is in (x, y, z): a plunge is a segment too
            self._add(Line3(start, end), line, col)
        elif math.hypot(end[0] - start[0], end[1] - start[1]) > _ZERO_LENGTH_MM:
            self._add(Line(start[:2], end[:2]), line, col)

    def _add(self, seg: Segment, line: int, col: int) -> None:
        rapid = self.motion == 0
        self.segments.append(seg)
        self.feeds.append(self.rapid_feed if rapid else float(self.feed_mm_s))
        self.rapid.append(rapid)
        self.lines.append(line)
        self.columns.append(col)
        self.exact_path.append(self.path_mode == 610)
        if self.path_mode == 611:
            self._rest()

    def _arc(
        self, values: dict[str, _Word], end: tuple[float, float, float], scale: float, line: int, col: int
    ):
        name, (a, b), (ia, ib) = _PLANES[self.plane]
        if self.plane != 170 and "z" not in self.axes:
            raise self.error(
                f"an arc in {name} ({_PLANE_NAMES[self.plane]} plane) needs axis z, which is not on this "
                f"machine (its axes: {', '.join(self.axes)})",
                line,
                col,
            )
        for letter in ("I", "J", "K"):
            if letter in values and letter not in (ia, ib):
                raise self.error(
                    f"'{letter}' word is not an arc centre offset in {name} (those are {ia}, {ib})",
                    line,
                    values[letter].column,
                )
        start = self.pos
        s2, e2 = (start[a], start[b]), (end[a], end[b])
        center2, full = self._arc_center(values, s2, e2, (ia, ib), (a, b), scale, line, col)
        if full:
            e2 = s2
        self._check_arc_travel(s2, e2, center2, (a, b), line, col)
        center = list(start)
        center[a], center[b] = center2
        self._cutting(line)
        self.moves.append(Move(self.motion, start, end, tuple(center), _PLANE_NAMES[self.plane], line))
        if "z" in self.axes:  # a helix in G17 with a Z word; an arc (or helix) in G18/G19
            end3 = list(end)
            end3[a], end3[b] = e2
            plane = (a, b, 3 - a - b)
            self._add(Helix(start, tuple(end3), tuple(center), self.motion == 3, plane), line, col)
        elif self.plane == 170:
            xy_end = e2 if full else end[:2]
            self._add(Arc(start[:2], xy_end, center2, ccw=self.motion == 3), line, col)

    def _arc_center(self, values, s2, e2, letters, plane_axes, scale, line, col):
        """The arc's centre in its plane and whether it is a full circle (see the module docstring)."""
        ia, ib = letters
        (sx, sy), (ex, ey) = s2, e2
        ccw = self.motion == 3
        has_ij = ia in values or ib in values
        chord = math.hypot(ex - sx, ey - sy)
        if has_ij and "R" in values:
            raise self.error(
                f"arc has both {ia}/{ib} and R words; give one of them", line, values["R"].column
            )
        if not has_ij and "R" not in values:
            raise self.error(f"arc G{self.motion} needs {ia}/{ib} (centre) or R (radius)", line, col)
        if has_ij:
            return self._centre_arc(values, s2, e2, letters, plane_axes, scale, line, col)
        w = values["R"]
        r = w.value * scale
        if chord <= _ZERO_LENGTH_MM:
            raise self.error(
                f"R arc with end point equal to start point (a full circle needs {ia}/{ib})", line, w.column
            )
        if abs(r) <= _ZERO_LENGTH_MM:
            raise self.error("arc radius R must not be zero", line, w.column)
        half = chord / 2.0
        if half > abs(r) + self.tol:
            raise self.error(
                f"arc radius R{w.shown} is too small for the chord of {chord:.3f} mm", line, w.column
            )
        h = math.sqrt(max(r * r - half * half, 0.0))
        # Unit normal to the left of the chord direction.
        nx, ny = -(ey - sy) / chord, (ex - sx) / chord
        # Short arc (R > 0): centre on the left for CCW, on the right for CW; R < 0 flips it.
        side = (1.0 if ccw else -1.0) * (1.0 if r > 0 else -1.0)
        mx, my = (sx + ex) / 2.0, (sy + ey) / 2.0
        return (mx + side * h * nx, my + side * h * ny), False

    def _centre_arc(self, values, s2, e2, letters, plane_axes, scale, line, col):
        ia, ib = letters
        (sx, sy), (ex, ey) = s2, e2
        a, b = plane_axes
        if not self.arc_incremental and not (ia in values and ib in values):
            raise self.error(f"an arc in G90.1 (absolute centres) needs both {ia} and {ib}", line, col)
        oa = values[ia].value * scale if ia in values else 0.0
        ob = values[ib].value * scale if ib in values else 0.0
        if self.arc_incremental:
            cx, cy = sx + oa, sy + ob
        else:  # G90.1: the centre in program coordinates
            cx, cy = oa + self.offset[a], ob + self.offset[b]
        if not (math.isfinite(cx) and math.isfinite(cy)):
            raise self.error("arc centre is out of range", line, col)
        r0 = math.hypot(sx - cx, sy - cy)
        if r0 <= _ZERO_LENGTH_MM:
            raise self.error(f"arc has zero radius ({ia}/{ib} centre at the start point)", line, col)
        r1 = math.hypot(ex - cx, ey - cy)
        if abs(r1 - r0) > self.tol:
            raise self.error(
                f"arc end is not on its circle (radius {r0:.3f} at start, {r1:.3f} at end, "
                f"tolerance {self.tol:g} mm)",
                line,
                col,
            )
        chord = math.hypot(ex - sx, ey - sy)
        if chord <= _ZERO_LENGTH_MM:
            return (cx, cy), True
        # Move the centre onto the perpendicular bisector of the chord (both radii equal).
        mx, my = (sx + ex) / 2.0, (sy + ey) / 2.0
        nx, ny = -(ey - sy) / chord, (ex - sx) / chord
        d = (cx - mx) * nx + (cy - my) * ny
        return (mx + d * nx, my + d * ny), False

    def _check_arc_travel(self, s2, e2, center2, plane_axes, line: int, col: int) -> None:
        """Refuse an arc whose extent (its ends and the quadrant points it passes) leaves the travel."""
        (sx, sy), (cx, cy) = s2, center2
        r = math.hypot(sx - cx, sy - cy)
        a0 = math.atan2(sy - cy, sx - cx)
        a1 = math.atan2(e2[1] - cy, e2[0] - cx)
        ccw = self.motion == 3
        sweep = (a1 - a0) % (2 * math.pi) if ccw else (a0 - a1) % (2 * math.pi)
        sweep = sweep if sweep > 1e-12 else 2 * math.pi
        points = [s2, e2]
        for q in range(4):
            angle = q * math.pi / 2
            passed = (angle - a0) % (2 * math.pi) if ccw else (a0 - angle) % (2 * math.pi)
            if passed <= sweep:
                points.append((cx + r * math.cos(angle), cy + r * math.sin(angle)))
        for k, axis_index in enumerate(plane_axes):
            axis = _AXES[axis_index]
            if axis not in self.travel:
                continue
            low, high = self.travel[axis]
            for p in points:
                if not (math.isfinite(p[k]) and low <= p[k] <= high):
                    raise self.error(
                        f"the arc leaves the travel of axis {axis}: it reaches machine position "
                        f"{_shown(p[k])} mm, limits [{low:g}, {high:g}] mm (program.travel_min_mm, "
                        "program.travel_max_mm)",
                        line,
                        col,
                    )

    def _exact_path_rests(self) -> None:
        """G61: the feed comes to rest at the end of each move programmed in it whose join to the next
        is not tangent (LinuxCNC's exact path: tangent joins are followed at speed)."""
        for i, exact in enumerate(self.exact_path[:-1]):
            if exact:
                t0 = self.segments[i].tangent_at(self.segments[i].length)
                t1 = self.segments[i + 1].tangent_at(0.0)
                if turn_angle_deg(t0, t1) > TANGENT_JOIN_DEG:
                    self.rests.setdefault(i + 1, 0.0)

    # -- program ----------------------------------------------------------------------------------
    def run(self, text: str) -> GCodeProgram:
        lexer = _Lexer(self.source)
        tape_markers = 0
        last_line = 0
        # Lines end at "\n" only (a "\r" before it is blank space): str.splitlines() also ends them at
        # "\f", "\x1c" or "\u2028", and an error would then name a line no editor shows.
        for number, raw in enumerate(text.split("\n"), start=1):
            last_line = number
            if raw.lstrip().startswith("%"):
                tape_markers += 1
                if tape_markers >= 2:
                    break
                continue
            words = lexer.tokenize(raw, number)
            if words:
                self.block(words, number)
            if self.ended:
                break
        if not self.moves:
            raise self.error("program has no motion", max(last_line, 1))
        self._exact_path_rests()
        # A machine with z has a segment for every move, in (x, y, z); on an XY machine every move is in XY.
        xy = self.segments and ("z" in self.axes or all(m.plane == "XY" for m in self.moves))
        return GCodeProgram(
            toolpath=Toolpath(tuple(self.segments), name=self.source) if xy else None,
            feeds_mm_s=tuple(self.feeds),
            rapid=tuple(self.rapid),
            segment_lines=tuple(self.lines),
            source_name=self.source,
            moves=tuple(self.moves),
            rests_s=dict(self.rests) or None,
            spindle=self.spindle,
            events=tuple(self.events),
            warnings=tuple(self.warnings),
            segment_columns=tuple(self.columns),
        )


def parse_gcode(
    text: str,
    source_name: str = "<string>",
    *,
    arc_tolerance_mm: float = DEFAULT_ARC_TOLERANCE_MM,
    rapid_feed_mm_s: float = DEFAULT_RAPID_FEED_MM_S,
    start_mm: Sequence[float] = (0.0, 0.0),
    max_feed_mm_s: float | None = None,
    axes: Sequence[str] = ("x", "y"),
    travel_mm: Mapping[str, tuple[float, float]] | None = None,
    work_offsets_mm: Mapping[str, Sequence[float]] | None = None,
) -> GCodeProgram:
    """Parse G-code text into its moves, toolpath and programmed feeds.

    Parameters
    ----------
    text
        The program.
    source_name
        Name used in error messages and as the toolpath name.
    arc_tolerance_mm
        Largest allowed difference (mm) between an arc's radius at its start and at its end.
    rapid_feed_mm_s
        Feed (mm/s) given to ``G0`` segments: the machine's maximum feed.
    start_mm
        Machine position (mm) of the tool before the first block, (x, y) or (x, y, z).
    max_feed_mm_s
        The machine's feed limit (mm/s): a programmed feed above it is a warning (the interpolator
        clamps it). None: no warning.
    axes
        The machine's axes: words of an axis not among them are refused.
    travel_mm
        ``{axis: (lowest, highest)}`` machine position (mm); a move beyond is refused. None: no limits.
    work_offsets_mm
        ``{"g54": values, ...}``, one value per axis of ``axes`` (mm); systems not given are zero.

    Returns
    -------
    GCodeProgram

    Raises
    ------
    GCodeError
        If the program is malformed or uses something not supported (see the module docstring).
    """
    if not (math.isfinite(arc_tolerance_mm) and arc_tolerance_mm >= 0.0):
        raise ValueError(f"arc_tolerance_mm must be >= 0, got {arc_tolerance_mm}")
    if not (math.isfinite(rapid_feed_mm_s) and rapid_feed_mm_s > 0.0):
        raise ValueError(f"rapid_feed_mm_s must be > 0, got {rapid_feed_mm_s}")
    options = {
        "arc_tolerance_mm": arc_tolerance_mm,
        "rapid_feed_mm_s": rapid_feed_mm_s,
        "max_feed_mm_s": max_feed_mm_s,
        "start_mm": start_mm,
        "axes": axes,
        "travel_mm": dict(travel_mm or {}),
        "work_offsets_mm": dict(work_offsets_mm or {}),
    }
    return _Parser(source_name, options).run(text)


def machine_options(config) -> dict[str, Any]:
    """The :func:`parse_gcode` options of a machine configuration (a :class:`cnc_core.config.MachineConfig`).

    Its axes, its travel limits and work offsets (``program.*``), and the feed limit
    ``trajectory.feed_mm_s`` as the rapid feed and the feed above which a warning is given. The
    interpolator's builder and the contour monitor both read programs with these, so that they judge
    the same path.
    """
    program, axes = config.raw["program"], config.axis_names
    feed = config.trajectory["feed_mm_s"]
    return {
        "rapid_feed_mm_s": feed,
        "max_feed_mm_s": feed,
        "axes": axes,
        "travel_mm": {
            a: (lo, hi)
            for a, lo, hi in zip(axes, program["travel_min_mm"], program["travel_max_mm"], strict=True)
        },
        "work_offsets_mm": dict(program["work_offsets_mm"]),
    }


def load_gcode(path: str | PathLike[str], **options) -> GCodeProgram:
    """Read and parse a G-code file; ``options`` are those of :func:`parse_gcode`.

    The file name (as given) is the source name in error messages.
    """
    with open(path, "rb") as f:
        data = f.read()
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        before = data[: exc.start].decode("utf-8")
        line, column = before.count("\n") + 1, len(before) - before.rfind("\n")
        raise GCodeError(
            f"not a UTF-8 text file (byte 0x{data[exc.start]:02x} cannot start a character)",
            line,
            column,
            str(path),
        ) from None
    return parse_gcode(text, source_name=str(path), **options)
