"""Drive iteration (pure, SI units): correct a drive by the error the table measured when it
played it, through the identified model, so the next pass lands closer to the target.

The measured bed acceleration (target time base: t = 0 where the target starts, the measurement's
lag already removed) and the target's go through the same zero-phase low-pass; their difference
is integrated to velocity and displacement with the rest kept at both ends (a linear trend is
removed from each, so the correction starts and ends at rest where it started), and that
displacement error becomes a drive correction through the model's inverse (motion.dynamics
.compensate), scaled by `gain` (< 1 for a damped, stable iteration). The corrected drive covers
both the old drive and the correction; its meta['lead_s'] says where the target starts in it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy import signal

from shakebot_tui.motion.dynamics import COMPARE_LOWPASS_HZ, PlantModel, compensate, lead_s, zero_phase_lowpass
from shakebot_tui.motion.trajectory import Trajectory

CORRECTION_GAIN = 0.8
CORRECTION_LOWPASS_HZ = COMPARE_LOWPASS_HZ
HIGHPASS_HZ = 0.5


def load_drive(path: str | Path) -> Trajectory:
    """A drive kept by the engine (drive-NNNN.csv: t_s from the target's start, x_m, v_mps,
    a_mps2). ValueError naming the file and what is wrong."""
    p = Path(path)
    try:
        with open(p, encoding="utf-8") as fh:
            header = fh.readline().strip().split(",")
            data = np.loadtxt(fh, delimiter=",", ndmin=2)
    except (OSError, ValueError) as exc:
        raise ValueError(f"drive {p}: cannot be read ({exc})") from None
    want = ["t_s", "x_m", "v_mps", "a_mps2"]
    if header != want or data.shape[1] != 4 or data.shape[0] < 2:
        raise ValueError(f"drive {p}: needs the columns {','.join(want)} and at least 2 rows")
    t, x, v, a = data.T
    if not (np.all(np.isfinite(data)) and t[0] <= 0.0 and abs(x[0]) < 1e-12):
        raise ValueError(f"drive {p}: must start at rest at x = 0 no later than the target (t_s <= 0)")
    dt = float(np.median(np.diff(t)))
    if not dt > 0 or np.max(np.abs(np.diff(t) - dt)) > 1e-6:
        raise ValueError(f"drive {p}: t_s must be uniformly spaced and increasing")
    grid = np.arange(t.size) * dt
    return Trajectory(grid, x, v, a, "move", {"lead_s": -float(t[0]), "iterated": 1, "drive_file": str(p)})


def _detrended_integral(y: np.ndarray, dt: float) -> np.ndarray:
    """Running integral of y (trapezoid) from 0, minus the line that brings its end back to 0."""
    out = np.concatenate([[0.0], np.cumsum(0.5 * (y[1:] + y[:-1]) * dt)])
    result: np.ndarray = out - np.linspace(0.0, out[-1], out.size)
    return result


def acceleration_error(target: Trajectory, t_rel: np.ndarray, a_meas: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(grid t from the first sample, target - measured) both low-passed, on the measurement's
    uniform grid t_rel (s from the target's start). NaN samples count as no measurement (0 error)."""
    t = np.asarray(t_rel, dtype=float)
    m = np.asarray(a_meas, dtype=float)
    fs = 1.0 / float(np.median(np.diff(t)))
    m = np.where(np.isfinite(m), m, 0.0)
    want = np.interp(t, target.t, target.a, left=0.0, right=0.0)
    e = zero_phase_lowpass(want, fs, CORRECTION_LOWPASS_HZ) - zero_phase_lowpass(m, fs, CORRECTION_LOWPASS_HZ)
    # below HIGHPASS_HZ the error is the sensor's bias and noise integrating to a drift, not the
    # table's (the steps set the displacement): it is left out of the correction
    sos = signal.butter(2, HIGHPASS_HZ, btype="highpass", fs=fs, output="sos")
    e = signal.sosfiltfilt(sos, e)
    return t, e


def corrected_drive(target: Trajectory, drive: Trajectory, model: PlantModel, t_rel: np.ndarray,
                    a_meas: np.ndarray, *, gain: float = CORRECTION_GAIN, step_m: float | None = None) -> Trajectory:
    """The next pass's drive (see the module doc). t_rel: the measurement's times (s, target time
    base, uniform); a_meas: bias-free bed acceleration there (m/s^2), lag removed."""
    if not 0.0 < gain <= 1.0:
        raise ValueError(f"gain = {gain!r}: must be in (0, 1]")
    t, e = acceleration_error(target, t_rel, a_meas)
    dt = float(t[1] - t[0])
    v = _detrended_integral(e, dt)
    x = _detrended_integral(v, dt)
    err = Trajectory(t - t[0], x - x[0], v, e, "move")
    corr = compensate(err, model, step_m=step_m, dt=drive.dt)
    c0 = float(t[0]) - lead_s(corr)              # target time of the correction's first sample
    d0 = -lead_s(drive)                          # target time of the drive's first sample
    start = min(c0, d0)
    end = max(d0 + drive.duration_s, c0 + corr.duration_s)
    grid = np.arange(start, end + 0.5 * drive.dt, drive.dt)
    rel_d = np.clip(grid - d0, 0.0, drive.duration_s)
    rel_c = np.clip(grid - c0, 0.0, corr.duration_s)
    inside_c = (grid >= c0) & (grid <= c0 + corr.duration_s)
    inside_d = (grid >= d0) & (grid <= d0 + drive.duration_s)
    xs = drive.position(rel_d) + gain * (corr.position(rel_c) - corr.x[0])
    vs = np.where(inside_d, drive.velocity(rel_d), 0.0) + gain * np.where(inside_c, corr.velocity(rel_c), 0.0)
    as_ = (np.where(inside_d, np.interp(rel_d, drive.t, drive.a), 0.0)
           + gain * np.where(inside_c, np.interp(rel_c, corr.t, corr.a), 0.0))
    meta = dict(drive.meta)
    meta.update(lead_s=-start, iterated=int(drive.meta.get("iterated", 0)) + 1)
    return Trajectory(grid - start, xs - xs[0], vs, as_, drive.kind, meta)
