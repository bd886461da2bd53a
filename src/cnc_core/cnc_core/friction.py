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
(``B = viscous_friction_nm_s_per_rad``, equal to Tvisc in the paper), so the functions here omit it by
default and take it as an option only to evaluate the complete Eq. 32 curve.

Sign convention: a positive ``Tf`` opposes positive motion (``J dw/dt = Kt i - B w - Tf(w) - T_load``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["FrictionParameters", "branch_friction_nm", "friction_torque_nm"]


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

    @classmethod
    def frictionless(cls) -> FrictionParameters:
        """Return parameters with zero static and Coulomb friction (unit velocities, then irrelevant)."""
        return cls(0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 1.0, -1.0)

    @classmethod
    def from_mapping(cls, mapping: dict) -> FrictionParameters:
        """Build from a mapping with the field names as keys (e.g. the ``friction`` block of machine.yaml)."""
        return cls(**{f.name: mapping[f.name] for f in fields(cls)})


def branch_friction_nm(direction: int, velocity_rad_s: float, params: FrictionParameters) -> float:
    """Evaluate one branch of Eq. 32 (without the viscous term) for a scalar velocity.

    Parameters
    ----------
    direction : int
        +1 for the ``w > 0`` branch, -1 for the ``w < 0`` branch.
    velocity_rad_s : float
        Motor velocity, rad/s. Evaluated with the chosen branch's formula whatever its sign; at 0 the
        branch gives its static value T±stat (the ``w -> 0±`` limit).
    params : FrictionParameters
        Eq. 32 parameters.

    Returns
    -------
    float
        Friction torque, N·m.
    """
    w = velocity_rad_s
    p = params
    if direction > 0:
        return p.static_positive_nm * math.exp(
            -w / p.stribeck_velocity_positive_rad_s
        ) + p.coulomb_positive_nm * (-math.expm1(-w / p.coulomb_velocity_positive_rad_s))
    return p.static_negative_nm * math.exp(
        -w / p.stribeck_velocity_negative_rad_s
    ) + p.coulomb_negative_nm * (-math.expm1(-w / p.coulomb_velocity_negative_rad_s))


def friction_torque_nm(
    velocity_rad_s: ArrayLike, params: FrictionParameters, viscous_nm_s_per_rad: float = 0.0
) -> float | NDArray[np.float64]:
    """Evaluate the Eq. 32 friction curve (vectorised).

    Parameters
    ----------
    velocity_rad_s : array_like
        Motor velocity, rad/s.
    params : FrictionParameters
        Eq. 32 parameters.
    viscous_nm_s_per_rad : float, optional
        Tvisc of Eq. 32, N·m·s/rad. Default 0: the plant applies the viscous torque ``B w`` in its linear
        dynamics, so the curve of the nonlinear part alone is returned. Pass Tvisc (0.0321 / 0.0287 for x / y)
        to get the complete curve of Eq. 32.

    Returns
    -------
    float or ndarray
        Friction torque, N·m (a float for scalar input). At exactly ``w = 0`` the friction is not a function
        of velocity (stiction: it balances the applied torque up to T±stat) and 0.0 is returned.
    """
    w = np.asarray(velocity_rad_s, dtype=float)
    p = params
    # Evaluate each branch only where it applies, to avoid overflow of the other branch's exponentials.
    wp = np.where(w > 0.0, w, 0.0)
    wn = np.where(w < 0.0, w, 0.0)
    pos = p.static_positive_nm * np.exp(
        -wp / p.stribeck_velocity_positive_rad_s
    ) - p.coulomb_positive_nm * np.expm1(-wp / p.coulomb_velocity_positive_rad_s)
    neg = p.static_negative_nm * np.exp(
        -wn / p.stribeck_velocity_negative_rad_s
    ) - p.coulomb_negative_nm * np.expm1(-wn / p.coulomb_velocity_negative_rad_s)
    out = np.where(w > 0.0, pos, np.where(w < 0.0, neg, 0.0)) + viscous_nm_s_per_rad * w
    if out.ndim == 0:
        return float(out)
    return out
