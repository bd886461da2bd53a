"""Mechanistic milling-force model: the cutting disturbance of the paper's machining rows (Section 5.2).

Process of Section 5.2: Al 7075 workpiece, two-flute 25.4 mm carbide end mill, 2 mm axial depth of cut,
14 000 rpm, feed 170 mm/s. The force model is the linear edge-force (mechanistic) model of
Y. Altintas, *Manufacturing Automation* (Cambridge University Press, 2000), Ch. 2 (milling):

* chip thickness of a tooth at immersion angle φ: ``h = c sin φ``, ``c`` = feed per tooth (mm);
* tangential and radial forces of a tooth in cut (``φst <= φ <= φex``)::

      Ft = Ktc a h + Kte a,        Fr = Krc a h + Kre a       (a = axial depth, mm)

* resolved in the feed frame (f = feed direction, n = normal), summed over the teeth in cut::

      Ff = -Ft cos φ - Fr sin φ,   Fn = +Ft sin φ - Fr cos φ

  with φ measured from the +n axis, increasing with the spindle rotation, the cutter turning clockwise
  seen from above (M03) and n = f rotated +90° (to the left of the feed). These are the forces exerted by the
  workpiece on the tool. For a counter-clockwise spindle the geometry is mirrored (n = f rotated -90°).

Axis coordinates are the tool position relative to the workpiece (the paper's toolpath coordinates), so the
force on axis i is ``F_i = Ff f_i + Fn n_i`` and the load torque at that axis' motor is ``T_load = -F_i rg``
(rg in m/rad, ``pitch / 2π``), positive when the force resists positive motion.

Cutting coefficients (defaults, Al 7075-T6 with a carbide end mill, as quoted from Altintas (2000) in the
project brief: Ktc = 796 N/mm², Krc = 168 N/mm², Kte = 27.7 N/mm, Kre = 30.8 N/mm). They were not checked
against the book here; they are plausible: Ktc ≈ 0.8 kN/mm² is the specific cutting energy of aluminium
alloys (0.7–1 J/mm³), Krc/Ktc ≈ 0.2 is typical of positive-rake end mills in aluminium, and edge forces of
a few tens of N/mm are the usual rubbing forces.

Radial immersion is not printed in the paper. The default is **slotting** (full immersion,
φst = 0, φex = π): the circle and diamond of Section 5 are then cut as a 25.4 mm wide groove, and the
revolution-average forces have the closed form (Altintas Eq. 2.11 with φst = 0, φex = π)::

    mean Ff = -N a c Krc / 4 - N a Kre / π,     mean Fn = N a c Ktc / 4 + N a Kte / π

With N = 2, a = 2 mm, c = 170 / (14000/60 · 2) = 0.3643 mm/tooth: mean Ff = -100.4 N (resisting the feed),
mean Fn = +325.3 N, peak tangential force ≈ 635 N (a tooth at φ = 90°). Through rg = 1.5915e-3 m/rad these
are 0.16 / 0.52 N·m mean and ≈ 1 N·m peak: the same order as the friction (2–3.6 N·m) the servo already
rejects, consistent with the paper's observation that the cutting errors are close to the air-cutting ones.

Sampling: the tooth-passing frequency is ``N rpm / 60`` = 466.7 Hz, so the force changes substantially
within one 1 ms servo period (the spindle turns 84° per period). :meth:`CuttingForceModel.axis_forces_n`
returns the force **averaged over the period** ``[t, t + Ts)``, integrated exactly (closed-form
antiderivatives of Ff and Fn over the part of each tooth's swept angle that is inside the immersion),
with the feed velocity held constant over the period. This is the ZOH-equivalent load the drive sees.

Feed per tooth follows the instantaneous feed speed, ``c = |v| / (N rpm / 60)``, so the chip-load part
vanishes at rest; the edge (rubbing) part is ramped in linearly below ``edge_force_ramp_feed_mm_s``
(default 1 mm/s) so that the force goes continuously to zero when the feed stops (then no direction exists).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["CuttingForceModel", "CuttingParameters", "immersion_angles_rad"]

TWO_PI = 2.0 * math.pi


def immersion_angles_rad(
    radial_depth_mm: float, cutter_diameter_mm: float, down_milling: bool
) -> tuple[float, float]:
    """Return (φst, φex) for a radial depth of cut (Altintas 2000, Ch. 2).

    Parameters
    ----------
    radial_depth_mm : float
        Radial width of cut ae, mm (``ae = D`` is slotting).
    cutter_diameter_mm : float
        Cutter diameter D, mm.
    down_milling : bool
        True for down (climb) milling: ``(π - acos(1 - 2 ae/D), π)``; False for up milling:
        ``(0, acos(1 - 2 ae/D))``.

    Returns
    -------
    tuple of float
        Start and exit immersion angles, rad.
    """
    if not 0.0 < radial_depth_mm <= cutter_diameter_mm:
        raise ValueError("radial depth must be in (0, D]")
    sweep = math.acos(1.0 - 2.0 * radial_depth_mm / cutter_diameter_mm)
    return (math.pi - sweep, math.pi) if down_milling else (0.0, sweep)


@dataclass(frozen=True)
class CuttingParameters:
    """Milling process and cutting coefficients (defaults: the machining test of Section 5.2, slotting).

    Attributes
    ----------
    tangential_cutting_coefficient_n_mm2 : float
        Ktc, N/mm² (796).
    radial_cutting_coefficient_n_mm2 : float
        Krc, N/mm² (168).
    tangential_edge_coefficient_n_mm : float
        Kte, N/mm (27.7).
    radial_edge_coefficient_n_mm : float
        Kre, N/mm (30.8).
    axial_depth_mm : float
        Axial depth of cut a, mm (2).
    cutter_diameter_mm : float
        Cutter diameter, mm (25.4; documents the immersion, the force model itself does not use it).
    flutes : int
        Number of teeth N (2).
    spindle_speed_rpm : float
        Spindle speed, rev/min (14 000).
    start_angle_rad, exit_angle_rad : float
        Immersion φst, φex, rad, with ``0 <= φst < φex <= π`` (default 0, π: slotting).
    spindle_clockwise : bool
        True for a clockwise spindle seen from above (M03, the frame of the formulas above).
    initial_tooth_angle_rad : float
        Angle of tooth 0 at t = 0, rad.
    edge_force_ramp_feed_mm_s : float
        Feed speed below which the edge forces are scaled down linearly to 0 at rest, mm/s (1).
    """

    tangential_cutting_coefficient_n_mm2: float = 796.0
    radial_cutting_coefficient_n_mm2: float = 168.0
    tangential_edge_coefficient_n_mm: float = 27.7
    radial_edge_coefficient_n_mm: float = 30.8
    axial_depth_mm: float = 2.0
    cutter_diameter_mm: float = 25.4
    flutes: int = 2
    spindle_speed_rpm: float = 14000.0
    start_angle_rad: float = 0.0
    exit_angle_rad: float = math.pi
    spindle_clockwise: bool = True
    initial_tooth_angle_rad: float = 0.0
    edge_force_ramp_feed_mm_s: float = 1.0

    def __post_init__(self) -> None:
        if not 0.0 <= self.start_angle_rad < self.exit_angle_rad <= math.pi + 1e-12:
            raise ValueError(
                "need 0 <= start_angle_rad < exit_angle_rad <= pi (chip thickness c sin(phi) >= 0)"
            )
        if self.flutes < 1 or self.spindle_speed_rpm <= 0.0 or self.axial_depth_mm < 0.0:
            raise ValueError("flutes >= 1, spindle_speed_rpm > 0 and axial_depth_mm >= 0 are required")
        if self.edge_force_ramp_feed_mm_s < 0.0:
            raise ValueError("edge_force_ramp_feed_mm_s must be >= 0")

    @property
    def spindle_rate_rad_s(self) -> float:
        """Spindle angular speed Ω, rad/s (1466.1 for 14 000 rpm)."""
        return TWO_PI * self.spindle_speed_rpm / 60.0

    @property
    def tooth_passing_frequency_hz(self) -> float:
        """``N rpm / 60``, Hz (466.7)."""
        return self.flutes * self.spindle_speed_rpm / 60.0

    def feed_per_tooth_mm(self, feed_speed_mm_s: float) -> float:
        """Feed per tooth ``c = |v| / (N rpm / 60)``, mm (0.3643 at 170 mm/s)."""
        return abs(feed_speed_mm_s) / self.tooth_passing_frequency_hz


class CuttingForceModel:
    """Period-averaged milling forces on the feed axes for a given feed velocity.

    Parameters
    ----------
    params : CuttingParameters, optional
        Process parameters (defaults: Section 5.2, slotting).
    """

    def __init__(self, params: CuttingParameters | None = None) -> None:
        self.params = params if params is not None else CuttingParameters()
        p = self.params
        self._ktc = p.tangential_cutting_coefficient_n_mm2
        self._krc = p.radial_cutting_coefficient_n_mm2
        self._kte = p.tangential_edge_coefficient_n_mm
        self._kre = p.radial_edge_coefficient_n_mm
        self._omega = p.spindle_rate_rad_s
        self._pitch_angle = TWO_PI / p.flutes

    # ----------------------------------------------------------------- tooth level
    def tooth_forces_n(
        self, phi_rad: float, feed_per_tooth_mm: float, edge_scale: float = 1.0
    ) -> tuple[float, float]:
        """Instantaneous (Ff, Fn) of one tooth at immersion angle ``phi_rad`` (0 outside the immersion), N."""
        p = self.params
        phi = phi_rad % TWO_PI
        if not p.start_angle_rad <= phi <= p.exit_angle_rad:
            return 0.0, 0.0
        a = p.axial_depth_mm
        h = feed_per_tooth_mm * math.sin(phi)
        ft = a * (self._ktc * h + edge_scale * self._kte)
        fr = a * (self._krc * h + edge_scale * self._kre)
        return -ft * math.cos(phi) - fr * math.sin(phi), ft * math.sin(phi) - fr * math.cos(phi)

    def _antiderivative(self, phi: float, c: float, e: float) -> tuple[float, float]:
        """Antiderivatives over φ (per unit axial depth) of Ff and Fn of one tooth in cut."""
        s2 = math.sin(2.0 * phi)
        c2 = math.cos(2.0 * phi)
        gf = 0.25 * c * (self._ktc * c2 - self._krc * (2.0 * phi - s2)) + e * (
            -self._kte * math.sin(phi) + self._kre * math.cos(phi)
        )
        gn = 0.25 * c * (self._ktc * (2.0 * phi - s2) + self._krc * c2) - e * (
            self._kte * math.cos(phi) + self._kre * math.sin(phi)
        )
        return gf, gn

    def _swept_integral(self, phi0: float, sweep: float, c: float, e: float) -> tuple[float, float]:
        """Integral over φ in [phi0, phi0 + sweep] of one tooth's (Ff, Fn), N·rad."""
        p = self.params
        st = p.start_angle_rad
        width = p.exit_angle_rad - st
        beta = (phi0 - st) % TWO_PI  # start, relative to the immersion start, in [0, 2π)
        end = beta + sweep
        sf = 0.0
        sn = 0.0
        k = 0
        while TWO_PI * k <= end:
            lo = max(beta, TWO_PI * k)
            hi = min(end, TWO_PI * k + width)
            if hi > lo:
                f_hi, n_hi = self._antiderivative(st + hi - TWO_PI * k, c, e)
                f_lo, n_lo = self._antiderivative(st + lo - TWO_PI * k, c, e)
                sf += f_hi - f_lo
                sn += n_hi - n_lo
            k += 1
        a = p.axial_depth_mm
        return a * sf, a * sn

    # ----------------------------------------------------------------- feed frame and axes
    def feed_frame_forces_n(
        self, t_s: float, feed_speed_mm_s: float, period_s: float | None = None
    ) -> tuple[float, float]:
        """Cutting force (Ff, Fn) in the feed frame, N: averaged over ``[t, t + period)`` or instantaneous.

        Parameters
        ----------
        t_s : float
            Start time, s (spindle angle ``initial_tooth_angle + Ω t``).
        feed_speed_mm_s : float
            Feed speed |v|, mm/s (held over the period).
        period_s : float or None, optional
            Averaging period, s; None gives the instantaneous force at ``t_s``.

        Returns
        -------
        tuple of float
            (Ff along the feed, Fn along the normal), N, on the tool.
        """
        p = self.params
        speed = abs(feed_speed_mm_s)
        if speed == 0.0:
            return 0.0, 0.0
        c = p.feed_per_tooth_mm(speed)
        ramp = p.edge_force_ramp_feed_mm_s
        e = 1.0 if speed >= ramp else speed / ramp
        phi0 = p.initial_tooth_angle_rad + self._omega * t_s
        ff = 0.0
        fn = 0.0
        if period_s is None:
            for j in range(p.flutes):
                dff, dfn = self.tooth_forces_n(phi0 + j * self._pitch_angle, c, e)
                ff += dff
                fn += dfn
            return ff, fn
        if not period_s > 0.0:
            raise ValueError("period_s must be > 0")
        sweep = self._omega * period_s
        for j in range(p.flutes):
            dff, dfn = self._swept_integral(phi0 + j * self._pitch_angle, sweep, c, e)
            ff += dff
            fn += dfn
        return ff / sweep, fn / sweep

    def axis_forces_n(
        self, t_s: float, feed_velocity_mm_s_xy: tuple[float, float], period_s: float | None = 0.001
    ) -> tuple[float, float]:
        """Cutting force on the two feed axes, N, averaged over ``[t, t + period)`` (or instantaneous).

        Parameters
        ----------
        t_s : float
            Start of the period, s.
        feed_velocity_mm_s_xy : tuple of float
            Tool velocity relative to the workpiece along the two axes, mm/s (held over the period); its
            direction is the feed direction, its magnitude sets the feed per tooth.
        period_s : float or None, optional
            Averaging period, s (default 1 ms, the servo period); None for the instantaneous force.

        Returns
        -------
        tuple of float
            (Fx, Fy), N: force on the tool carrier along each axis. The load torque at an axis motor is
            ``-F rg`` with rg in m/rad.
        """
        vx, vy = float(feed_velocity_mm_s_xy[0]), float(feed_velocity_mm_s_xy[1])
        speed = math.hypot(vx, vy)
        if speed == 0.0:
            return 0.0, 0.0
        fx, fy = vx / speed, vy / speed
        nx, ny = (-fy, fx) if self.params.spindle_clockwise else (fy, -fx)
        ff, fn = self.feed_frame_forces_n(t_s, speed, period_s)
        return ff * fx + fn * nx, ff * fy + fn * ny
