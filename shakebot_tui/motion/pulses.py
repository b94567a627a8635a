"""Analytic motions: the single-pulse cosine, the half-cosine move and a smooth point-to-point move.

Cosine pulse (Shakebot paper) from PGA = alpha g and kappa = PGV/PGA (s):
    f = 1 / (2 pi kappa),  A = alpha g / (4 pi^2 f^2),  d(t) = A - A cos(2 pi f t),  t in [0, 1/f]
so PGV = 2 pi f A, PGA = 4 pi^2 f^2 A and the peak displacement is 2A (at t = 1/(2f)).
"""

from __future__ import annotations

import math

import numpy as np

from drivers.rigconfig import G
from drivers.validate import finite_number
from shakebot_tui.motion.trajectory import Trajectory

DEFAULT_DT = 1e-3  # s: trajectory grid for analytic motions
P2P_MARGIN = 1e-4  # point_to_point plans this fraction inside v_max and a_max
# sanity ranges of a cosine pulse (far beyond any table; they keep the arithmetic finite and the
# 1 ms grid of a pulse below 630 000 samples)
PGA_MAX_G = 100.0
PGV_PGA_RANGE_S = (1e-300, 100.0)  # (any normal float > 0: the engine accepts (0, 5] s)


def _grid(duration_s: float, dt: float) -> np.ndarray:
    n = max(2, int(math.ceil(duration_s / dt - 1e-9)) + 1)
    return np.linspace(0.0, duration_s, n)


def _positive(name: str, value: float, unit: str) -> float:
    return finite_number(name, float(value), 0.0, lo_open=True, unit=unit)


def cosine_parameters(pga_g: float, pgv_pga_s: float) -> dict[str, float]:
    """Amplitude (m), frequency (Hz), duration (s) and peaks of the cosine pulse."""
    alpha = _positive("pga_g", pga_g, "g")
    kappa = _positive("pgv_pga_s", pgv_pga_s, "s")
    if alpha > PGA_MAX_G:
        raise ValueError(f"pga_g = {pga_g!r}: must be a number in (0, {PGA_MAX_G:g}] g")
    lo, hi = PGV_PGA_RANGE_S
    if not lo <= kappa <= hi:
        raise ValueError(f"pgv_pga_s = {pgv_pga_s!r}: must be a number in [{lo:g}, {hi:g}] s")
    f = 1.0 / (2.0 * math.pi * kappa)
    # A = alpha g / (4 pi^2 f^2) = PGA kappa^2 and PGV = 2 pi f A = PGA kappa, written so that no
    # kappa > 0 overflows (f^2 did for kappa ~ 1e-160)
    pga = alpha * G
    amp = pga * kappa * kappa
    return {
        "pga_g": alpha,
        "pgv_pga_s": kappa,
        "amplitude_m": amp,
        "frequency_hz": f,
        "duration_s": 2.0 * math.pi * kappa,
        "pga_mps2": pga,
        "pgv_mps": pga * kappa,
        "pgd_m": 2.0 * amp,
    }


def cosine_pulse(pga_g: float, pgv_pga_s: float, *, dt: float = DEFAULT_DT) -> Trajectory:
    """Single-pulse cosine d(t) = A - A cos(2 pi f t) over one period (returns to its start)."""
    p = cosine_parameters(pga_g, pgv_pga_s)
    dt = _positive("dt", dt, "s")
    w = 2.0 * math.pi * p["frequency_hz"]
    amp = p["amplitude_m"]
    t = _grid(p["duration_s"], dt)
    x = amp - amp * np.cos(w * t)
    x[0] = 0.0
    v = p["pgv_mps"] * np.sin(w * t)  # = A w sin, A w^2 cos (no underflow of A for tiny kappa)
    a = p["pga_mps2"] * np.cos(w * t)
    return Trajectory(t, x, v, a, "pulse", p)


def half_cosine(distance_m: float, duration_s: float, *, dt: float = DEFAULT_DT) -> Trajectory:
    """Rest-to-rest move x(t) = D/2 (1 - cos(pi t / T)); peaks v = pi D/(2T), a = pi^2 D/(2T^2)."""
    d = float(distance_m)
    if not math.isfinite(d):
        raise ValueError(f"distance_m = {distance_m!r}: must be finite")
    T = _positive("duration_s", duration_s, "s")
    dt = _positive("dt", dt, "s")
    t = _grid(T, dt)
    w = math.pi / T
    x = 0.5 * d * (1.0 - np.cos(w * t))
    x[0] = 0.0
    v = 0.5 * d * w * np.sin(w * t)
    a = 0.5 * d * w * w * np.cos(w * t)
    meta = {"distance_m": d, "duration_s": T, "peak_velocity_mps": abs(d) * w / 2,
            "peak_acceleration_mps2": abs(d) * w * w / 2}
    return Trajectory(t, x, v, a, "half_cosine", meta)


def _p2p_timing(D: float, vmax: float, amax: float, ta_min: float) -> tuple[float, float, float]:
    """(peak velocity vp m/s, ramp time ta s, cruise time tc s) of a rest-to-rest move of D > 0 m:
    cruise at vmax when there is room, else a lower peak with no cruise; ramps last >= ta_min s."""
    vp = vmax
    ta = max(math.pi * vp / (2.0 * amax), ta_min)
    if vp * ta <= D:
        return vp, ta, (D - vp * ta) / vp
    # no room to reach v_max: no cruise
    vp = math.sqrt(2.0 * amax * D / math.pi)
    ta = math.pi * vp / (2.0 * amax)
    if ta < ta_min:
        ta = ta_min
        vp = D / ta
    return vp, ta, 0.0


def _p2p_profile(t: np.ndarray, D: float, vp: float, ta: float, tc: float
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x m, v m/s, a m/s^2) at times t (s) of the raised-cosine ramp up to vp over ta, the cruise
    over tc and the mirrored ramp down, ending at rest at D."""
    T = 2.0 * ta + tc
    w = math.pi / ta
    x = np.empty_like(t)
    v = np.empty_like(t)
    a = np.empty_like(t)
    r1 = t <= ta
    r3 = t >= ta + tc
    r2 = ~(r1 | r3)
    s = t[r1]
    x[r1] = 0.5 * vp * (s - np.sin(w * s) / w)
    v[r1] = 0.5 * vp * (1.0 - np.cos(w * s))
    a[r1] = 0.5 * vp * w * np.sin(w * s)
    x_ramp = 0.5 * vp * ta
    s = t[r2] - ta
    x[r2] = x_ramp + vp * s
    v[r2] = vp
    a[r2] = 0.0
    s = T - t[r3]  # time left; mirror of the ramp up
    x[r3] = D - 0.5 * vp * (s - np.sin(w * s) / w)
    v[r3] = 0.5 * vp * (1.0 - np.cos(w * s))
    a[r3] = -0.5 * vp * w * np.sin(w * s)
    x[0] = 0.0
    return x, v, a


def point_to_point(distance_m: float, v_max: float, a_max: float, *,
                   dt: float = DEFAULT_DT) -> Trajectory:
    """Smooth rest-to-rest move of `distance_m` whose |v| <= v_max and |a| <= a_max.

    Velocity profile: a raised-cosine ramp (v = vp/2 (1 - cos(pi t/Ta)), Ta = pi vp/(2 a_max)),
    an optional cruise at vp, and the mirrored ramp down. Acceleration is continuous and zero at
    both ends (bounded jerk). Short moves lower vp so that no cruise is needed; ramps last at
    least 32 samples (so very short moves use less than a_max). Both limits are planned
    P2P_MARGIN inside, so the interpolant the steps follow respects them too.
    """
    d = float(distance_m)
    if not math.isfinite(d):
        raise ValueError(f"distance_m = {distance_m!r}: must be finite")
    vmax = _positive("v_max", v_max, "m/s")
    amax = _positive("a_max", a_max, "m/s^2")
    dt = _positive("dt", dt, "s")
    D = abs(d)
    sgn = 1.0 if d >= 0 else -1.0
    # the steps follow a cubic interpolant of the samples, which may overshoot the sampled
    # peaks by ~(w dt)^3: plan a hair inside both limits and sample each ramp finely
    vmax *= 1.0 - P2P_MARGIN
    amax *= 1.0 - P2P_MARGIN
    if D == 0.0:
        t = np.array([0.0, dt])
        z = np.zeros(2)
        return Trajectory(t, z, z, z, "move", {"distance_m": 0.0, "v_peak_mps": 0.0})
    # ramps span >= 32 samples (keeps the interpolant's overshoot < 1e-4)
    vp, ta, tc = _p2p_timing(D, vmax, amax, 32.0 * dt)
    T = 2.0 * ta + tc
    t = _grid(T, dt)
    x, v, a = _p2p_profile(t, D, vp, ta, tc)
    meta = {"distance_m": d, "v_peak_mps": vp, "a_peak_mps2": 0.5 * vp * (math.pi / ta), "ramp_s": ta,
            "cruise_s": tc, "duration_s": T}
    return Trajectory(t, sgn * x, sgn * v, sgn * a, "move", meta)
