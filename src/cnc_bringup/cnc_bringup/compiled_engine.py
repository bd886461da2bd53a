"""The engine's tick loop compiled with numba: the servos and the plant of :meth:`Engine.run` in one
compiled function, for sweeps and long programs.

:func:`run_compiled` steps the same machine :class:`cnc_bringup.engine.Engine` builds, in the lockstep
order of design.md, through :func:`axis_servo.kernels.servo_update` and
:func:`drive_plant_sim.kernels.drive_step`, and hands its per-tick signals to the same report
(:meth:`RunSetup.evaluate`). Its signals equal the Python loop's bit for bit (``tests/test_kernels.py``
on every path and strategy): same operations in the same order, and the tachometer's draws taken from
the plant's own generator in one call (NumPy's ``standard_normal(n)`` gives the n values that n calls
of ``standard_normal()`` give).

Without the cutting-force model only: the milling model of Section 5.2 is not compiled, and
:meth:`Engine.compiled_unsupported` says so; such a run goes through the Python loop.

The first call of a process loads the compiled code from numba's cache on disk (about 0.6 s); the
first call after a change of the kernels compiles them (12-18 s here, README "Speed").
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
from numba import njit

from axis_servo import kernels as servo_kernels
from axis_servo.following_error import FollowingErrorTrip, trip_report
from drive_plant_sim import kernels as drive_kernels

from .engine import Engine, RunResult

__all__ = ["run_compiled"]

#: The loop's outcome codes.
_DONE, _NAN_COMMAND = 0, 1


def _discard_stale_loop_cache() -> None:
    """Drop the loop's cached machine code when a kernel it calls has changed since it was compiled.

    numba keys a function's cache on its own file: the loop's code, which has the plant's and servo's
    kernels compiled into it, would outlive a change of theirs. The digest of the three files is kept
    beside the cache; a different one discards the loop's entries, and the next call compiles it again.
    """
    sources = (Path(servo_kernels.__file__), Path(drive_kernels.__file__), Path(__file__))
    digest = hashlib.sha256(b"".join(p.read_bytes() for p in sources)).hexdigest()
    cache_dir = Path(_run_ticks._cache._cache_path)
    stamp = cache_dir / "compiled_engine.kernels.sha256"
    try:
        if stamp.is_file() and stamp.read_text() == digest:
            return
        for entry in cache_dir.glob("compiled_engine._run_ticks-*"):
            entry.unlink()
        stamp.write_text(digest)
    except OSError:
        pass  # a cache numba cannot write either: every process compiles the loop, nothing stale
    # The dispatcher may hold what it loaded already; start it afresh.
    _run_ticks._cache.flush()


@njit(cache=True)
def _run_ticks(
    refs, drive_c, drive_s, noise, servo_c, zb, za, servo_s, zx, zy, rings, freeze_tick, signals, fault
):
    """Ticks 0 ... n-1: per axis the servo's update from the reference and feedback of tick k, the
    first following-error trip (every amplifier off before u(k) is applied), then the plant's period.

    ``fault`` gets (tick, axis index) of the first trip, -1 without one. Returns the outcome code and
    the tick it ended at (n when done)."""
    n, axes = refs.shape
    out = np.zeros(servo_kernels.OUT_COUNT)
    commands = np.zeros(axes)
    for k in range(n):
        for i in range(axes):
            c = drive_c[i]
            s = drive_s[i]
            xm_m = drive_kernels.encoder_position_mm(c, s) * 1e-3
            wm = drive_kernels.tachometer_rad_s(s)
            ok = servo_kernels.servo_update(
                servo_c[i], zb[i], za[i], servo_s[i], zx[i], zy[i], rings[i], refs[k, i], xm_m * 1e3, wm, out
            )
            if not ok:
                return _NAN_COMMAND, k
            commands[i] = out[servo_kernels.OUT_COMMAND]
            row = signals[k, i]
            row[0] = xm_m
            row[1] = wm
            row[2] = s[drive_kernels.S_X] * 1e-3
            row[3] = s[drive_kernels.S_W]
            row[4] = s[drive_kernels.S_FRICTION] + s[drive_kernels.S_LOAD]
            row[5] = out[servo_kernels.OUT_COMMAND]
            row[6] = out[servo_kernels.OUT_E0]
            row[7] = out[servo_kernels.OUT_E1]
            row[8] = out[servo_kernels.OUT_E2]
        if fault[0] < 0:
            for i in range(axes):
                if servo_s[i][servo_kernels.S_TRIPPED] != 0.0:
                    fault[0] = k
                    fault[1] = i
                    for j in range(axes):
                        drive_s[j][drive_kernels.S_ENABLED] = 0.0
                        servo_s[j][servo_kernels.S_ENABLED] = 0.0
                    break
        for i in range(axes):
            drive_kernels.drive_step(drive_c[i], drive_s[i], commands[i], 0.0, noise[k, i])
        if k + 1 == freeze_tick:
            for i in range(axes):
                s = drive_s[i]
                s[drive_kernels.S_FROZEN_MM] = drive_kernels.encoder_position_mm(drive_c[i], s)
                s[drive_kernels.S_FROZEN_W] = drive_kernels.tachometer_rad_s(s)
                s[drive_kernels.S_FROZEN] = 1.0
    return _DONE, n


_discard_stale_loop_cache()


def _machine_arrays(engine: Engine) -> tuple:
    """The arguments of :func:`_run_ticks` for ``engine`` but the signals and the fault, with the servos'
    states (the loop advances them in place; a trip's figures are read from them)."""
    axes = engine.axes
    n = engine.plan.ticks
    refs = (np.asarray(engine.interpolator.position_mm, dtype=float) * 1e-3) * 1e3
    drives = [engine.plant[a] for a in axes]
    # Step k draws each axis' next tachometer sample in stepping order, as the Python plant does.
    noise = engine.plant.rng.standard_normal((n, len(axes)))
    servos = [servo_kernels.servo_arrays(engine.controllers[a]) for a in axes]
    if len({(len(s.zpetc_b), len(s.zpetc_a), len(s.guard_references)) for s in servos}) != 1:
        # One array per history for all axes; padding a shorter one would change its sums.
        raise ValueError("the compiled engine needs every axis' ZPETC and guard history of one length")
    servo_state = np.stack([s.state for s in servos])
    arguments = (
        np.ascontiguousarray(refs),
        np.stack([drive_kernels.drive_constants(d) for d in drives]),
        np.stack([drive_kernels.drive_state(d) for d in drives]),
        noise,
        np.stack([s.constants for s in servos]),
        np.stack([s.zpetc_b for s in servos]),
        np.stack([s.zpetc_a for s in servos]),
        servo_state,
        np.stack([s.zpetc_input for s in servos]),
        np.stack([s.zpetc_output for s in servos]),
        np.stack([s.guard_references for s in servos]),
        int(engine.plant.feedback_frozen_from_tick),
    )
    return arguments, servo_state


def run_compiled(engine: Engine) -> RunResult:
    """Run ``engine``'s program through the compiled loop; the result :meth:`Engine.run` gives.

    Raises
    ------
    ValueError
        When :meth:`Engine.compiled_unsupported` refuses the run, or a command became NaN (as the Python DAC).
    """
    why = engine.compiled_unsupported()
    if why is not None:
        raise ValueError(f"the compiled engine cannot run this: {why}")
    n = engine.plan.ticks
    arguments, servo_state = _machine_arrays(engine)
    refs = arguments[0]
    signals = np.empty((n, len(engine.axes), 9))
    fault = np.array([-1, -1], dtype=np.int64)
    code, tick = _run_ticks(*arguments, signals, fault)
    del arguments  # the tachometer's draws and the machine's arrays: not kept through the report
    if code == _NAN_COMMAND:
        raise ValueError(f"DAC command is NaN (tick {tick})")
    report = None
    if fault[0] >= 0:
        s = servo_state[fault[1]]
        trip = FollowingErrorTrip(
            float(s[servo_kernels.S_TRIP_ERROR]),
            float(s[servo_kernels.S_TRIP_LIMIT]),
            float(s[servo_kernels.S_TRIP_SPEED]),
        )
        report = trip_report(engine.axes[fault[1]], int(fault[0]), trip)
    return engine.evaluate_signals(refs, signals, report, compiled=True)
