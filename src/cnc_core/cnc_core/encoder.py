"""Feedback sensors: rotary encoder (position) and tachometer (velocity).

Encoder
    The paper's rotary encoder gives 4096 counts per motor revolution (after quadrature decoding); with a
    10 mm ball-screw pitch one count is 10 mm / 4096 = 2.441 µm of table travel (Section 2.1, Section 5).
    An encoder counts edges: the count changes when the shaft passes an edge, so the reading is the
    *floor* of the true angle over the count angle (``floor(theta / q)``, towards minus infinity also for
    negative angles), not the rounded value. The measured position is therefore biased by -q/2 on average
    and its error is uniform on ``(-q, 0]`` with variance q**2/12 = 4.9671e-7 mm**2 (the ``Rx~`` of Eq. 4).
    The count zero is at table position 0 (an absolute reference at 0 mm).

    The count is computed from the table position in mm as ``floor(x * counts_per_rev / pitch)`` (multiply
    first, then divide): table positions that are exact multiples of one count, such as 10 mm, then give
    exact integer counts without floating-point round-off at the edge.

Tachometer
    Measured velocity = true motor velocity + zero-mean Gaussian noise of variance
    0.05 (rad/s)**2 (the ``Rw~`` of Eq. 4), drawn from the caller's numpy Generator. The plant draws the
    noise of tick k when it samples tick k and adds it to whatever true velocity it then holds.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["encoder_count", "encoder_position_mm", "tachometer_noise_rad_s"]


def encoder_count(position_mm: float, counts_per_rev: int, screw_pitch_mm: float) -> int:
    """Return the encoder count for a table position (floor-type quantisation, edge counting).

    Parameters
    ----------
    position_mm : float
        True table position, mm (``x = rg * theta``, ``rg = pitch / 2π`` mm/rad).
    counts_per_rev : int
        Encoder counts per motor revolution (4096).
    screw_pitch_mm : float
        Ball-screw lead, mm per motor revolution (10 mm).

    Returns
    -------
    int
        ``floor(position_mm * counts_per_rev / screw_pitch_mm)``.
    """
    return math.floor(position_mm * counts_per_rev / screw_pitch_mm)


def encoder_position_mm(position_mm: float, counts_per_rev: int, screw_pitch_mm: float) -> float:
    """Return the encoder-measured table position in mm: the count times one count's travel.

    Parameters
    ----------
    position_mm : float
        True table position, mm.
    counts_per_rev : int
        Encoder counts per motor revolution.
    screw_pitch_mm : float
        Ball-screw lead, mm per revolution.

    Returns
    -------
    float
        ``encoder_count(...) * screw_pitch_mm / counts_per_rev`` mm (a multiple of 2.441 µm).
    """
    return encoder_count(position_mm, counts_per_rev, screw_pitch_mm) * screw_pitch_mm / counts_per_rev


def tachometer_noise_rad_s(noise_variance_rad2_s2: float, rng: np.random.Generator) -> float:
    """Return one sample of the tachometer's noise (the reading is the true velocity plus it).

    Parameters
    ----------
    noise_variance_rad2_s2 : float
        Noise variance, (rad/s)**2 (0.05 in the paper).
    rng : numpy.random.Generator
        Source of randomness; exactly one ``standard_normal()`` draw is consumed per call.

    Returns
    -------
    float
        ``sqrt(noise_variance) * N(0, 1)``, rad/s.
    """
    return math.sqrt(noise_variance_rad2_s2) * float(rng.standard_normal())
