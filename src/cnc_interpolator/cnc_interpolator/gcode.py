"""A small RS-274 (G-code) reader for XY contouring programs.

:func:`parse_gcode` turns program text into a :class:`~cnc_interpolator.toolpath.Toolpath` plus the
programmed feed of every segment (:class:`GCodeProgram`). Positions are converted to mm and feeds to
mm/s, the units of the interpolator core.

Supported
---------
* Motion: ``G0`` (rapid), ``G1`` (line), ``G2``/``G3`` (clockwise / counter-clockwise arc). Arcs are
  given either by the centre offset ``I``/``J`` (always incremental from the arc start, i.e. ``G91.1``)
  or by the radius ``R``: ``R > 0`` selects the arc of at most 180°, ``R < 0`` the arc of more than
  180°. An ``I``/``J`` arc whose end equals its start (or has no ``X``/``Y``) is a full circle.
* ``G17`` (XY plane, the only plane: ``G18``/``G19`` are errors), ``G20``/``G21`` (inch/mm: inch
  values are multiplied by 25.4), ``G90``/``G91`` (absolute/incremental ``X``/``Y``), ``G91.1``.
* ``F``: feed in program units per minute (mm/min under ``G21``, in/min under ``G20``), the standard
  ``G94`` feed-per-minute mode, converted to mm/s (``F600`` = 10 mm/s). Modal; it must be positive
  and must be set before the first cutting move (``G1``/``G2``/``G3``).
* ``G0`` rapid moves are not special: they become ordinary path segments travelled at
  ``rapid_feed_mm_s`` (the configured maximum feed; 170 mm/s, the paper's feed, by default).
* ``N`` line numbers, ``(comments)`` and ``; comments``, blank lines, ``%`` tape markers (the second
  ``%`` ends the program), upper or lower case, spaces inside words (``G 1 X 10``).
* ``M2``/``M30`` end the program; everything after them is ignored. ``M3 M4 M5 M7 M8 M9`` (spindle and
  coolant), ``S`` and ``T`` words, and ``G40 G49 G54 G80 G94`` are accepted and have no effect on the
  path.
* Zero-length moves are skipped.

Anything else raises :class:`GCodeError`, which carries the source name, the line and (where it points
at a word) the 1-based column: ``"program.ngc:12:5: arc end is not on its circle (...)"``. Z motion is
rejected (the emulator is XY only), so are the other axis words.

Arc end points must lie on the circle through the start within ``arc_tolerance_mm`` (default
:data:`DEFAULT_ARC_TOLERANCE_MM` = 0.002 mm, an absolute difference of the two radii, like common CNC
controls). Within the tolerance the centre is moved onto the perpendicular bisector of the chord, so
that the stored arc passes exactly through both programmed points.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from os import PathLike

from cnc_interpolator.toolpath import Arc, Line, Segment, Toolpath

__all__ = [
    "DEFAULT_ARC_TOLERANCE_MM",
    "DEFAULT_RAPID_FEED_MM_S",
    "GCodeError",
    "GCodeProgram",
    "load_gcode",
    "parse_gcode",
]

#: Default tolerance (mm) on the difference between an arc's start and end radius.
DEFAULT_ARC_TOLERANCE_MM = 0.002
#: Default feed (mm/s) for ``G0`` rapid moves: the paper's feed of 170 mm/s.
DEFAULT_RAPID_FEED_MM_S = 170.0

MM_PER_INCH = 25.4
#: Moves shorter than this (mm) are zero-length and skipped; chords shorter than this close a full circle.
_ZERO_LENGTH_MM = 1e-9

_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)")

# G codes (value x 10, so G91.1 is 911) -> modal group.
_G_GROUPS = {
    0: "motion",
    10: "motion",
    20: "motion",
    30: "motion",
    170: "plane",
    180: "plane",
    190: "plane",
    200: "units",
    210: "units",
    900: "distance",
    910: "distance",
    911: "arc distance",
    940: "feed mode",
    400: "cutter compensation",
    490: "tool length offset",
    540: "coordinate system",
    800: "canned cycle",
}
_M_GROUPS = {
    2: "stopping",
    30: "stopping",
    3: "spindle",
    4: "spindle",
    5: "spindle",
    7: "coolant",
    8: "coolant",
    9: "coolant",
}
_KNOWN_LETTERS = set("GMNFXYIJRST")
_OTHER_AXES = set("ABCUVW")


class GCodeError(ValueError):
    """A G-code program that cannot be read.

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
class GCodeProgram:
    """A parsed program.

    Attributes
    ----------
    toolpath
        The path (mm), one segment per non-zero-length move, named after the source.
    feeds_mm_s
        Programmed feed (mm/s) of each segment, in order; ``rapid_feed_mm_s`` for ``G0`` moves.
    rapid
        ``True`` for each segment that came from a ``G0`` move.
    segment_lines
        Source line number of each segment.
    source_name
        The name given to :func:`parse_gcode`.
    """

    toolpath: Toolpath
    feeds_mm_s: tuple[float, ...]
    rapid: tuple[bool, ...]
    segment_lines: tuple[int, ...]
    source_name: str = "<string>"


@dataclass(frozen=True)
class _Word:
    letter: str
    value: float
    text: str
    column: int


def _g_name(code10: int, prefix: str = "G") -> str:
    return f"{prefix}{code10 // 10}" if code10 % 10 == 0 else f"{prefix}{code10 // 10}.{code10 % 10}"


class _Parser:
    def __init__(
        self,
        source_name: str,
        arc_tolerance_mm: float,
        rapid_feed_mm_s: float,
        start_mm: tuple[float, float],
    ) -> None:
        self.source = source_name
        self.tol = arc_tolerance_mm
        self.rapid_feed = rapid_feed_mm_s
        self.pos = (float(start_mm[0]), float(start_mm[1]))
        self.motion: int | None = None  # 0, 1, 2, 3
        self.inch = False
        self.incremental = False
        self.feed_mm_s: float | None = None
        self.segments: list[Segment] = []
        self.feeds: list[float] = []
        self.rapid: list[bool] = []
        self.lines: list[int] = []
        self.ended = False

    def error(self, message: str, line: int, column: int | None = None) -> GCodeError:
        return GCodeError(message, line, column, self.source)

    # -- lexing -------------------------------------------------------------------------------------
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
            elif c.isascii() and c.isalpha():
                letter, column = c.upper(), i + 1
                i += 1
                while i < n and text[i] in " \t":
                    i += 1
                j = i
                while j < n and (text[j].isdigit() or text[j] in ".+-"):
                    j += 1
                number = text[i:j]
                if not number:
                    raise self.error(f"malformed number: word '{letter}' has no value", line, column)
                if not _NUMBER.fullmatch(number):
                    raise self.error(f"malformed number '{number}' in word '{letter}'", line, i + 1)
                value = float(number)
                if not math.isfinite(value):  # float() turns 400 digits into inf without a word
                    shown = number if len(number) <= 24 else f"{number[:12]}...({len(number)} characters)"
                    raise self.error(f"number '{shown}' in word '{letter}' is out of range", line, i + 1)
                words.append(_Word(letter, value, number, column))
                i = j
            else:
                raise self.error(f"unexpected character {c!r}", line, i + 1)
        return words

    # -- one block --------------------------------------------------------------------------------
    def block(self, words: list[_Word], line: int) -> None:
        g_codes, m_codes, values = self._sort_words(words, line)
        self._check_line_number(values, line)
        self._set_modes(g_codes, line)
        scale = MM_PER_INCH if self.inch else 1.0
        self._set_feed(values, scale, line)
        motion_word = None
        if "motion" in g_codes:
            self.motion, motion_word = g_codes["motion"][0] // 10, g_codes["motion"][1]
        self._move(values, motion_word, scale, line)
        if "stopping" in m_codes:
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
        code10 = round(w.value * 10)
        table = _G_GROUPS if w.letter == "G" else _M_GROUPS
        key = code10 if w.letter == "G" else code10 // 10
        valid = abs(w.value * 10 - code10) < 1e-6 and (w.letter == "G" or code10 % 10 == 0)
        if not valid or key not in table:
            raise self.error(f"unknown {w.letter} code '{w.letter}{w.text}'", line, w.column)
        group = table[key]
        if group in seen:
            first = seen[group][1]
            raise self.error(
                f"duplicate word: '{w.letter}{w.text}' and '{first.letter}{first.text}' are both in "
                f"the {group} group",
                line,
                w.column,
            )
        seen[group] = (key, w)

    def _unsupported_word(self, w: _Word, line: int) -> GCodeError | None:
        """The error for a word this reader refuses, or ``None`` for a known value word."""
        if w.letter == "Z":
            return self.error(
                "Z motion is not supported (the emulator moves in the XY plane only)", line, w.column
            )
        if w.letter == "K":
            return self.error("K word is not supported (arc centres are I/J in the XY plane)", line, w.column)
        if w.letter in _OTHER_AXES:
            return self.error(f"axis word '{w.letter}' is not supported (XY only)", line, w.column)
        if w.letter not in _KNOWN_LETTERS:
            return self.error(f"unknown word '{w.letter}{w.text}'", line, w.column)
        return None

    def _check_line_number(self, values: dict[str, _Word], line: int) -> None:
        if "N" in values:
            w = values["N"]
            if w.value < 0 or w.value != int(w.value) or "." in w.text:
                raise self.error(f"malformed line number 'N{w.text}'", line, w.column)

    def _set_modes(self, g_codes: dict[str, tuple[int, _Word]], line: int) -> None:
        """Apply the block's plane, units and distance codes."""
        if "plane" in g_codes:
            code, w = g_codes["plane"]
            if code != 170:
                raise self.error(f"non-XY plane {_g_name(code)} is not supported (only G17)", line, w.column)
        if "units" in g_codes:
            self.inch = g_codes["units"][0] == 200
        if "distance" in g_codes:
            self.incremental = g_codes["distance"][0] == 910

    def _set_feed(self, values: dict[str, _Word], scale: float, line: int) -> None:
        if "F" in values:
            w = values["F"]
            if w.value <= 0.0:
                raise self.error(f"feed must be > 0, got F{w.text}", line, w.column)
            self.feed_mm_s = w.value * scale / 60.0

    def _move(self, values: dict[str, _Word], motion_word: _Word | None, scale: float, line: int) -> None:
        """Add the block's move, if it has axis or arc words, in the current motion mode."""
        axis_words = [values[k] for k in ("X", "Y") if k in values]
        arc_words = [values[k] for k in ("I", "J", "R") if k in values]
        if not (axis_words or arc_words):
            return
        col = self._check_move(axis_words + arc_words, arc_words, motion_word, line)
        x, y = self.pos
        tx, ty = self._target(values, "X", x, scale), self._target(values, "Y", y, scale)
        if self.motion in (0, 1):
            if math.hypot(tx - x, ty - y) > _ZERO_LENGTH_MM:
                self._add(Line((x, y), (tx, ty)), line)
            self.pos = (tx, ty)
        else:
            self._arc(values, (tx, ty), scale, line, col)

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

    def _target(self, values: dict[str, _Word], letter: str, current: float, scale: float) -> float:
        """End coordinate (mm) of the move on one axis; an axis without a word stays where it is."""
        if letter not in values:
            return current
        value = values[letter].value * scale
        return current + value if self.incremental else value

    def _add(self, seg: Segment, line: int) -> None:
        rapid = self.motion == 0
        self.segments.append(seg)
        self.feeds.append(self.rapid_feed if rapid else float(self.feed_mm_s))
        self.rapid.append(rapid)
        self.lines.append(line)

    def _arc(self, values: dict[str, _Word], end: tuple[float, float], scale: float, line: int, col: int):
        ccw = self.motion == 3
        sx, sy = self.pos
        ex, ey = end
        has_ij = "I" in values or "J" in values
        chord = math.hypot(ex - sx, ey - sy)
        if has_ij and "R" in values:
            raise self.error("arc has both I/J and R words; give one of them", line, values["R"].column)
        if not has_ij and "R" not in values:
            raise self.error(f"arc G{self.motion} needs I/J (centre) or R (radius)", line, col)
        if has_ij:
            cx = sx + (values["I"].value * scale if "I" in values else 0.0)
            cy = sy + (values["J"].value * scale if "J" in values else 0.0)
            r0 = math.hypot(sx - cx, sy - cy)
            if r0 <= _ZERO_LENGTH_MM:
                raise self.error("arc has zero radius (I/J centre at the start point)", line, col)
            r1 = math.hypot(ex - cx, ey - cy)
            if abs(r1 - r0) > self.tol:
                raise self.error(
                    f"arc end is not on its circle (radius {r0:.3f} at start, {r1:.3f} at end, "
                    f"tolerance {self.tol:g} mm)",
                    line,
                    col,
                )
            if chord <= _ZERO_LENGTH_MM:
                end = (sx, sy)  # full circle
            else:
                # Move the centre onto the perpendicular bisector of the chord (both radii equal).
                mx, my = (sx + ex) / 2.0, (sy + ey) / 2.0
                nx, ny = -(ey - sy) / chord, (ex - sx) / chord
                d = (cx - mx) * nx + (cy - my) * ny
                cx, cy = mx + d * nx, my + d * ny
        else:
            w = values["R"]
            r = w.value * scale
            if chord <= _ZERO_LENGTH_MM:
                raise self.error(
                    "R arc with end point equal to start point (a full circle needs I/J)", line, w.column
                )
            if abs(r) <= _ZERO_LENGTH_MM:
                raise self.error("arc radius R must not be zero", line, w.column)
            half = chord / 2.0
            if half > abs(r) + self.tol:
                raise self.error(
                    f"arc radius R{w.text} is too small for the chord of {chord:.3f} mm", line, w.column
                )
            h = math.sqrt(max(r * r - half * half, 0.0))
            # Unit normal to the left of the chord direction.
            nx, ny = -(ey - sy) / chord, (ex - sx) / chord
            # Short arc (R > 0): centre on the left for CCW, on the right for CW; R < 0 flips it.
            side = (1.0 if ccw else -1.0) * (1.0 if r > 0 else -1.0)
            mx, my = (sx + ex) / 2.0, (sy + ey) / 2.0
            cx, cy = mx + side * h * nx, my + side * h * ny
        self._add(Arc((sx, sy), end, (cx, cy), ccw=ccw), line)
        self.pos = end

    # -- program ----------------------------------------------------------------------------------
    def run(self, text: str) -> GCodeProgram:
        tape_markers = 0
        last_line = 0
        for number, raw in enumerate(text.splitlines(), start=1):
            last_line = number
            stripped = raw.lstrip()
            if stripped.startswith("%"):
                tape_markers += 1
                if tape_markers >= 2:
                    break
                continue
            words = self.tokenize(raw, number)
            if words:
                self.block(words, number)
            if self.ended:
                break
        if not self.segments:
            raise self.error("program has no motion", max(last_line, 1))
        return GCodeProgram(
            toolpath=Toolpath(tuple(self.segments), name=self.source),
            feeds_mm_s=tuple(self.feeds),
            rapid=tuple(self.rapid),
            segment_lines=tuple(self.lines),
            source_name=self.source,
        )


def parse_gcode(
    text: str,
    source_name: str = "<string>",
    *,
    arc_tolerance_mm: float = DEFAULT_ARC_TOLERANCE_MM,
    rapid_feed_mm_s: float = DEFAULT_RAPID_FEED_MM_S,
    start_mm: tuple[float, float] = (0.0, 0.0),
) -> GCodeProgram:
    """Parse G-code text into a toolpath and its programmed feeds.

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
        Position (mm) of the tool before the first block; the first move starts here.

    Returns
    -------
    GCodeProgram
        ``.toolpath`` and ``.feeds_mm_s`` (one feed per segment, mm/s).

    Raises
    ------
    GCodeError
        If the program is malformed or uses something not supported (see the module docstring).
    """
    if not (math.isfinite(arc_tolerance_mm) and arc_tolerance_mm >= 0.0):
        raise ValueError(f"arc_tolerance_mm must be >= 0, got {arc_tolerance_mm}")
    if not (math.isfinite(rapid_feed_mm_s) and rapid_feed_mm_s > 0.0):
        raise ValueError(f"rapid_feed_mm_s must be > 0, got {rapid_feed_mm_s}")
    return _Parser(source_name, arc_tolerance_mm, rapid_feed_mm_s, start_mm).run(text)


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
