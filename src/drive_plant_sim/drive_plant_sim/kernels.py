"""The plant's per-tick step compiled with numba: :meth:`AxisDrive.step` on flat arrays.

:func:`drive_step` does what :meth:`drive_plant_sim.drive.AxisDrive.step` does (DAC, amplifier and its
current limit, Eq. 32 with the sub-steps, zero crossings and breakaway, the tachometer sample) in the
same floating-point operations in the same order, so that both give the same bits (the tests compare
them on every path and strategy). The pure-Python step stays the reference and the nodes' code: numba
costs about 0.5 s to import, more than a node's whole run of arithmetic.

An axis is two float64 arrays: its constants (:func:`drive_constants`, indices ``C_*``) and its state
(:func:`drive_state`, indices ``S_*``). Nothing here imports rclpy.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from cnc_core.dac import dac_step_v

from .drive import AxisDrive

__all__ = ["drive_constants", "drive_state", "drive_step", "encoder_position_mm"]

# Constants of one axis (drive_constants).
C_J, C_B, C_RG, C_H, C_E, C_P, C_G, C_Q, C_E2, C_P2 = range(10)
C_EF, C_PF, C_GF, C_QF, C_E2F, C_P2F, C_FAST, C_TS_POS, C_TS_NEG = range(10, 19)
C_FP = 19  #: the w > 0 branch of Eq. 32: static, 1/Ω1, Coulomb, 1/Ω2 (4 values)
C_FN = 23  #: the w < 0 branch
C_TACH_SIGMA, C_DAC_Q, C_DAC_HALF, C_KA, C_KT, C_ILIM, C_CPR, C_PITCH = range(27, 35)
C_SUBSTEPS, C_EPS, C_TS, C_COUNT = 35, 36, 37, 38
# State of one axis (drive_state).
S_X, S_W, S_FRICTION, S_LOAD, S_NOISE, S_ENABLED, S_FROZEN, S_FROZEN_MM, S_FROZEN_W, S_COUNT = range(10)


def drive_constants(axis: AxisDrive) -> np.ndarray:
    """The constants of ``axis`` as :func:`drive_step` reads them (the values the Python step uses)."""
    c = np.zeros(C_COUNT)
    names = ("_J", "_B", "_rg", "_h", "_E", "_P", "_G", "_Q", "_E2", "_P2")
    names += ("_Ef", "_Pf", "_Gf", "_Qf", "_E2f", "_P2f", "_fast_velocity", "_ts_pos", "_ts_neg")
    for index, name in enumerate(names):
        c[index] = getattr(axis, name)
    c[C_FP : C_FP + 4] = axis._fp
    c[C_FN : C_FN + 4] = axis._fn
    c[C_TACH_SIGMA] = math.sqrt(axis._tach_variance)
    c[C_DAC_Q] = dac_step_v(axis._dac_bits, axis._dac_range_v)
    c[C_DAC_HALF] = 1 << (axis._dac_bits - 1)
    c[C_KA], c[C_KT], c[C_ILIM] = axis._ka, axis._kt, axis._ilim
    c[C_CPR], c[C_PITCH] = axis._enc_cpr, axis._pitch
    c[C_SUBSTEPS], c[C_EPS], c[C_TS] = axis.substeps, axis.stick_velocity_rad_s, axis.sample_period_s
    return c


def drive_state(axis: AxisDrive) -> np.ndarray:
    """The present state of ``axis``: position, velocity, last period's friction and load, the
    tachometer's present noise sample, the amplifier's enable and a frozen sensor's reading."""
    s = np.zeros(S_COUNT)
    s[S_X], s[S_W], s[S_FRICTION], s[S_LOAD] = axis._x, axis._w, axis._friction, axis._load
    s[S_NOISE] = axis._tach_noise
    s[S_ENABLED] = 1.0 if axis.amplifier_enabled else 0.0
    if axis._frozen is not None:
        s[S_FROZEN], s[S_FROZEN_MM], s[S_FROZEN_W] = 1.0, axis._frozen[1], axis._frozen[2]
    return s


@njit(cache=True, inline="always")
def quantise_dac(u_v, q, half):
    """:func:`cnc_core.dac.quantise_dac` with its step ``q`` and ``half = 2**(bits-1)`` given (no NaN)."""
    scaled = u_v / q
    if scaled >= half - 0.5:
        return (half - 1.0) * q
    if scaled < -half:
        return -half * q
    return math.floor(scaled + 0.5) * q


@njit(cache=True, inline="always")
def branch_torque_nm(w, c, at):
    """:func:`cnc_core.friction.branch_torque_nm` of the branch stored at ``c[at:at + 4]``."""
    return c[at] * math.exp(-w * c[at + 1]) - c[at + 2] * math.expm1(-w * c[at + 3])


@njit(cache=True, inline="always")
def _phi12(z):
    if z < 0.1:
        phi1 = 0.0
        phi2 = 0.0
        term = 1.0
        for n in range(30):
            phi1 += term / (n + 1)
            phi2 += term / ((n + 1) * (n + 2))
            term *= -z / (n + 1)
        return phi1, phi2
    em1 = math.expm1(-z)
    return -em1 / z, (z + em1) / (z * z)


@njit(cache=True, inline="always")
def _zoh(J, B, tau):
    """:func:`drive_plant_sim.drive.zoh_coefficients`."""
    z = B * tau / J
    phi1, phi2 = _phi12(z)
    return math.exp(-z), tau * phi1 / J, tau * phi1, tau * tau * phi2 / J


@njit(cache=True, inline="always")
def _zero_crossing_time(c, w0, F):
    h = c[C_H]
    if F == 0.0 or (F > 0.0) == (w0 > 0.0):
        return h
    B = c[C_B]
    t = math.log1p(-B * w0 / F) * c[C_J] / B if B > 0.0 else -w0 * c[C_J] / F
    t = 0.0 if t < 0.0 else t  # Python's max(t, 0.0) and min(..., h), ties and signed zeros included
    return h if h < t else t


@njit(cache=True, inline="always")
def encoder_position_mm(c, s):
    """The encoder's reading (mm) of the state ``s``: a frozen one, or floor(x cpr / pitch) pitch / cpr."""
    if s[S_FROZEN] != 0.0:
        return s[S_FROZEN_MM]
    return math.floor(s[S_X] * c[C_CPR] / c[C_PITCH]) * c[C_PITCH] / c[C_CPR]


@njit(cache=True, inline="always")
def tachometer_rad_s(s):
    """The tachometer's reading (rad/s): a frozen one, or the true velocity plus its noise sample."""
    if s[S_FROZEN] != 0.0:
        return s[S_FROZEN_W]
    return s[S_W] + s[S_NOISE]


@njit(cache=True, inline="always")
def drive_step(c, s, command_v, load_torque_nm, standard_normal):
    """One period of one axis (:meth:`AxisDrive.step`): ``s`` advanced in place; ``standard_normal`` is
    the draw the Python step takes from the plant's generator for the next tachometer sample.

    Per-tick hot path, written out as the Python step is, operation for operation, so that the two can
    be read side by side: that reading, and the tests, keep their bits equal.
    """
    u = quantise_dac(command_v, c[C_DAC_Q], c[C_DAC_HALF])
    i = c[C_KA] * u if s[S_ENABLED] != 0.0 else 0.0
    ilim = c[C_ILIM]
    if i > ilim:
        i = ilim
    elif i < -ilim:
        i = -ilim
    tm = c[C_KT] * i
    load = load_torque_nm
    T = tm - load
    w = s[S_W]
    th = 0.0
    fint = 0.0
    substeps = int(c[C_SUBSTEPS])
    wf = c[C_FAST]
    Ts = c[C_TS]
    if w > wf or w < -wf:
        at = C_FP if w > 0.0 else C_FN
        f0 = branch_torque_nm(w, c, at)
        wm = c[C_E2F] * w + c[C_P2F] * (T - f0)
        f1 = branch_torque_nm(wm, c, at)
        F = T - f1
        wn = c[C_EF] * w + c[C_PF] * F
        if (wn > wf) if w > 0.0 else (wn < -wf):
            th = c[C_GF] * w + c[C_QF] * F
            w = wn
            fint = f1 * Ts
            substeps = 0
    if substeps:
        ts_pos = c[C_TS_POS]
        ts_neg = c[C_TS_NEG]
        h = c[C_H]
        E = c[C_E]
        P = c[C_P]
        G = c[C_G]
        Q = c[C_Q]
        E2 = c[C_E2]
        P2 = c[C_P2]
        eps = c[C_EPS]
        for _ in range(substeps):
            if -eps < w < eps:
                if ts_neg <= T <= ts_pos:
                    w = 0.0
                    fint += T * h
                    continue
                w = 0.0
                sgn = 1.0 if T > 0.0 else -1.0
            else:
                sgn = 1.0 if w > 0.0 else -1.0
            at = C_FP if sgn > 0.0 else C_FN
            f0 = branch_torque_nm(w, c, at)
            wm = E2 * w + P2 * (T - f0)
            if sgn * wm < 0.0:
                wm = 0.0
            f1 = branch_torque_nm(wm, c, at)
            F = T - f1
            wn = E * w + P * F
            if sgn * wn > 0.0:
                th += G * w + Q * F
                w = wn
                fint += f1 * h
                continue
            tstar = _zero_crossing_time(c, w, F)
            _, _, Gt, Qt = _zoh(c[C_J], c[C_B], tstar)
            th += Gt * w + Qt * F
            fint += f1 * tstar
            rest = h - tstar
            w = 0.0
            if ts_neg <= T <= ts_pos:
                fint += T * rest
                continue
            f2 = ts_pos if T > 0.0 else ts_neg
            F2 = T - f2
            _, Pr, _, Qr = _zoh(c[C_J], c[C_B], rest)
            th += Qr * F2
            w = Pr * F2
            fint += f2 * rest
    s[S_W] = w
    s[S_X] += c[C_RG] * th
    s[S_LOAD] = load
    s[S_FRICTION] = fint / Ts
    s[S_NOISE] = c[C_TACH_SIGMA] * standard_normal
