"""Running statistics of an error signal, updated one sample at a time.

The monitor keeps one :class:`RunningStatistics` per error signal (contour error, tracking error of each
axis). Every update is O(1) in time and memory. Mean and variance follow Welford's algorithm in float64;
the RMS is derived from them (``rms² = mean² + variance``), which avoids the cancellation of a naive
sum of squares and stays exact for a constant signal.

Units are whatever the caller feeds (the cores use mm; reports convert to µm).
"""

from __future__ import annotations

import math
from collections.abc import Iterable

__all__ = ["RunningStatistics"]


class RunningStatistics:
    """Count, extremes, mean and RMS of a scalar signal, updated incrementally.

    Attributes
    ----------
    count : int
        Number of samples seen.
    max : float
        Largest (signed) sample; NaN while empty.
    min : float
        Smallest (signed) sample; NaN while empty.

    Notes
    -----
    Non-finite samples (NaN, ±inf) are rejected with :class:`ValueError` so that one bad sample cannot
    silently poison a whole run's statistics.

    Examples
    --------
    >>> s = RunningStatistics()
    >>> for v in (1.0, -3.0, 2.0):
    ...     s.update(v)
    >>> s.count, s.max_abs, s.max, s.min
    (3, 3.0, 2.0, -3.0)
    """

    __slots__ = ("count", "max", "min", "_mean", "_m2")

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        """Forget every sample."""
        self.count = 0
        self.max = math.nan
        self.min = math.nan
        self._mean = 0.0
        self._m2 = 0.0

    def update(self, value: float) -> None:
        """Add one sample.

        Parameters
        ----------
        value
            The sample; must be finite.

        Raises
        ------
        ValueError
            If ``value`` is NaN or infinite.
        """
        v = float(value)
        if not math.isfinite(v):
            raise ValueError(f"non-finite sample {value!r}")
        n = self.count + 1
        self.count = n
        if n == 1:
            self.max = v
            self.min = v
            self._mean = v
            return
        if v > self.max:
            self.max = v
        elif v < self.min:
            self.min = v
        delta = v - self._mean
        self._mean += delta / n
        self._m2 += delta * (v - self._mean)

    def extend(self, values: Iterable[float]) -> None:
        """Add every sample of ``values``, in order (a loop over :meth:`update`)."""
        for v in values:
            self.update(v)

    @property
    def mean(self) -> float:
        """Arithmetic mean; NaN while empty."""
        return self._mean if self.count else math.nan

    @property
    def variance(self) -> float:
        """Population variance (divides by ``count``); NaN while empty."""
        return self._m2 / self.count if self.count else math.nan

    @property
    def std(self) -> float:
        """Population standard deviation; NaN while empty."""
        return math.sqrt(self.variance) if self.count else math.nan

    @property
    def rms(self) -> float:
        """Root mean square, ``sqrt(mean(value²))``; NaN while empty."""
        if not self.count:
            return math.nan
        return math.sqrt(self._mean * self._mean + self._m2 / self.count)

    @property
    def max_abs(self) -> float:
        """Largest absolute value; NaN while empty."""
        if not self.count:
            return math.nan
        return max(abs(self.max), abs(self.min))

    def __repr__(self) -> str:
        return (
            f"RunningStatistics(count={self.count}, max_abs={self.max_abs:.6g}, "
            f"mean={self.mean:.6g}, rms={self.rms:.6g})"
        )
