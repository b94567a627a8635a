"""Accelerogram -> table trajectory that starts and ends at rest at its start position.

Pipeline (all zero-phase, so no time shift):
 1. similitude time scale for a model at length scale lambda (model = lambda x prototype):
    dt x sqrt(lambda); acceleration x 1, so displacement x lambda and velocity x sqrt(lambda).
    The filter corners and the taper are the source record's (in its time) and move with it
    (corners / sqrt(lambda) in model time), so the model motion is the scaled prototype motion;
    the meta's lowpass_hz / highpass_hz are the corners applied in model time;
 2. polyphase upsampling to a fine grid (<= dt_out, default 1 ms) for step generation;
 3. cosine taper of both ends, zero padding, Butterworth low-pass (sosfiltfilt);
 4. integrate -> velocity; Butterworth high-pass of the velocity (sosfiltfilt) removes the drift;
 5. velocity taper over the record window (v = 0 at both ends), integrate -> displacement;
 6. the remaining end offset is removed with a quintic smooth step (zero slope and curvature at
    both ends), so x = v = 0 at the end; a = dv/dt; a short zero tail is appended;
 7. amplitude scale (the pipeline is linear, so scaling afterwards is exact).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import signal

from drivers.rigconfig import G, Mechanics
from shakebot_tui.motion.envelope import fit_scale
from shakebot_tui.motion.records import Accelerogram
from shakebot_tui.motion.trajectory import Trajectory

LOWPASS_HZ = 20.0   # table bandwidth; a 1 ms grid and the CL86T would allow more
HIGHPASS_HZ = 0.1   # velocity high-pass (long periods need more travel than the table has)
DT_OUT = 1e-3       # s, the finest grid spacing handed to step generation
TAPER_S = 1.0       # s, cosine taper length at each end
TAIL_S = 0.5        # s of rest appended after the motion
ORDER = 4
# sanity ranges (far beyond any use; they keep the filtered grid below MAX_SAMPLES)
SCALE_MAX = 1000.0              # |amplitude scale|
TIME_SCALE_MAX = 1e3           # similitude length scale lambda in (0, TIME_SCALE_MAX]
HIGHPASS_MIN_HZ = 0.01          # the zero padding is 2 periods of the high-pass at each end
MAX_SAMPLES = 10_000_000        # padded fine grid (about 2.8 h at 1 ms)


def _cumtrapz(y: np.ndarray, dt: float) -> np.ndarray:
    out = np.empty_like(y)
    out[0] = 0.0
    np.cumsum(0.5 * (y[1:] + y[:-1]) * dt, out=out[1:])
    return out


def _taper(n: int, k: int) -> np.ndarray:
    """Window of n samples rising over k samples at each end with a raised cosine."""
    w = np.ones(n)
    k = min(k, n // 2)
    if k > 0:
        r = 0.5 * (1.0 - np.cos(np.pi * np.arange(k) / k))
        w[:k] = r
        w[n - k:] = r[::-1]
    w[0] = w[-1] = 0.0
    return w


def source_peaks(acc: Accelerogram) -> dict[str, float]:
    """PGA, PGV, PGD of the record as read (trapezoid integration, no filtering), SI."""
    v = _cumtrapz(acc.acc_mps2, acc.dt)
    d = _cumtrapz(v, acc.dt)
    return {"source_pga_mps2": acc.pga_mps2, "source_pga_g": acc.pga_g,
            "source_pgv_mps": float(np.max(np.abs(v))), "source_pgd_m": float(np.max(np.abs(d)))}


def _check_settings(scale: float, time_scale: float, lowpass_hz: float, highpass_hz: float,
                    dt_out: float, taper_s: float, tail_s: float) -> None:
    """ValueError naming the first processing setting that is not finite or out of range."""
    for name, val, lo in (("scale", scale, None), ("time_scale", time_scale, 0.0),
                          ("lowpass_hz", lowpass_hz, 0.0), ("highpass_hz", highpass_hz, 0.0),
                          ("dt_out", dt_out, 0.0), ("taper_s", taper_s, -1.0),
                          ("tail_s", tail_s, -1.0)):
        if not math.isfinite(val) or (lo is not None and val <= lo):
            raise ValueError(f"{name} = {val!r}: must be a finite number"
                             + ("" if lo is None else f" > {lo:g}"))
    if abs(scale) > SCALE_MAX:
        raise ValueError(f"scale = {scale!r}: must be within +/-{SCALE_MAX:g}")
    if time_scale > TIME_SCALE_MAX:  # (any lambda > 0 is cheap: the padding is fixed in source samples)
        raise ValueError(f"time_scale = {time_scale!r}: must be a length scale in (0, {TIME_SCALE_MAX:g}]")
    if highpass_hz < HIGHPASS_MIN_HZ:
        raise ValueError(f"highpass_hz = {highpass_hz!r}: must be >= {HIGHPASS_MIN_HZ:g} Hz")


@dataclass(frozen=True)
class _Grid:
    """The model-time processing grid of one record (steps 1-3 of the module docstring)."""

    up: int         # upsampling factor from the (time-scaled) source interval
    dt: float       # fine grid interval, s
    npad: int       # zero samples padded at each end (2 high-pass periods)
    ntail: int      # rest samples appended
    ktaper: int     # taper length, samples
    lowpass_hz: float   # corners in model time, Hz
    highpass_hz: float


def _model_grid(acc: Accelerogram, time_scale: float, lowpass_hz: float, highpass_hz: float,
                dt_out: float, taper_s: float, tail_s: float) -> _Grid:
    """The fine grid and the model-time corners for the record at similitude scale time_scale;
    ValueError when it needs more than MAX_SAMPLES or the corners cross."""
    root = math.sqrt(float(time_scale))
    dt_s = acc.dt * root
    # the corners and the taper belong to the source record (its own time): in model time they
    # are / sqrt(lambda) and x sqrt(lambda), so processing commutes with the similitude and the
    # model motion is exactly the scaled prototype motion (acceleration x 1)
    hp = float(highpass_hz) / root
    up = max(1, int(math.ceil(dt_s / dt_out - 1e-9)))
    dt = dt_s / up
    npad = int(math.ceil(2.0 / hp / dt))
    ntail = int(round(tail_s / dt))
    if acc.npts * up + 2 * npad + ntail > MAX_SAMPLES:
        raise ValueError(f"time_scale = {time_scale!r}: the record would need {acc.npts * up + 2 * npad + ntail} "
                         f"samples on its {dt:.3g} s grid (2 high-pass periods of padding at each end, "
                         f"{tail_s:g} s of rest); it must be at most {MAX_SAMPLES}")
    nyq_src = 0.5 / dt_s
    lp = min(float(lowpass_hz) / root, 0.9 * nyq_src)
    if hp >= lp:
        raise ValueError(f"highpass_hz = {highpass_hz} must be below the low-pass {lp * root:.3g} Hz")
    return _Grid(up, dt, npad, ntail, int(round(taper_s * root / dt)), lp, hp)


def _filtered_velocity(a: np.ndarray, g: _Grid) -> np.ndarray:
    """Steps 3-5: taper and pad the acceleration (m/s^2), low-pass it, integrate, high-pass the
    velocity and taper it over the record window (m/s, v = 0 at both ends)."""
    n = a.size
    a = a * _taper(n, g.ktaper)
    apad = np.concatenate([np.zeros(g.npad), a, np.zeros(g.npad)])
    fs = 1.0 / g.dt
    sos_lp = signal.butter(ORDER, g.lowpass_hz, "lowpass", fs=fs, output="sos")
    sos_hp = signal.butter(ORDER, g.highpass_hz, "highpass", fs=fs, output="sos")
    af = signal.sosfiltfilt(sos_lp, apad)
    v = _cumtrapz(af, g.dt)
    vf = signal.sosfiltfilt(sos_hp, v)
    result: np.ndarray = vf[g.npad:g.npad + n] * _taper(n, g.ktaper)
    return result


def _end_at_rest(x: np.ndarray, v: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Step 6: remove the end offset of x (m) with a quintic smooth step S (S' = S'' = 0 at both
    ends), correcting v (m/s) by its derivative, so both are 0 at both ends."""
    n = x.size
    T = dt * (n - 1)
    u = np.arange(n) / (n - 1)
    S = u ** 3 * (10.0 - 15.0 * u + 6.0 * u * u)
    dS = 30.0 * u * u * (1.0 - u) ** 2 / T
    drift = x[-1]
    x = x - drift * S
    v = v - drift * dS
    x[0] = 0.0
    x[-1] = 0.0
    v[0] = v[-1] = 0.0
    return x, v


def record_trajectory(acc: Accelerogram, *, scale: float = 1.0, time_scale: float = 1.0,
                      lowpass_hz: float = LOWPASS_HZ, highpass_hz: float = HIGHPASS_HZ,
                      dt_out: float = DT_OUT, taper_s: float = TAPER_S,
                      tail_s: float = TAIL_S) -> Trajectory:
    """The table trajectory for an accelerogram (see the module docstring for the pipeline)."""
    _check_settings(scale, time_scale, lowpass_hz, highpass_hz, dt_out, taper_s, tail_s)
    g = _model_grid(acc, time_scale, lowpass_hz, highpass_hz, dt_out, taper_s, tail_s)
    dt = g.dt
    a = acc.acc_mps2.astype(np.float64)
    if g.up > 1:
        a = signal.resample_poly(a, g.up, 1)
    v = _filtered_velocity(a, g)
    x, v = _end_at_rest(_cumtrapz(v, dt), v, dt)
    k = float(scale)
    x, v = x * k, v * k
    acc_out = np.gradient(v, dt)
    if g.ntail > 0:
        x = np.concatenate([x, np.zeros(g.ntail)])
        v = np.concatenate([v, np.zeros(g.ntail)])
        acc_out = np.concatenate([acc_out, np.zeros(g.ntail)])
    pga = float(np.max(np.abs(acc_out)))
    meta = {
        "name": acc.name, "path": acc.path, "units": acc.units,
        "source_dt_s": acc.dt, "source_npts": acc.npts, "source_duration_s": acc.duration_s,
        **source_peaks(acc),
        "scale": k, "time_scale": float(time_scale), "lowpass_hz": g.lowpass_hz, "highpass_hz": g.highpass_hz,
        "pga_mps2": pga, "pgv_mps": float(np.max(np.abs(v))), "pgd_m": float(np.max(np.abs(x))),
        "pga_g": pga / G,
    }
    t = np.arange(x.size) * dt
    return Trajectory(t, x, v, acc_out, "record", meta)


def fit_record(acc: Accelerogram, mechanics: Mechanics, *, start_m: float | None = None,
               specimen_mass_kg: float = 0.0, **kwargs: float) -> Trajectory:
    """The record at the largest amplitude scale that passes the envelope (start re-centred
    when start_m is None). Peaks scale linearly, so the scale is found in closed form from the
    unit-scale trajectory and then verified by envelope.fit_scale."""
    kwargs.pop("scale", None)
    unit = record_trajectory(acc, scale=1.0, **kwargs)
    k = fit_scale(unit, mechanics, start_m=start_m, specimen_mass_kg=specimen_mass_kg)
    return unit.scaled(k, fitted=True)
