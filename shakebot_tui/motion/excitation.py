"""Excitation motions for plant identification (and for an operator to play): a sine at one
frequency and an exponential sine sweep, rest to rest (pure, SI units).

Each component's amplitude is the largest that keeps acceleration <= accel_mps2, velocity <=
v_max_mps and displacement <= x_max_m at its frequency (a constant-acceleration sweep at high
frequency, constant velocity or displacement at low frequency), faded in and out over `taper_s`.
"""

from __future__ import annotations

import math
from typing import Any, Callable

import numpy as np

from shakebot_tui.motion.trajectory import Trajectory

EXCITATION_DT = 2e-4   # s: fine enough that the trajectory's interpolant follows 100 Hz exactly


def _amplitude(f_hz: np.ndarray, accel_mps2: float, v_max_mps: float, x_max_m: float) -> np.ndarray:
    """A smooth minimum (p-norm of the inverses, p = 4: never above any bound) of the three bounds:
    a kink in the amplitude would be a spike in the acceleration."""
    w = 2.0 * np.pi * f_hz
    p = 4.0
    inv = (w * w / accel_mps2) ** p + (w / v_max_mps) ** p + (1.0 / x_max_m) ** p
    out: np.ndarray = inv ** (-1.0 / p)
    return out


def _taper(t: np.ndarray, duration_s: float, taper_s: float) -> np.ndarray:
    env = np.ones_like(t)
    if taper_s > 0:
        a = t < taper_s
        env[a] = 0.5 * (1.0 - np.cos(np.pi * t[a] / taper_s))
        b = t > duration_s - taper_s
        env[b] = 0.5 * (1.0 - np.cos(np.pi * (duration_s - t[b]) / taper_s))
    return env


def _check(name: str, value: float, lo: float, hi: float, unit: str) -> float:
    v = float(value)
    if not (math.isfinite(v) and lo <= v <= hi):
        raise ValueError(f"{name} = {value!r}: must be a number in [{lo:g}, {hi:g}] {unit}")
    return v


def _from_phase(t: np.ndarray, amp: np.ndarray, phase: np.ndarray, kind_meta: dict[str, Any]) -> Trajectory:
    x = amp * np.sin(phase)
    dt = float(t[1] - t[0])
    v = np.gradient(x, dt, edge_order=2)
    a = np.gradient(v, dt, edge_order=2)
    x = x - x[0]
    return Trajectory(t, x, v, a, "move", kind_meta)


def sine_sweep(f0_hz: float, f1_hz: float, duration_s: float, *, accel_mps2: float, v_max_mps: float,
               x_max_m: float, taper_s: float = 0.5, dt: float = EXCITATION_DT,
               gain: Callable[[np.ndarray], np.ndarray] | None = None) -> Trajectory:
    """Exponential sweep from f0 to f1 (Hz) over duration_s (s), bounded as in the module doc;
    gain(f) in (0, 1] lowers the amplitude where it is below 1 (e.g. at a known resonance, so the
    bed's own acceleration stays bounded there)."""
    f0 = _check("f0_hz", f0_hz, 0.1, 200.0, "Hz")
    f1 = _check("f1_hz", f1_hz, f0, 200.0, "Hz")
    T = _check("duration_s", duration_s, 1.0, 120.0, "s")
    taper = _check("taper_s", taper_s, 0.0, T / 3.0, "s")
    for name, v in (("accel_mps2", accel_mps2), ("v_max_mps", v_max_mps), ("x_max_m", x_max_m)):
        _check(name, v, 1e-9, 1e3, "(SI)")
    t = np.arange(0.0, T + 0.5 * dt, dt)
    k = math.log(f1 / f0) / T
    f = f0 * np.exp(k * t)
    phase = 2.0 * np.pi * f0 * (np.exp(k * t) - 1.0) / k if k > 0 else 2.0 * np.pi * f0 * t
    amp = _amplitude(f, accel_mps2, v_max_mps, x_max_m) * _taper(t, T, taper)
    if gain is not None:
        amp = amp * np.clip(np.asarray(gain(f), dtype=float), 1e-3, 1.0)
    return _from_phase(t, amp, phase, {"excitation": "sweep", "f0_hz": f0, "f1_hz": f1, "duration_s": T})


def sine(f_hz: float, cycles: int, *, accel_mps2: float, v_max_mps: float, x_max_m: float,
         taper_cycles: int = 2, dt: float = EXCITATION_DT) -> Trajectory:
    """A sine at f (Hz) for a whole number of cycles (faded in and out over taper_cycles)."""
    f = _check("f_hz", f_hz, 0.1, 200.0, "Hz")
    n = int(_check("cycles", cycles, 1, 10000, "cycles"))
    T = n / f
    t = np.arange(0.0, T + 0.5 * dt, dt)
    amp = float(_amplitude(np.array([f]), accel_mps2, v_max_mps, x_max_m)[0]) * _taper(t, T, min(taper_cycles / f, T / 3))
    return _from_phase(t, amp, 2.0 * np.pi * f * t, {"excitation": "sine", "frequency_hz": f, "duration_s": T})


def band_noise(f0_hz: float, f1_hz: float, duration_s: float, *, accel_mps2: float, v_max_mps: float,
               x_max_m: float, seed: int = 0, taper_s: float = 0.5, dt: float = EXCITATION_DT) -> Trajectory:
    """Random motion with its acceleration spread evenly over f0..f1 (Hz; a seeded realisation),
    faded in and out over taper_s, scaled so its peak acceleration is accel_mps2 unless its peak
    velocity or displacement would pass v_max_mps / x_max_m (then scaled down to those)."""
    f0 = _check("f0_hz", f0_hz, 0.1, 200.0, "Hz")
    f1 = _check("f1_hz", f1_hz, f0, 200.0, "Hz")
    T = _check("duration_s", duration_s, 0.5, 120.0, "s")
    taper = min(_check("taper_s", taper_s, 0.0, 60.0, "s"), T / 3.0)
    for name, v in (("accel_mps2", accel_mps2), ("v_max_mps", v_max_mps), ("x_max_m", x_max_m)):
        _check(name, v, 1e-9, 1e3, "(SI)")
    t = np.arange(0.0, T + 0.5 * dt, dt)
    f = np.fft.rfftfreq(t.size, dt)
    rng = np.random.default_rng(seed)
    spec = np.where((f >= f0) & (f <= f1), np.exp(2j * np.pi * rng.random(f.size)), 0.0)
    w = 2.0 * np.pi * np.where(f > 0, f, 1.0)
    x = np.fft.irfft(-spec / (w * w), t.size) * _taper(t, T, taper)   # displacement of that acceleration
    v = np.gradient(x, dt, edge_order=2)
    a = np.gradient(v, dt, edge_order=2)
    k = min(accel_mps2 / float(np.max(np.abs(a))), v_max_mps / float(np.max(np.abs(v))),
            x_max_m / float(np.max(np.abs(x - x[0]))))
    meta = {"excitation": "noise", "f0_hz": f0, "f1_hz": f1, "duration_s": T, "seed": int(seed)}
    return Trajectory(t, k * (x - x[0]), k * v, k * a, "noise", meta)


def excitation_motion(kind: str, pga_mps2: float, f0_hz: float, f1_hz: float | None, duration_s: float, *,
                      v_max_mps: float, x_max_m: float, seed: int = 0) -> Trajectory:
    """An operator's excitation (motion.request kinds sine / sweep / noise). A sine has exactly the
    acceleration amplitude asked (the envelope then judges it); a sweep and noise stay within
    v_max_mps and x_max_m at low frequency, as the identification's sweep does."""
    if kind == "sine":
        cycles = max(1, int(round(f0_hz * duration_s)))
        tr = sine(f0_hz, cycles, accel_mps2=pga_mps2, v_max_mps=1e3, x_max_m=1e3)
    elif kind == "sweep":
        assert f1_hz is not None
        tr = sine_sweep(f0_hz, f1_hz, duration_s, accel_mps2=pga_mps2, v_max_mps=v_max_mps, x_max_m=x_max_m,
                        taper_s=min(0.5, duration_s / 4.0))
    elif kind == "noise":
        assert f1_hz is not None
        return band_noise(f0_hz, f1_hz, duration_s, accel_mps2=pga_mps2, v_max_mps=v_max_mps, x_max_m=x_max_m,
                          seed=seed, taper_s=min(0.5, duration_s / 4.0))
    else:
        raise ValueError(f"excitation kind must be sine, sweep or noise; got {kind!r}")
    return Trajectory(tr.t, tr.x, tr.v, tr.a, kind, dict(tr.meta))
