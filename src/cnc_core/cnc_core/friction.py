"""Guideway and ball-screw friction: the Stribeck curve of Eq. 32 (Erkorkmaz & Altintas 2001, Part III).

Eq. 32 (torque at the motor shaft, N·m, motor velocity ``w`` in rad/s)::

    Tf(w) = T+stat exp(-w/Ω1+) + T+coul (1 - exp(-w/Ω2+)) + Tvisc w,   w > 0
            T+stat                                               ,   w -> 0+
            T-stat                                               ,   w -> 0-
            T-stat exp(-w/Ω1-) + T-coul (1 - exp(-w/Ω2-)) + Tvisc w,   w < 0

The negative-side parameters are negative numbers, exactly as printed in Section 4 (e.g. T-stat,x =
-2.702 N·m, Ω1-,x = -2.0 rad/s), so ``-w/Ω-`` is negative for ``w < 0`` and both exponentials decay.
The friction starts at the static value at rest and decays (Stribeck) towards the Coulomb value.

In the plant the viscous term ``Tvisc w`` is the ``B w`` of the linear axis dynamics
(``B = viscous_friction_nm_s_per_rad``, equal to Tvisc in the paper), and in the servo's friction
feedforward (Eq. 33) it is left out too, so the functions here omit it.

Sign convention: a positive ``Tf`` opposes positive motion (``J dw/dt = Kt i - B w - Tf(w) - T_load``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from functools import cached_property
from math import exp, expm1

__all__ = ["Branch", "FrictionParameters", "branch_friction_nm", "branch_torque_nm"]

#: The constants of one branch of Eq. 32: ``(T±stat, 1/Ω1±, T±coul, 1/Ω2±)`` in N·m, s/rad, N·m, s/rad.
Branch = tuple[float, float, float, float]


@dataclass(frozen=True)
class FrictionParameters:
    """Parameters of the Eq. 32 friction model, named and signed as printed in Section 4.

    Attributes
    ----------
    static_positive_nm : float
        T+stat, static (breakaway) friction for positive motion, N·m, >= 0.
    static_negative_nm : float
        T-stat, static friction for negative motion, N·m, <= 0 (negative number as printed).
    stribeck_velocity_positive_rad_s : float
        Ω1+, Stribeck decay velocity of the static term, rad/s, > 0.
    stribeck_velocity_negative_rad_s : float
        Ω1-, rad/s, < 0 (negative number as printed).
    coulomb_positive_nm : float
        T+coul, Coulomb friction reached at high positive speed, N·m, >= 0.
    coulomb_negative_nm : float
        T-coul, N·m, <= 0.
    coulomb_velocity_positive_rad_s : float
        Ω2+, rise velocity of the Coulomb term, rad/s, > 0.
    coulomb_velocity_negative_rad_s : float
        Ω2-, rad/s, < 0.
    """

    static_positive_nm: float
    static_negative_nm: float
    stribeck_velocity_positive_rad_s: float
    stribeck_velocity_negative_rad_s: float
    coulomb_positive_nm: float
    coulomb_negative_nm: float
    coulomb_velocity_positive_rad_s: float
    coulomb_velocity_negative_rad_s: float

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"FrictionParameters.{f.name} must be a finite number, got {value!r}")
            object.__setattr__(self, f.name, float(value))
        if self.static_positive_nm < 0.0 or self.coulomb_positive_nm < 0.0:
            raise ValueError("T+stat and T+coul must be >= 0")
        if self.static_negative_nm > 0.0 or self.coulomb_negative_nm > 0.0:
            raise ValueError("T-stat and T-coul must be <= 0 (negative numbers, as printed in Eq. 32)")
        if self.stribeck_velocity_positive_rad_s <= 0.0 or self.coulomb_velocity_positive_rad_s <= 0.0:
            raise ValueError("Ω1+ and Ω2+ must be > 0")
        if self.stribeck_velocity_negative_rad_s >= 0.0 or self.coulomb_velocity_negative_rad_s >= 0.0:
            raise ValueError("Ω1- and Ω2- must be < 0 (negative numbers, as printed in Eq. 32)")

    def branch(self, direction: int) -> Branch:
        """The constants :func:`branch_torque_nm` takes for the ``w > 0`` (+1) or ``w < 0`` (-1) branch."""
        return self._branches[0] if direction > 0 else self._branches[1]

    @cached_property
    def _branches(self) -> tuple[Branch, Branch]:
        # Reciprocals once: the plant evaluates Eq. 32 every sub-step, a multiplication instead of a division.
        return (
            (
                self.static_positive_nm,
                1.0 / self.stribeck_velocity_positive_rad_s,
                self.coulomb_positive_nm,
                1.0 / self.coulomb_velocity_positive_rad_s,
            ),
            (
                self.static_negative_nm,
                1.0 / self.stribeck_velocity_negative_rad_s,
                self.coulomb_negative_nm,
                1.0 / self.coulomb_velocity_negative_rad_s,
            ),
        )

    @classmethod
    def frictionless(cls) -> FrictionParameters:
        """Return parameters with zero static and Coulomb friction (unit velocities, then irrelevant)."""
        return cls(0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 1.0, -1.0)

    @classmethod
    def from_mapping(cls, mapping: dict) -> FrictionParameters:
        """Build from a mapping with the field names as keys (e.g. the ``friction`` block of machine.yaml)."""
        return cls(**{f.name: mapping[f.name] for f in fields(cls)})


def branch_torque_nm(velocity_rad_s: float, branch: Branch) -> float:
    """Eq. 32 without the viscous term on one branch: the one definition the plant and the servo call.

    ``T±stat exp(-w/Ω1±) + T±coul (1 - exp(-w/Ω2±))``, with ``expm1`` so that the Coulomb term keeps
    its relative accuracy at small ``w``. The plant calls it every sub-step, hence the constants come
    prepared (:meth:`FrictionParameters.branch`).

    Parameters
    ----------
    velocity_rad_s : float
        Motor velocity w, rad/s. Evaluated with the branch's formula whatever its sign; at 0 the branch
        gives its static value T±stat (the ``w -> 0±`` limit).
    branch : Branch
        The branch's constants ``(T±stat, 1/Ω1±, T±coul, 1/Ω2±)``.

    Returns
    -------
    float
        Friction torque, N·m (positive opposes positive motion).
    """
    static_nm, inv_stribeck_s_per_rad, coulomb_nm, inv_coulomb_s_per_rad = branch
    return static_nm * exp(-velocity_rad_s * inv_stribeck_s_per_rad) - coulomb_nm * expm1(
        -velocity_rad_s * inv_coulomb_s_per_rad
    )


def branch_friction_nm(direction: int, velocity_rad_s: float, params: FrictionParameters) -> float:
    """Eq. 32 (without the viscous term) on the branch of ``direction`` (+1: ``w > 0``, -1: ``w < 0``).

    Parameters
    ----------
    direction : int
        +1 for the ``w > 0`` branch, -1 for the ``w < 0`` branch.
    velocity_rad_s : float
        Motor velocity, rad/s (see :func:`branch_torque_nm`).
    params : FrictionParameters
        Eq. 32 parameters.

    Returns
    -------
    float
        Friction torque, N·m.
    """
    # The branches straight from the cache, not through branch(): the servo calls this every tick.
    return branch_torque_nm(velocity_rad_s, params._branches[0 if direction > 0 else 1])
