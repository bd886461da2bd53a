"""The axis servo at run time: Kalman update (Eq. 3), control law (Eqs. 6/17), ZPETC, friction feedforward.

One :class:`AxisController` per axis. Per tick k, :meth:`AxisController.update` takes the interpolator's
reference x_R(k) and the measurements xm(k), wm(k), and returns the command u(k) in volts as the DAC
will output it. In the paper's order (Fig. 1):

1. ZPETC: x*_R(k) = z^-d Gzpetc(z) x_R(k), the causal form of Eq. 29; it lags x_R by d = preview_steps on
   every axis alike (d = 0 with the ZPETC off).
2. Reference state generator (Eq. 23): xr = x*_R(k), wr = (x*_R(k) - x*_R(k-1)) / (Ts rg).
3. Kalman update (Eq. 3): [x^ w^ d^](k) = (I - Kobs C)(A x^(k-1) + B u_kf(k-1)) + Kobs [xm wm](k).
4. Control law (Eq. 6): u_ppc = Kc ([xr wr] - [x^ w^]) + d^ (the d^ term only with disturbance
   cancellation).
5. Friction feedforward (Eq. 33): u_fc = α/(Ka Kt) [T±stat e^{-wr/Ω1±} + T±coul (1 - e^{-wr/Ω2±})] for
   |wr| > Ωr, else 0. u = u_ppc + u_fc, then DAC quantisation and saturation.

The Kalman filter is fed u_ppc, not u (Section 4), so that d^ estimates only what the feedforward left.
When the DAC saturates, the filter is fed the saturated command minus u_fc: the voltage the amplifier
really received, less the feedforward part, so that d^ does not wind up during saturation.

The arithmetic is written out on Python floats: a tick costs a few microseconds, which matters for an
emulator that must run many times faster than real time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cnc_core.dac import quantise_dac
from cnc_core.friction import FrictionParameters, branch_friction_nm
from cnc_core.strategy import ControlStrategy

from .design import ServoDesign
from .following_error import FollowingErrorGuard, FollowingErrorTrip


@dataclass(frozen=True)
class FrictionFeedforward:
    """Eq. 33: the controller's friction model and its tuning.

    Parameters
    ----------
    friction
        Eq. 32 parameters as identified (the controller's model, not necessarily the plant's truth).
    alpha
        α, the share of the model fed forward (0.6 / 0.7 for x / y in the paper).
    deadband_rad_s
        Ωr: no compensation while |wr| ≤ Ωr.
    volts_to_torque_nm_per_v
        Ka·Kt.
    """

    friction: FrictionParameters
    alpha: float
    deadband_rad_s: float
    volts_to_torque_nm_per_v: float

    def command_v(self, reference_velocity_rad_s: float) -> float:
        """u_fc (V) for a reference motor velocity wr (rad/s)."""
        wr = reference_velocity_rad_s
        if wr > self.deadband_rad_s:
            torque = branch_friction_nm(1, wr, self.friction)
        elif wr < -self.deadband_rad_s:
            torque = branch_friction_nm(-1, wr, self.friction)
        else:
            return 0.0
        return self.alpha * torque / self.volts_to_torque_nm_per_v


@dataclass(frozen=True)
class DacSettings:
    """The servo board's DAC: resolution and range (±V)."""

    bits: int = 16
    range_v: float = 10.0


@dataclass(slots=True)
class ControllerOutput:
    """What one tick computed (all in the paper's units)."""

    command_v: float  #: u after DAC quantisation and saturation (V)
    ppc_command_v: float  #: u_ppc (V)
    friction_command_v: float  #: u_fc (V)
    reference_velocity_rad_s: float  #: wr (rad/s)
    estimated_position_mm: float  #: x^ (mm)
    estimated_velocity_rad_s: float  #: w^ (rad/s)
    estimated_disturbance_v: float  #: d^ (V)


class AxisController:
    """Run-time servo of one axis.

    Parameters
    ----------
    design
        The axis design (gains, ZPETC) from :func:`axis_servo.design.design_servo`.
    strategy
        Which components are on. Can be changed between ticks with :meth:`set_strategy`.
    friction_feedforward
        The Eq. 33 model; required when the strategy uses FFRIC.
    dac
        DAC resolution and range.
    following_error
        The following-error guard (:mod:`axis_servo.following_error`); None: no protection. Once it
        trips, every command is 0 V until :meth:`reset`.

    Notes
    -----
    Amplifiers disabled (:meth:`set_amplifiers_enabled`: the plant's e-stop, a trip of any axis, its
    lifecycle's deactivate): the amplifier applied nothing, so the Kalman filter is fed 0 V, not the
    command it ignored (d^ then estimates what stops the coasting axis instead of winding up); the
    command is 0 V, the following error is not checked (as LinuxCNC's, whose commanded position follows
    the feedback while the machine is off) and the reference follows the encoder. Enabled again, the
    axis holds where it stopped: the program it was following is over (a new run starts it again), and
    the interpolator's references, sent up to the lookahead ahead, are not taken any more.
    """

    def __init__(
        self,
        design: ServoDesign,
        strategy: ControlStrategy,
        friction_feedforward: FrictionFeedforward | None = None,
        dac: DacSettings | None = None,
        following_error: FollowingErrorGuard | None = None,
    ) -> None:
        self.design = design
        self._guard = following_error
        self.dac = dac or DacSettings()
        self._ffric = friction_feedforward
        Ts = design.settings.sample_period_s
        self._inv_ts_rg = 1.0 / (Ts * design.parameters.transmission_mm_per_rad)
        K = design.kalman_gain
        IKC = np.eye(3) - K @ design.model.C
        self._F = [float(v) for v in (IKC @ design.model.A).ravel()]
        self._G = [float(v) for v in (IKC @ design.model.B).ravel()]
        self._K = [float(v) for v in K.ravel()]
        self._kc = (float(design.feedback_gain[0, 0]), float(design.feedback_gain[0, 1]))
        b, a = design.zpetc.causal_coefficients()
        self._zb = [float(v) for v in b]
        self._za = [float(v) for v in a[1:]]
        # Anything beyond half a step (with margin for rounding) off the request is saturation.
        self._dac_half_step = 0.5 * 2.0 * self.dac.range_v / 2**self.dac.bits * 1.000001
        self.strategy = strategy
        self.set_strategy(strategy)
        self.reset(0.0)

    @property
    def delay_steps(self) -> int:
        """Samples by which x*_R lags the interpolator's reference (the ZPETC's causal delay, or 0)."""
        return self._delay_steps

    def set_strategy(self, strategy: ControlStrategy) -> None:
        """Switch components on or off. Switching the ZPETC restarts its filter from the current reference."""
        if strategy.friction_feedforward and self._ffric is None:
            raise ValueError("friction feedforward needs a FrictionFeedforward model")
        zpetc_changed = strategy.zpetc != self.strategy.zpetc
        self.strategy = strategy
        self._delay_steps = self.design.zpetc.preview_steps if strategy.zpetc else 0
        if zpetc_changed and hasattr(self, "_zx"):
            self._reset_reference(self._zx[0])

    @property
    def friction_feedforward(self) -> FrictionFeedforward | None:
        """The Eq. 33 model in use."""
        return self._ffric

    def set_friction_feedforward(self, model: FrictionFeedforward) -> None:
        """Replace the Eq. 33 model (for example a new α)."""
        self._ffric = model

    def _reset_reference(self, position_mm: float) -> None:
        # At rest the ZPETC's input and output histories both equal the reference (its DC gain is 1).
        self._zx = [position_mm] * len(self._zb)
        self._zy = [position_mm] * len(self._za)
        self._xr_prev = position_mm

    @property
    def following_error_trip(self) -> FollowingErrorTrip | None:
        """The following-error trip (None while the axis follows, or without a guard)."""
        return None if self._guard is None else self._guard.trip

    def reset(self, position_mm: float, velocity_rad_s: float = 0.0) -> None:
        """Start at rest at ``position_mm``: estimator, ZPETC, reference history, following-error guard;
        the amplifiers enabled."""
        if self._guard is not None:
            self._guard.reset(position_mm)
        self._xhat = (position_mm, velocity_rad_s, 0.0)
        self._u_kf_prev = 0.0
        self._reset_reference(position_mm)
        self.last: ControllerOutput | None = None
        self.amplifiers_enabled = True
        #: Where the axis holds once its amplifiers were disabled (mm); None while it follows the program.
        self.hold_mm: float | None = None

    def set_amplifiers_enabled(self, enabled: bool) -> None:
        """What the amplifiers do from the tick the last :meth:`update` was for: apply its command
        (True) or nothing (False). Called between two updates, when the plant changes them."""
        enabled = bool(enabled)
        guard = self._guard
        if enabled and self.hold_mm is not None and guard is not None and guard.trip is None:
            guard.reset(self.hold_mm)  # no error left from the coasting
        self.amplifiers_enabled = enabled

    def update(
        self, reference_mm: float, measured_position_mm: float, measured_velocity_rad_s: float
    ) -> ControllerOutput:
        """One servo tick; returns u(k) and the intermediate signals."""
        if not self.amplifiers_enabled:
            return self._update_disabled(measured_position_mm, measured_velocity_rad_s)
        if self.hold_mm is not None:
            reference_mm = self.hold_mm
        # 1. ZPETC (causal form, direct form I): shift the histories, newest first.
        if self.strategy.zpetc:
            zx = self._zx
            zx[1:] = zx[:-1]
            zx[0] = reference_mm
            zy = self._zy
            xr = 0.0
            for b, x in zip(self._zb, zx):  # noqa: B905 - equal lengths by construction
                xr += b * x
            for a, y in zip(self._za, zy):  # noqa: B905
                xr -= a * y
            if zy:
                zy[1:] = zy[:-1]
                zy[0] = xr
        else:
            xr = reference_mm
            self._zx = [reference_mm] * len(self._zb)
            self._zy = [reference_mm] * len(self._za)
        # 2. Reference state generator.
        wr = (xr - self._xr_prev) * self._inv_ts_rg
        self._xr_prev = xr
        # 3. Kalman update, Eq. 3: x^(k) = F x^(k-1) + G u(k-1) + K y(k).
        ym = measured_position_mm
        e0, e1, e2 = self._kalman_update(self._u_kf_prev, ym, measured_velocity_rad_s)
        # 4. Control law, Eq. 6.
        u_ppc = self._kc[0] * (xr - e0) + self._kc[1] * (wr - e1)
        if self.strategy.disturbance_cancellation:
            u_ppc += e2
        # 5. Friction feedforward, Eq. 33.
        u_fc = self._ffric.command_v(wr) if self.strategy.friction_feedforward else 0.0
        requested = u_ppc + u_fc
        command = quantise_dac(requested, self.dac.bits, self.dac.range_v)
        # The estimator gets the voltage the amplifier really received, less the feedforward: u_ppc unless
        # the DAC saturated (quantisation alone is the input noise Rũ the filter was designed for).
        self._u_kf_prev = (command - u_fc) if abs(command - requested) > self._dac_half_step else u_ppc
        guard = self._guard
        if guard is not None and guard.check(reference_mm, ym, self._delay_steps):
            # Tripped (now or before): 0 V, which the amplifier, disabled, would not apply anyway.
            command = 0.0
            self._u_kf_prev = 0.0
        out = ControllerOutput(command, u_ppc, u_fc, wr, e0, e1, e2)
        self.last = out
        return out

    def _kalman_update(self, u_v: float, ym: float, wm: float) -> tuple[float, float, float]:
        """Eq. 3 with the input ``u_v`` of the tick that ended: the new estimate (x^, w^, d^)."""
        F0, F1, F2, F3, F4, F5, F6, F7, F8 = self._F
        G0, G1, G2 = self._G
        K0, K1, K2, K3, K4, K5 = self._K
        x0, x1, x2 = self._xhat
        self._xhat = (
            F0 * x0 + F1 * x1 + F2 * x2 + G0 * u_v + K0 * ym + K1 * wm,
            F3 * x0 + F4 * x1 + F5 * x2 + G1 * u_v + K2 * ym + K3 * wm,
            F6 * x0 + F7 * x1 + F8 * x2 + G2 * u_v + K4 * ym + K5 * wm,
        )
        return self._xhat

    def _update_disabled(self, ym: float, wm: float) -> ControllerOutput:
        """A tick with the amplifiers off (see the class notes): 0 V, the filter fed what was applied."""
        # u(k-1) went to a disabled amplifier when it was told off before that tick was applied.
        e0, e1, e2 = self._kalman_update(0.0, ym, wm)
        self._u_kf_prev = 0.0
        self._reset_reference(ym)
        self.hold_mm = ym
        out = ControllerOutput(0.0, 0.0, 0.0, 0.0, e0, e1, e2)
        self.last = out
        return out
