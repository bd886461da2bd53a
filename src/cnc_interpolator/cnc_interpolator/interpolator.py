"""Reference trajectory generation: a toolpath sampled every interpolation period.

The :class:`Interpolator` splits the toolpath into *motion blocks* and moves along each block with a
rest-to-rest jerk-limited :class:`~cnc_interpolator.feed_profile.FeedProfile` (trapezoidal tangential
acceleration, as in Section 5 of Erkorkmaz & Altintas, 2001):

* a block ends (the feed comes to rest) at every join whose tangent direction turns by more than
  ``corner_stop_angle_deg`` — the diamond's 90° corners — and, when ``split_at_feed_change`` is set,
  wherever the programmed feed changes (e.g. from a ``G0`` rapid to a cut);
* tangent joins (a line flowing into a tangent arc) do not stop: the block is planned over its total
  length at the smallest programmed feed within it, capped by ``feed_mm_s``;
* only the tangential limits (feed, acceleration, jerk along the path) are enforced. The centripetal
  acceleration ``v^2 / R`` on arcs is not limited (on the paper's circle it is 170^2/35 ≈ 826 mm/s^2),
  nor is the jump in curvature at a line/arc join.

Along a block the reference is ``r(t) = P(s(t))`` and the axis velocities are
``dr/dt = (ds/dt) · T(s(t))`` with ``P`` and ``T`` the toolpath point and unit tangent.

Timing. Tick ``k`` is at time ``t_k = k · Ts`` (``Ts = sample_period_s``). The reference holds the start
point for ``round(dwell_before_s / Ts)`` ticks, so motion starts at :attr:`Interpolator.motion_start_s`;
it lasts :attr:`Interpolator.duration_s`; then the end point is held for ``round(dwell_after_s / Ts)``
more ticks after the first tick at rest. These rest periods let the simulation show the steady state
(e.g. friction) before and after motion. With both dwells zero, tick 0 is the motion start. Positions
are in mm, velocities in mm/s, times in s.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property
from typing import NamedTuple

import numpy as np

from cnc_interpolator.feed_profile import FeedProfile
from cnc_interpolator.toolpath import Toolpath, indices_by_group, turn_angle_deg

__all__ = ["Interpolator", "InterpolatorSettings", "MotionBlock", "ReferenceState"]


@dataclass(frozen=True)
class InterpolatorSettings:
    """Interpolation settings.

    No field but ``split_at_feed_change`` has a default: the values come from the machine configuration
    (:func:`cnc_interpolator.build.interpolator_settings`), whose schema holds the one set of defaults.

    Parameters
    ----------
    sample_period_s
        Interpolation (and servo) period ``Ts`` (s).
    feed_mm_s
        Maximum feed ``F`` (mm/s); programmed feeds above it are reduced to it.
    acceleration_mm_s2
        Tangential acceleration limit ``A`` (mm/s^2).
    jerk_mm_s3
        Tangential jerk limit ``J`` (mm/s^3).
    corner_stop_angle_deg
        Joins whose tangent turns by more than this (degrees) are corners: the feed comes to rest there.
    dwell_before_s
        Time (s) the start point is held before motion starts (rounded to whole periods).
    dwell_after_s
        Time (s) the end point is held after the first tick at rest (rounded to whole periods).
    split_at_feed_change
        Also come to rest where the programmed feed changes, so that each block keeps its own feed;
        when False a block runs at the smallest feed within it.
    """

    sample_period_s: float
    feed_mm_s: float
    acceleration_mm_s2: float
    jerk_mm_s3: float
    corner_stop_angle_deg: float
    dwell_before_s: float
    dwell_after_s: float
    split_at_feed_change: bool = True

    def __post_init__(self) -> None:
        for name in ("sample_period_s", "feed_mm_s", "acceleration_mm_s2", "jerk_mm_s3"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {value}")
        for name in ("corner_stop_angle_deg", "dwell_before_s", "dwell_after_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be finite and >= 0, got {value}")


@dataclass(frozen=True)
class MotionBlock:
    """A stretch of path travelled rest-to-rest with one feed profile.

    Attributes
    ----------
    path_start_mm
        Path arc length (mm) at the start of the block.
    length_mm
        Block length (mm).
    feed_mm_s
        Feed limit (mm/s) used for the block.
    start_time_s
        Time (s) from motion start at which the block starts.
    profile
        The block's feed profile.
    """

    path_start_mm: float
    length_mm: float
    feed_mm_s: float
    start_time_s: float
    profile: FeedProfile

    @property
    def end_time_s(self) -> float:
        """Time (s) from motion start at which the block comes to rest."""
        return self.start_time_s + self.profile.duration_s


class ReferenceState(NamedTuple):
    """Reference at one or many times; arrays have a leading time axis when times are an array."""

    position_mm: np.ndarray
    """Position (mm), shape ``(..., 2)`` (``(..., 3)`` on a path in x, y, z)."""
    velocity_mm_s: np.ndarray
    """Axis velocities (mm/s), shape ``(..., 2)`` (``(..., 3)`` on a path in x, y, z)."""
    path_length_mm: np.ndarray
    """Arc length ``s`` along the path (mm)."""
    feed_mm_s: np.ndarray
    """Tangential feed ``ds/dt`` (mm/s)."""
    tangential_acceleration_mm_s2: np.ndarray
    """Tangential acceleration ``d2s/dt2`` (mm/s^2)."""


class Interpolator:
    """Jerk-limited reference generator for a toolpath.

    Parameters
    ----------
    toolpath
        The path (mm).
    feeds_mm_s
        Programmed feed (mm/s) per segment (e.g. :attr:`GCodeProgram.feeds_mm_s`); ``None`` means
        ``settings.feed_mm_s`` everywhere.
    settings
        Limits, period and dwells.
    rests_s
        ``{i: seconds}`` (e.g. :attr:`GCodeProgram.rests_s`): after the first ``i`` segments the feed
        comes to rest, and the reference holds that point this long before the next segment (a ``G4``
        dwell; 0 for an exact stop). ``i = 0`` holds the start point after the motion begins, ``i`` =
        the number of segments the end point before the motion ends. None: no rests but the corners'.

    Raises
    ------
    ValueError
        If the number of feeds does not match the segments or a feed is not positive.
    """

    def __init__(
        self,
        toolpath: Toolpath,
        feeds_mm_s: tuple[float, ...] | list[float] | np.ndarray | None,
        settings: InterpolatorSettings,
        rests_s: Mapping[int, float] | None = None,
    ) -> None:
        self.toolpath = toolpath
        self.settings = st = settings
        n = len(toolpath.segments)
        if feeds_mm_s is None:
            feeds = [st.feed_mm_s] * n
        else:
            feeds = [float(f) for f in feeds_mm_s]
            if len(feeds) != n:
                raise ValueError(f"{len(feeds)} feeds given for {n} segments")
            for i, f in enumerate(feeds):
                if not f > 0.0:
                    raise ValueError(f"feed of segment {i} must be > 0, got {f}")
        self.feeds_mm_s = tuple(feeds)
        self.rests_s = dict(rests_s or {})
        for i, rest in self.rests_s.items():
            if not (0 <= i <= n and math.isfinite(rest) and rest >= 0.0):
                raise ValueError(f"rest of {rest} s after segment {i} of {n}")
        self.blocks = self._plan_blocks()
        self.duration_s = self.blocks[-1].end_time_s if self.blocks else 0.0
        if n in self.rests_s:
            self.duration_s += self.rests_s[n]
        Ts = st.sample_period_s
        self._n_before = round(st.dwell_before_s / Ts)
        self._n_motion = math.ceil(self.duration_s / Ts - 1e-9) if self.duration_s > 0 else 0
        self._n_after = round(st.dwell_after_s / Ts)
        self.motion_start_s = self._n_before * Ts
        self.num_samples = self._n_before + self._n_motion + 1 + self._n_after
        self._block_starts = np.array([b.start_time_s for b in self.blocks])
        self._start_point = np.array(toolpath.start, dtype=float)
        self._end_point = toolpath.point_at(toolpath.length)

    @classmethod
    def from_program(cls, program, settings: InterpolatorSettings) -> Interpolator:
        """Interpolator for a :class:`~cnc_interpolator.gcode.GCodeProgram` (its path, feeds and rests)."""
        return cls(program.toolpath, program.feeds_mm_s, settings, rests_s=program.rests_s)

    def _plan_blocks(self) -> tuple[MotionBlock, ...]:
        st = self.settings
        segs = self.toolpath.segments
        cum = self.toolpath.cumulative_length
        ranges: list[list[int]] = []
        prev_tangent = None
        prev_feed = None
        for i, seg in enumerate(segs):
            if seg.length == 0.0:
                if ranges:
                    ranges[-1][1] = i + 1
                else:
                    ranges.append([i, i + 1])
                continue
            if prev_tangent is None:  # first segment with a length (leading zero-length ones join it)
                split = not ranges
            else:
                turn = turn_angle_deg(prev_tangent, seg.tangent_at(0.0))
                split = (
                    turn > st.corner_stop_angle_deg
                    or (st.split_at_feed_change and self.feeds_mm_s[i] != prev_feed)
                    or i in self.rests_s
                )
            if split:
                ranges.append([i, i + 1])
            else:
                ranges[-1][1] = i + 1
            prev_tangent = seg.tangent_at(seg.length)
            prev_feed = self.feeds_mm_s[i]
        blocks = []
        t = self.rests_s.get(0, 0.0)
        for first, end in ranges:
            length = cum[end] - cum[first]
            feed = min(min(self.feeds_mm_s[first:end]), st.feed_mm_s)
            profile = FeedProfile(length, feed, st.acceleration_mm_s2, st.jerk_mm_s3)
            blocks.append(MotionBlock(cum[first], length, feed, t, profile))
            t += profile.duration_s
            if end in self.rests_s and end < len(segs):  # the rest after the last one ends the motion
                t += self.rests_s[end]
        return tuple(blocks)

    # -- evaluation -------------------------------------------------------------------------------
    def state_at(self, t_s) -> ReferenceState:
        """Reference at time(s) ``t_s`` (s) on the tick clock (``t = k · Ts``, dwell included).

        Before :attr:`motion_start_s` the start point is held, after the motion the end point; the
        velocity there is zero. Vectorised over ``t_s``.
        """
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        tm = t - self.motion_start_s
        s = np.zeros_like(tm)
        v = np.zeros_like(tm)
        a = np.zeros_like(tm)
        if self.blocks:
            idx = np.clip(np.searchsorted(self._block_starts, tm, side="right") - 1, 0, len(self.blocks) - 1)
            for b_i, mask in indices_by_group(idx, len(self.blocks)):
                block = self.blocks[b_i]
                sb, vb, ab, _ = block.profile.evaluate(tm[mask] - block.start_time_s)
                s[mask] = block.path_start_mm + sb
                v[mask] = vb
                a[mask] = ab
        s[tm <= 0.0] = 0.0
        s[tm >= self.duration_s] = self.toolpath.length
        points, tangents = self.toolpath.points_and_tangents_at(s)
        points[tm <= 0.0] = self._start_point
        points[tm >= self.duration_s] = self._end_point
        velocity = v[:, None] * tangents
        if np.ndim(t_s) == 0:
            return ReferenceState(points[0], velocity[0], float(s[0]), float(v[0]), float(a[0]))
        return ReferenceState(points, velocity, s, v, a)

    def sample(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Reference of tick ``k`` (time ``k · Ts``): ``(position_mm[2], velocity_mm_s[2])``.

        Ticks before 0 hold the start point and ticks past the end hold the end point, at zero velocity.
        """
        state = self.state_at(int(k) * self.settings.sample_period_s)
        return state.position_mm, state.velocity_mm_s

    @property
    def motion_start_tick(self) -> int:
        """The first tick of the motion: the tick at :attr:`motion_start_s`."""
        return self._n_before

    @property
    def motion_end_tick(self) -> int:
        """The tick nearest the end of the motion (the reference at rest again, to within a tick).

        The one definition of the motion window on the tick clock: the node's ``/cnc/program_info``, the
        engine's run plan and the metrics' windows all take it from here.
        """
        return self._n_before + round(self.duration_s / self.settings.sample_period_s)

    @property
    def total_duration_s(self) -> float:
        """Time (s) of the last tick: dwell before + motion (rounded up to a tick) + dwell after."""
        return (self.num_samples - 1) * self.settings.sample_period_s

    @cached_property
    def sampled(self) -> ReferenceState:
        """The reference of every tick (position, velocity, path length, feed, acceleration)."""
        return self.state_at(self.time_s)

    @cached_property
    def _positions(self) -> np.ndarray:
        # The position alone, for a caller that needs nothing else (the engine, the plan): the rest of
        # the state is three more arrays of a tick and two of an axis, 41 MB on a 10-minute program.
        return self.state_at(self.time_s).position_mm

    @cached_property
    def time_s(self) -> np.ndarray:
        """Tick times ``k · Ts`` (s), ``k = 0 .. num_samples - 1``."""
        return np.arange(self.num_samples) * self.settings.sample_period_s

    @property
    def position_mm(self) -> np.ndarray:
        """Reference position per tick (mm), shape ``(num_samples, 2)``: :attr:`sampled`'s once that is
        computed, else computed and kept alone."""
        sampled = self.__dict__.get("sampled")
        return sampled.position_mm if sampled is not None else self._positions

    @property
    def velocity_mm_s(self) -> np.ndarray:
        """Reference axis velocity per tick (mm/s), shape ``(num_samples, 2)``."""
        return self.sampled.velocity_mm_s

    @property
    def path_length_mm(self) -> np.ndarray:
        """Arc length ``s`` along the path per tick (mm)."""
        return self.sampled.path_length_mm

    @property
    def feed_mm_s(self) -> np.ndarray:
        """Tangential feed ``ds/dt`` per tick (mm/s)."""
        return self.sampled.feed_mm_s

    @property
    def tangential_acceleration_mm_s2(self) -> np.ndarray:
        """Tangential acceleration per tick (mm/s^2)."""
        return self.sampled.tangential_acceleration_mm_s2
