"""Excitation motions for plant identification (and for an operator to play): a sine at one
frequency and an exponential sine sweep, rest to rest (pure, SI units).

Each component's amplitude is the largest that keeps acceleration <= accel_mps2, velocity <=
v_max_mps and displacement <= x_max_m at its frequency (a constant-acceleration sweep at high
frequency, constant velocity or displacement at low frequency), faded in and out over `taper_s`.
"""

from __future__ import annotations

import math
from typing import Any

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
               x_max_m: float, taper_s: float = 0.5, dt: float = EXCITATION_DT) -> Trajectory:
    """Exponential sweep from f0 to f1 (Hz) over duration_s (s), bounded as in the module doc."""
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
