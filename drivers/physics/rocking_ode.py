"""The numerical core of the Housner rocking block (drivers.physics.rocking holds the model and
its public API): an RK4 step of the equation of motion, the input grid, impacts with restitution
and the exact free-rocking outcome. Pure functions, SI units (s, rad, rad/s); ground acceleration
as a_g/g.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np


def rk4_step(theta: float, omega: float, s: float, tau: float, r0: float, r1: float,
             sa: float, ca: float, p2: float) -> tuple[float, float]:
    """One RK4 step of length tau on side s with a_g/g varying linearly from r0 to r1.

    sin(alpha s - theta) and cos(...) are expanded with sa = sin(alpha), ca = cos(alpha).
    """
    rm = 0.5 * (r0 + r1)
    ssa = s * sa

    def acc(th: float, r: float) -> float:
        st = math.sin(th)
        ct = math.cos(th)
        # sin(alpha s - th) = s sa ct - ca st ; cos(alpha s - th) = ca ct + s sa st
        return -p2 * ((ssa * ct - ca * st) + r * (ca * ct + ssa * st))

    h2 = 0.5 * tau
    k1v = acc(theta, r0)
    k1x = omega
    k2x = omega + h2 * k1v
    k2v = acc(theta + h2 * k1x, rm)
    k3x = omega + h2 * k2v
    k3v = acc(theta + h2 * k2x, rm)
    k4x = omega + tau * k3v
    k4v = acc(theta + tau * k3x, r1)
    return (theta + tau / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x),
            omega + tau / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v))


def resample_ground(t: np.ndarray, a: np.ndarray, h_max: float) -> tuple[np.ndarray, np.ndarray]:
    """A grid for the integrator no coarser than h_max carrying the same ground motion.

    Coarse intervals are subdivided (the piecewise-linear input is kept exactly). Input much finer
    than needed (>= 2 samples per h_max) is decimated after a moving average over one output step,
    taken from the running integral so the velocity change the block feels is preserved.
    """
    dts = np.diff(t)
    duration = float(t[-1] - t[0])
    if float(dts.max()) > h_max:
        k = np.ceil(dts / h_max).astype(int)
        idx = np.repeat(np.arange(len(dts)), k)
        frac = (np.arange(len(idx)) - np.repeat(np.cumsum(k) - k, k)) / np.repeat(k, k)
        grid = np.append(t[idx] + frac * dts[idx], t[-1])
        return grid, np.interp(grid, t, a)
    dt_mean = duration / len(dts)
    factor = int(h_max / dt_mean)
    if factor < 2:
        return t, a
    m = max(2, int(math.ceil(duration / (dt_mean * factor))))
    grid = np.linspace(t[0], t[-1], m + 1)
    H = duration / m
    V = np.concatenate([[0.0], np.cumsum(0.5 * (a[1:] + a[:-1]) * dts)])
    lo = np.clip(grid - 0.5 * H, t[0], t[-1])
    hi = np.clip(grid + 0.5 * H, t[0], t[-1])
    avg = (np.interp(hi, t, V) - np.interp(lo, t, V)) / (hi - lo)
    return grid, avg


def free_peak_ratio(theta: float, omega: float, s: float, alpha: float, e: float, p2: float
                    ) -> tuple[bool, float]:
    """Outcome of free rocking (a_g = 0) from (theta, omega) on side s.

    Energy E = omega^2/2 + p^2 cos(alpha s - theta) is conserved between impacts and multiplied
    (kinetic part) by e^2 at each impact; the block overturns iff E >= p^2 on an outward swing.
    Returns (toppled, peak |theta|/alpha still to come).
    """
    if s == 0.0:
        return False, 0.0
    outward = omega * s > 0.0
    E = 0.5 * omega * omega + p2 * math.cos(alpha * s - theta)
    if outward:
        if E >= p2:
            return True, 1.0
        peak = alpha - math.acos(min(1.0, E / p2))
        return False, peak / alpha
    # moving inward: impact at theta = 0 with omega0^2 = 2 (E - p^2 cos alpha)
    w2 = max(0.0, 2.0 * (E - p2 * math.cos(alpha)))
    E2 = 0.5 * e * e * w2 + p2 * math.cos(alpha)
    if E2 >= p2:
        return True, 1.0
    peak_now = abs(theta) / alpha
    peak_next = (alpha - math.acos(min(1.0, E2 / p2))) / alpha
    return False, max(peak_now, peak_next)


@dataclass
class BlockState:
    """The block as the integrator advances it (rad, rad/s; t_topple in s)."""

    theta: float
    omega: float
    s: float               # side: +1 / -1 rocking, 0 at rest
    rocked: bool = False
    toppled: bool = False
    t_topple: float | None = None
    max_ratio: float = 0.0


class Dynamics(NamedTuple):
    """Constants of one block's equation of motion, as the integrator uses them."""

    alpha: float   # slenderness, rad
    p2: float      # p^2, rad^2/s^2
    sa: float      # sin(alpha)
    ca: float      # cos(alpha)
    e: float       # restitution
    w_rest: float  # |theta'| below which an impact leaves the block at rest, rad/s


def _impact_crossing(theta: float, omega: float, s: float, tau: float, th_n: float, ra: float,
                     r0: float, r1: float, h_step: float, d: Dynamics) -> tuple[float, float]:
    """(tc, omega at tc): the sub-step length tc in [0, tau] (s) at which theta reaches 0, found by
    Newton on the RK4 sub-step length, for a step from theta to th_n (a_g/g = ra at its start,
    varying like r0 -> r1 over the input interval h_step)."""
    tc = tau * theta / (theta - th_n)
    for _ in range(4):
        rc = ra + (r1 - r0) * (tc / h_step)
        thc, omc = rk4_step(theta, omega, s, tc, ra, rc, d.sa, d.ca, d.p2)
        if omc == 0.0:
            break
        step = thc / omc
        tc = min(tau, max(0.0, tc - step))
        if abs(step) < 1e-13:
            break
    rc = ra + (r1 - r0) * (tc / h_step)
    _, omc = rk4_step(theta, omega, s, tc, ra, rc, d.sa, d.ca, d.p2)
    return tc, omc


def _advance_interval(theta: float, omega: float, s: float, max_ratio: float, t0: float,
                      h_step: float, r0: float, r1: float, d: Dynamics, st: BlockState,
                      impacts: list[float]) -> tuple[float, float, float, float]:
    """Integrate one input interval [t0, t0 + h_step] (s, a_g/g linear from r0 to r1) of a rocking
    block through its impacts (appended to `impacts`, s). On overturning sets st.toppled and
    st.t_topple. Returns (theta, omega, s, max_ratio) at the end (or at the overturn)."""
    alpha = d.alpha
    u = 0.0  # time already covered inside this step
    guard = 0
    while u < h_step and s != 0.0:
        tau = h_step - u
        ra = r0 + (r1 - r0) * (u / h_step)
        th_n, om_n = rk4_step(theta, omega, s, tau, ra, r1, d.sa, d.ca, d.p2)
        if th_n * s >= alpha:
            # overturned: locate |theta| = alpha by linear interpolation
            frac = (alpha - theta * s) / max(1e-300, (th_n - theta) * s)
            st.toppled = True
            st.t_topple = t0 + u + min(1.0, max(0.0, frac)) * tau
            return th_n, om_n, s, max(max_ratio, 1.0)
        if th_n * s < 0.0:
            tc, omc = _impact_crossing(theta, omega, s, tau, th_n, ra, r0, r1, h_step, d)
            u += tc
            impacts.append(t0 + u)
            omega = d.e * omc
            theta = 0.0
            s = -s
            guard += 1
            if abs(omega) < d.w_rest or guard > 50 or omega * s <= 0.0:
                # the impact left (almost) nothing: back to rest (rocking restarts only if
                # the ground uplifts it again)
                s, omega = 0.0, 0.0
            continue
        theta, omega = th_n, om_n
        ratio = abs(theta) / alpha
        if ratio > max_ratio:
            max_ratio = ratio
        u = h_step
    return theta, omega, s, max_ratio


def integrate(tg: np.ndarray, r: np.ndarray, st: BlockState, d: Dynamics, impacts: list[float],
              record: bool) -> tuple[np.ndarray, np.ndarray, int]:
    """Advance st over the grid tg with a_g/g = r (piecewise linear). Returns the traces (zeros
    when not recording) and the index reached (len-1 unless it toppled)."""
    n = len(tg)
    over = np.abs(r) > d.sa / d.ca  # where a block at rest would uplift
    th_out = np.zeros(n)
    om_out = np.zeros(n)
    tg_list = tg.tolist()
    r_list = r.tolist()
    theta, omega, s = st.theta, st.omega, st.s
    max_ratio = st.max_ratio
    i = 0
    while i < n - 1:
        if s == 0.0:
            # at rest: jump to the next sample where the ground can uplift the block
            nxt = np.flatnonzero(over[i:])
            if len(nxt) == 0 or i + int(nxt[0]) >= n - 1:
                i = n - 1
                break
            i += int(nxt[0])
            s = -1.0 if r_list[i] > 0 else 1.0
            theta, omega = 0.0, 0.0
            st.rocked = True
        if record:
            th_out[i] = theta
            om_out[i] = omega
        theta, omega, s, max_ratio = _advance_interval(
            theta, omega, s, max_ratio, tg_list[i], tg_list[i + 1] - tg_list[i], r_list[i], r_list[i + 1],
            d, st, impacts)
        if st.toppled:
            break
        i += 1
    if record:
        th_out[i] = theta
        om_out[i] = omega
    st.theta, st.omega, st.s, st.max_ratio = theta, omega, s, max_ratio
    return th_out, om_out, i
