"""Figures of a run: contour error against time (Fig. 3), a ballbar-style magnified path, the diamond's
corners (Fig. 5), and the per-axis tracking errors. All PNG, written with matplotlib's Agg backend."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cnc_interpolator.toolpath import Line

from .engine import RunResult


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _label(result: RunResult) -> str:
    return f"{result.path}, {result.strategy}" + (", cutting" if result.cutting else "")


def _stem(result: RunResult) -> str:
    name = Path(result.path).stem if result.path not in ("circle", "diamond") else result.path
    return f"{name}_{result.strategy.replace('+', '_')}" + ("_cutting" if result.cutting else "")


def plot_contour_error(result: RunResult, directory: Path) -> Path:
    """Fig. 3: signed contour error (µm) against time, encoder and true position."""
    plt = _pyplot()
    rec = result.record
    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.plot(rec.time_s, rec.contour_error_mm * 1e3, lw=0.8, label="encoder")
    ax.plot(rec.time_s, rec.contour_error_true_mm * 1e3, lw=0.6, alpha=0.7, label="true position")
    for k in (result.motion_start_tick, result.motion_end_tick):
        ax.axvline(k * result.sample_period_s, color="grey", lw=0.5, ls="--")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("contour error [µm] (+ outside)")
    ax.set_title(f"Contour error: {_label(result)}")
    ax.grid(True, lw=0.3)
    ax.legend(loc="upper right")
    path = directory / f"contour_error_{_stem(result)}.png"
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def _path_points(result: RunResult, n: int = 2000) -> tuple[np.ndarray, np.ndarray]:
    s = np.linspace(0.0, result.toolpath.length, n)
    return result.toolpath.points_and_tangents_at(s)


def plot_ballbar(result: RunResult, directory: Path, magnification: float | None = None) -> Path:
    """The path with the contour error drawn magnified along the path normal, like a ballbar plot."""
    plt = _pyplot()
    rec = result.record
    motion = slice(result.motion_start_tick, result.motion_end_tick + result.delay_steps + 1)
    pts, tangents = _path_points(result)
    size = float(np.ptp(pts, axis=0).max())
    err = rec.contour_error_mm[motion]
    if magnification is None:
        peak = float(np.max(np.abs(err))) or 1e-3
        magnification = 0.15 * size / peak
    # Displace the closest path point outward by the magnified error.
    from contour_monitor.contour import ContourErrorEstimator

    est = ContourErrorEstimator(result.toolpath)
    shown = []
    for p, e in zip(rec.feedback_position_mm[motion], err, strict=True):
        est.update(p)
        c = est.closest_point
        d = np.asarray(p) - c
        norm = np.hypot(*d)
        direction = d / norm if norm > 0 else np.zeros(2)
        shown.append(c + direction * abs(e) * magnification)
    shown = np.array(shown)
    fig, ax = plt.subplots(figsize=(6, 6))
    ax.plot(pts[:, 0], pts[:, 1], color="grey", lw=1, label="commanded path")
    ax.plot(shown[:, 0], shown[:, 1], lw=0.8, label=f"actual, error ×{magnification:.0f}")
    ax.set_aspect("equal")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_title(f"Contour error magnified: {_label(result)}")
    ax.legend(loc="upper right", fontsize=8)
    path = directory / f"ballbar_{_stem(result)}.png"
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def plot_corners(result: RunResult, directory: Path, half_width_um: float = 60.0) -> Path | None:
    """Fig. 5: the commanded and actual paths near each corner of a polyline path, in µm about the vertex."""
    segments = result.toolpath.segments
    if not all(isinstance(s, Line) for s in segments) or len(segments) < 2:
        return None
    plt = _pyplot()
    vertices = [s.end for s in segments[:-1]] + ([segments[-1].end] if result.toolpath.is_closed else [])
    vertices = vertices[:8]
    fig, axes = plt.subplots(1, len(vertices), figsize=(3.2 * len(vertices), 3.4), squeeze=False)
    rec = result.record
    w = half_width_um * 1e-3
    for ax, v in zip(axes[0], vertices, strict=True):
        v = np.asarray(v)
        for seg in segments:
            a, b = np.asarray(seg.start), np.asarray(seg.end)
            ax.plot(
                (np.array([a[0], b[0]]) - v[0]) * 1e3, (np.array([a[1], b[1]]) - v[1]) * 1e3, color="grey"
            )
        for label, data in (("encoder", rec.feedback_position_mm), ("true", rec.true_position_mm)):
            near = np.all(np.abs(data - v) < 3 * w, axis=1)
            ax.plot((data[near, 0] - v[0]) * 1e3, (data[near, 1] - v[1]) * 1e3, ".", ms=2, label=label)
        ax.set_xlim(-half_width_um, half_width_um)
        ax.set_ylim(-half_width_um, half_width_um)
        ax.set_aspect("equal")
        ax.set_title(f"corner ({v[0]:.1f}, {v[1]:.1f}) mm", fontsize=9)
        ax.set_xlabel("x [µm]")
        ax.grid(True, lw=0.3)
    axes[0][0].set_ylabel("y [µm]")
    axes[0][0].legend(fontsize=7)
    fig.suptitle(f"Corners: {_label(result)}")
    path = directory / f"corners_{_stem(result)}.png"
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def plot_tracking_errors(result: RunResult, directory: Path) -> Path:
    """Per-axis tracking error (µm): reference, aligned for the ZPETC delay, minus encoder position."""
    plt = _pyplot()
    rec = result.record
    fig, axes = plt.subplots(len(result.axes), 1, figsize=(8, 2.4 * len(result.axes)), sharex=True)
    for i, (ax, name) in enumerate(zip(np.atleast_1d(axes), result.axes, strict=True)):
        ax.plot(rec.time_s, rec.tracking_error_mm[:, i] * 1e3, lw=0.8)
        ax.set_ylabel(f"{name} error [µm]")
        ax.grid(True, lw=0.3)
    np.atleast_1d(axes)[-1].set_xlabel("time [s]")
    np.atleast_1d(axes)[0].set_title(f"Tracking errors: {_label(result)}")
    path = directory / f"tracking_error_{_stem(result)}.png"
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def write_run_plots(result: RunResult, directory: Path) -> list[Path]:
    """Every figure that applies to this run."""
    directory.mkdir(parents=True, exist_ok=True)
    paths = [plot_contour_error(result, directory), plot_ballbar(result, directory)]
    corners = plot_corners(result, directory)
    if corners is not None:
        paths.append(corners)
    paths.append(plot_tracking_errors(result, directory))
    return paths
