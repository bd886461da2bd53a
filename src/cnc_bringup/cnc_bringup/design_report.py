"""`cnc design`: the servo design of one axis as a report, a JSON object, and the Bode plots of Fig. 2."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from axis_servo.design import ServoDesign
from axis_servo.frequency_response import discrete_response
from axis_servo.kalman import pole_natural_frequency_damping


def _complex_list(values: np.ndarray) -> list[list[float]]:
    return [[float(np.real(v)), float(np.imag(v))] for v in values]


def design_summary(design: ServoDesign, axis: str) -> dict[str, Any]:
    """The JSON object of `cnc design --json` (keys documented in the README)."""
    f = design.frequency
    Ts = design.settings.sample_period_s
    return {
        "axis": axis,
        "sample_period_s": Ts,
        "A": design.model.A.tolist(),
        "B": design.model.B.tolist(),
        "C": design.model.C.tolist(),
        "W": design.model.W.tolist(),
        "V": design.model.V.tolist(),
        "kalman_gain": design.kalman_gain.tolist(),
        "kalman_iterations": design.kalman.iterations,
        "observer_poles": _complex_list(design.kalman.observer_poles),
        "observer_pole_frequency_damping": [
            list(pole_natural_frequency_damping(p, Ts)) for p in design.kalman.observer_poles
        ],
        "control_poles": _complex_list(design.control_poles),
        "feedback_gain": design.feedback_gain.tolist(),
        "g11": {
            "zeros": _complex_list(design.g11.zeros),
            "poles": _complex_list(design.g11.poles),
            "gain": design.g11.gain,
        },
        "g11_minimal": {
            "zeros": _complex_list(design.g11_minimal.zeros),
            "poles": _complex_list(design.g11_minimal.poles),
            "gain": design.g11_minimal.gain,
        },
        "zpetc": {
            "gain": design.zpetc.gain,
            "numerator": design.zpetc.numerator.tolist(),
            "denominator": design.zpetc.denominator.tolist(),
            "preview_steps": design.zpetc.preview_steps,
            "cancelled_zeros": _complex_list(design.zpetc.cancelled_zeros),
            "uncancelled_zeros": _complex_list(design.zpetc.uncancelled_zeros),
        },
        "tracking_bandwidth_hz": {"ppc": f.tracking_bandwidth_ppc_hz, "zpetc": f.tracking_bandwidth_zpetc_hz},
        "tracking_resonance_hz": f.tracking_resonance.frequency_hz,
        "tracking_resonance_gain": f.tracking_resonance.value,
        "disturbance_um_per_nm": {
            "ppc": {
                "dc": f.disturbance_dc_ppc_um_per_nm,
                "peak": f.disturbance_peak_ppc.value,
                "peak_hz": f.disturbance_peak_ppc.frequency_hz,
            },
            "ppc_dc": {
                "dc": f.disturbance_dc_ppc_dc_um_per_nm,
                "peak": f.disturbance_peak_ppc_dc.value,
                "peak_hz": f.disturbance_peak_ppc_dc.frequency_hz,
            },
        },
    }


def _matrix(rows: list[list[float]], fmt: str = "{:12.6f}") -> str:
    return "\n".join("    [" + " ".join(fmt.format(v) for v in row) + " ]" for row in rows)


def _poles(values: list[list[float]]) -> str:
    return ", ".join(f"{re:.4f}{im:+.4f}j" if abs(im) > 1e-9 else f"{re:.4f}" for re, im in values)


def _poly(coefficients: list[float]) -> str:
    return "[" + ", ".join(f"{c:.6g}" for c in coefficients) + "]"


def format_report(s: dict[str, Any], config_path: str) -> str:
    """Human-readable report with the paper's equation numbers."""
    d = s["disturbance_um_per_nm"]
    lines = [
        f"Servo design, axis {s['axis']}  (config {config_path}, Ts = {s['sample_period_s'] * 1e3:g} ms)",
        "",
        "Augmented axis model (Eq. 2), x [mm], w [rad/s], d [V]:",
        "  A =",
        _matrix(s["A"]),
        "  B^T = " + " ".join(f"{v[0]:.6f}" for v in s["B"]),
        "",
        f"Steady-state Kalman gain, filter form (Eqs. 4-5), {s['kalman_iterations']} iterations:",
        "  Kobs =",
        _matrix(s["kalman_gain"]),
        "  observer poles: " + _poles(s["observer_poles"]),
        "  natural frequency / damping: "
        + ", ".join(f"{fn:.2f} Hz @ {z:.2f}" for fn, z in s["observer_pole_frequency_damping"]),
        "",
        "Pole placement (Eqs. 7-13):",
        "  desired poles: " + _poles(s["control_poles"]),
        "  Kc = [" + " ".join(f"{v:.4f}" for v in s["feedback_gain"][0]) + "]",
        "",
        "Tracking transfer function G11 (Table 1):",
        "  zeros: " + _poles(s["g11"]["zeros"]),
        "  poles: " + _poles(s["g11"]["poles"]),
        f"  gain:  {s['g11']['gain']:.4f}",
        "  minimal realisation: zeros "
        + _poles(s["g11_minimal"]["zeros"])
        + "; poles "
        + _poles(s["g11_minimal"]["poles"]),
        "",
        "ZPETC (Eqs. 29-31):",
        f"  gain {s['zpetc']['gain']:.4f}, preview {s['zpetc']['preview_steps']} samples",
        "  numerator   " + _poly(s["zpetc"]["numerator"]),
        "  denominator " + _poly(s["zpetc"]["denominator"]),
        "  cancelled zeros (B+): " + _poles(s["zpetc"]["cancelled_zeros"]),
        "  uncancelled zeros (B-): " + _poles(s["zpetc"]["uncancelled_zeros"]),
        "",
        "Frequency response (Section 3.3):",
        f"  tracking bandwidth: {s['tracking_bandwidth_hz']['ppc']:.1f} Hz (PPC), "
        f"{s['tracking_bandwidth_hz']['zpetc']:.1f} Hz (ZPETC+PPC+DC)",
        f"  tracking resonance: {s['tracking_resonance_hz']:.1f} Hz, gain {s['tracking_resonance_gain']:.3f}",
        f"  disturbance, PPC:    {d['ppc']['dc']:.2f} µm/N·m at DC, peak {d['ppc']['peak']:.2f} at "
        f"{d['ppc']['peak_hz']:.1f} Hz",
        f"  disturbance, PPC+DC: {d['ppc_dc']['dc']:.2f} µm/N·m at DC, peak {d['ppc_dc']['peak']:.2f} at "
        f"{d['ppc_dc']['peak_hz']:.1f} Hz",
    ]
    return "\n".join(lines)


def write_bode_plots(design: ServoDesign, axis: str, directory: Path) -> list[Path]:
    """Fig. 2 (a) tracking and (b) disturbance responses, all strategies overlaid, as PNG files."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    directory.mkdir(parents=True, exist_ok=True)
    nyquist = 0.5 / design.settings.sample_period_s
    f = np.logspace(0.0, np.log10(0.98 * nyquist), 2000)
    g_ppc = design.tracking_response(f, with_zpetc=False)
    g_zp = design.tracking_response(f, with_zpetc=True)
    g_ppc_only = discrete_response(design.closed_loop_ppc[0, 0], f)
    written = []

    fig, (ax_mag, ax_ph) = plt.subplots(2, 1, sharex=True, figsize=(7, 6))
    for g, label, style in ((g_ppc_only, "PPC", "-"), (g_ppc, "PPC+DC", "--"), (g_zp, "ZPETC+PPC+DC", "-")):
        ax_mag.semilogx(f, 20 * np.log10(np.abs(g)), style, label=label)
        ax_ph.semilogx(f, np.degrees(np.unwrap(np.angle(g))), style, label=label)
    ax_mag.axhline(-3, color="grey", lw=0.5)
    ax_mag.set_ylim(-30.0, 6.0)
    ax_mag.set_ylabel("|G11| [dB]")
    ax_ph.set_ylabel("phase [deg]")
    ax_ph.set_xlabel("frequency [Hz]")
    ax_mag.set_title(f"Fig. 2(a): tracking transfer function, axis {axis}")
    ax_mag.legend()
    for a in (ax_mag, ax_ph):
        a.grid(True, which="both", lw=0.3)
    path = directory / f"fig2a_tracking_{axis}.png"
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    written.append(path)

    fig, ax = plt.subplots(figsize=(7, 4))
    ax.semilogx(f, design.disturbance_response_um_per_nm(f, disturbance_cancellation=False), label="PPC")
    ax.semilogx(f, design.disturbance_response_um_per_nm(f, disturbance_cancellation=True), label="PPC+DC")
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("|G12| [µm / N·m]")
    ax.set_title(f"Fig. 2(b): disturbance transfer function, axis {axis}")
    ax.grid(True, which="both", lw=0.3)
    ax.legend()
    path = directory / f"fig2b_disturbance_{axis}.png"
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    written.append(path)
    return written
