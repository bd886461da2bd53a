"""The servo's per-tick update compiled with numba: :meth:`AxisController.update` on flat arrays.

:func:`servo_update` does what :meth:`axis_servo.controller.AxisController.update` does (ZPETC, the
reference state generator, the Kalman update of Eq. 3, the control law of Eq. 6, the friction
feedforward of Eq. 33, the DAC and the following-error check), and what it does with the amplifiers
disabled, in the same floating-point operations in the same order: both give the same bits (the tests
compare them on every path and strategy). The pure-Python controller stays the reference and the
servo node's code.

A controller is its constants (:func:`servo_constants`, indices ``C_*``, with the ZPETC's ``b`` and
``a[1:]``), its state (:func:`servo_state`, indices ``S_*``) and three histories: the ZPETC's input
and output and the following-error guard's ring of references. Nothing here imports rclpy.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from cnc_core.dac import dac_step_v

from .controller import AxisController

__all__ = ["ServoArrays", "servo_arrays", "servo_update"]

# Constants (servo_constants).
C_INV_TS_RG = 0
C_F = 1  #: F = (I - K C) A, 9 values row by row
C_G = 10  #: G = (I - K C) B, 3 values
C_K = 13  #: the Kalman gain, 6 values row by row
C_KC = 19  #: Kc, 2 values
C_DAC_Q, C_DAC_HALF, C_DAC_HALF_STEP, C_ZPETC, C_DC, C_FFRIC = range(21, 27)
C_ALPHA, C_DEADBAND, C_VOLTS_TO_TORQUE = 27, 28, 29
C_FP, C_FN = 30, 34  #: the feedforward's friction branches (w > 0, w < 0): static, 1/Ω1, Coulomb, 1/Ω2
C_GUARD, C_GUARD_SLOPE, C_GUARD_AT_REST, C_GUARD_INV_TS, C_DELAY = range(38, 43)
C_COUNT = 43
# State (servo_state).
S_X0, S_X1, S_X2, S_U_KF, S_XR_PREV, S_ENABLED, S_HOLDING, S_HOLD_MM, S_NEWEST = range(9)
S_TRIPPED, S_TRIP_ERROR, S_TRIP_LIMIT, S_TRIP_SPEED = range(9, 13)
S_COUNT = 13
# What one update outputs (out array).
OUT_COMMAND, OUT_E0, OUT_E1, OUT_E2, OUT_COUNT = 0, 1, 2, 3, 4


class ServoArrays(NamedTuple):
    """One controller as :func:`servo_update` takes it."""

    constants: np.ndarray
    zpetc_b: np.ndarray
    zpetc_a: np.ndarray  #: a[1:], the denominator without its leading 1
    state: np.ndarray
    zpetc_input: np.ndarray  #: x_R(k), x_R(k-1), ...
    zpetc_output: np.ndarray  #: x*_R(k-1), x*_R(k-2), ...
    guard_references: np.ndarray  #: the following-error guard's ring (empty without a guard)


def servo_arrays(controller: AxisController) -> ServoArrays:
    """``controller`` (its constants and its present state) as :func:`servo_update` takes it."""
    ctl = controller
    c = np.zeros(C_COUNT)
    c[C_INV_TS_RG] = ctl._inv_ts_rg
    c[C_F : C_F + 9] = ctl._F
    c[C_G : C_G + 3] = ctl._G
    c[C_K : C_K + 6] = ctl._K
    c[C_KC : C_KC + 2] = ctl._kc
    c[C_DAC_Q] = dac_step_v(ctl.dac.bits, ctl.dac.range_v)
    c[C_DAC_HALF] = 1 << (ctl.dac.bits - 1)
    c[C_DAC_HALF_STEP] = ctl._dac_half_step
    strategy = ctl.strategy
    c[C_ZPETC], c[C_DC], c[C_FFRIC] = (
        strategy.zpetc,
        strategy.disturbance_cancellation,
        strategy.friction_feedforward,
    )
    ffric = ctl.friction_feedforward
    if ffric is not None:
        c[C_ALPHA], c[C_DEADBAND] = ffric.alpha, ffric.deadband_rad_s
        c[C_VOLTS_TO_TORQUE] = ffric.volts_to_torque_nm_per_v
        c[C_FP : C_FP + 4] = ffric.friction.branch(1)
        c[C_FN : C_FN + 4] = ffric.friction.branch(-1)
    guard = ctl._guard
    c[C_DELAY] = ctl.delay_steps
    s = np.zeros(S_COUNT)
    s[S_X0 : S_X2 + 1] = ctl._xhat
    s[S_U_KF], s[S_XR_PREV] = ctl._u_kf_prev, ctl._xr_prev
    s[S_ENABLED] = ctl.amplifiers_enabled
    if ctl.hold_mm is not None:
        s[S_HOLDING], s[S_HOLD_MM] = 1.0, ctl.hold_mm
    ring = np.zeros(0)
    if guard is not None:
        c[C_GUARD], c[C_GUARD_SLOPE] = 1.0, guard._slope_per_mm
        c[C_GUARD_AT_REST], c[C_GUARD_INV_TS] = guard.limit_at_rest_mm, guard._inv_ts
        ring = np.array(guard._references, dtype=float)
        s[S_NEWEST] = guard._newest
        if guard.trip is not None:
            trip = guard.trip
            s[S_TRIPPED], s[S_TRIP_ERROR], s[S_TRIP_LIMIT], s[S_TRIP_SPEED] = (
                1.0,
                trip.error_mm,
                trip.limit_mm,
                trip.speed_mm_s,
            )
    return ServoArrays(
        c,
        np.array(ctl._zb, dtype=float),
        np.array(ctl._za, dtype=float),
        s,
        np.array(ctl._zx, dtype=float),
        np.array(ctl._zy, dtype=float),
        ring,
    )


@njit(cache=True, inline="always")
def _kalman_update(c, s, u_v, ym, wm):
    x0 = s[S_X0]
    x1 = s[S_X1]
    x2 = s[S_X2]
    s[S_X0] = c[1] * x0 + c[2] * x1 + c[3] * x2 + c[10] * u_v + c[13] * ym + c[14] * wm
    s[S_X1] = c[4] * x0 + c[5] * x1 + c[6] * x2 + c[11] * u_v + c[15] * ym + c[16] * wm
    s[S_X2] = c[7] * x0 + c[8] * x1 + c[9] * x2 + c[12] * u_v + c[17] * ym + c[18] * wm


@njit(cache=True, inline="always")
def _guard_check(c, s, ring, reference_mm, measured_mm):
    """:meth:`FollowingErrorGuard.check`: True from the tick the error exceeds the limit on."""
    n = ring.shape[0]
    k = (int(s[S_NEWEST]) + 1) % n
    s[S_NEWEST] = k
    ring[k] = reference_mm
    if s[S_TRIPPED] != 0.0:
        return True
    d = int(c[C_DELAY])
    aligned = ring[(k - d + n) % n]
    error = aligned - measured_mm
    step = aligned - ring[(k - d - 1 + n) % n]
    if step < 0.0:
        step = -step
    limit = c[C_GUARD_SLOPE] * step
    if limit < c[C_GUARD_AT_REST]:
        limit = c[C_GUARD_AT_REST]
    if error > limit or -error > limit:
        s[S_TRIPPED] = 1.0
        s[S_TRIP_ERROR] = error
        s[S_TRIP_LIMIT] = limit
        s[S_TRIP_SPEED] = step * c[C_GUARD_INV_TS]
        return True
    return False


@njit(cache=True, inline="always")
def servo_update(c, zb, za, s, zx, zy, ring, reference_mm, ym, wm, out):
    """One servo tick (:meth:`AxisController.update`): ``out`` gets u(k) (V) and x^, w^, d^; returns
    False when the requested command is NaN (the Python controller's DAC raises then).

    Per-tick hot path, written out as the Python update is, operation for operation: a helper per step
    would be as fast compiled, but the one-to-one reading against the reference is what keeps the bits.
    """
    if s[S_ENABLED] == 0.0:
        _kalman_update(c, s, 0.0, ym, wm)
        s[S_U_KF] = 0.0
        zx[:] = ym
        zy[:] = ym
        s[S_XR_PREV] = ym
        s[S_HOLDING] = 1.0
        s[S_HOLD_MM] = ym
        out[OUT_COMMAND] = 0.0
        out[OUT_E0] = s[S_X0]
        out[OUT_E1] = s[S_X1]
        out[OUT_E2] = s[S_X2]
        return True
    if s[S_HOLDING] != 0.0:
        reference_mm = s[S_HOLD_MM]
    if c[C_ZPETC] != 0.0:
        for j in range(zx.shape[0] - 1, 0, -1):
            zx[j] = zx[j - 1]
        zx[0] = reference_mm
        xr = 0.0
        for j in range(zb.shape[0]):
            xr += zb[j] * zx[j]
        for j in range(za.shape[0]):
            xr -= za[j] * zy[j]
        if zy.shape[0]:
            for j in range(zy.shape[0] - 1, 0, -1):
                zy[j] = zy[j - 1]
            zy[0] = xr
    else:
        xr = reference_mm
        zx[:] = reference_mm
        zy[:] = reference_mm
    wr = (xr - s[S_XR_PREV]) * c[C_INV_TS_RG]
    s[S_XR_PREV] = xr
    _kalman_update(c, s, s[S_U_KF], ym, wm)
    e0 = s[S_X0]
    e1 = s[S_X1]
    e2 = s[S_X2]
    u_ppc = c[C_KC] * (xr - e0) + c[C_KC + 1] * (wr - e1)
    if c[C_DC] != 0.0:
        u_ppc += e2
    u_fc = 0.0
    if c[C_FFRIC] != 0.0:
        at = -1
        if wr > c[C_DEADBAND]:
            at = C_FP
        elif wr < -c[C_DEADBAND]:
            at = C_FN
        if at >= 0:
            torque = c[at] * math.exp(-wr * c[at + 1]) - c[at + 2] * math.expm1(-wr * c[at + 3])
            u_fc = c[C_ALPHA] * torque / c[C_VOLTS_TO_TORQUE]
    requested = u_ppc + u_fc
    if math.isnan(requested):
        return False
    q = c[C_DAC_Q]
    half = c[C_DAC_HALF]
    scaled = requested / q
    if scaled >= half - 0.5:
        command = (half - 1.0) * q
    elif scaled < -half:
        command = -half * q
    else:
        command = math.floor(scaled + 0.5) * q
    s[S_U_KF] = (command - u_fc) if abs(command - requested) > c[C_DAC_HALF_STEP] else u_ppc
    if c[C_GUARD] != 0.0 and _guard_check(c, s, ring, reference_mm, ym):
        command = 0.0
        s[S_U_KF] = 0.0
    out[OUT_COMMAND] = command
    out[OUT_E0] = e0
    out[OUT_E1] = e1
    out[OUT_E2] = e2
    return True
