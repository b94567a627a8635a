"""Housner rigid rocking block: pure functions, SI units (m, s, rad, m/s^2); g only in `pga_g` names.

A rectangular block of half-width b and half-height h stands on a horizontally accelerating base
(ground acceleration a_g(t), m/s^2). Geometry: R = sqrt(b^2 + h^2), alpha = atan(b / h),
p = sqrt(3 g / (4 R)) (frequency parameter of a rectangular block, rad/s). While it rocks about one
corner (side s = sgn(theta)):

    theta'' = -p^2 (sin(alpha s - theta) + (a_g / g) cos(alpha s - theta))

It leaves rest only when |a_g| > g tan(alpha) (it then rocks to the side opposite the acceleration).
Each impact at theta = 0 multiplies theta' by the restitution e (Housner's e = 1 - 1.5 sin^2 alpha
unless given). It overturns when |theta| >= alpha (the centre of mass passes over the pivot).

This module is shared by the simulated specimen (drivers/sim/specimen.py) and the analysis' rocking
prediction (shakebot_tui/analysis/prediction.py): one physics, never copied. It imports nothing of
the rig, so both may depend on it without the analysis reaching into the simulator.
The integrator itself (RK4 steps, impacts, the free-rocking outcome) is in rocking_ode.py.
"""

from __future__ import annotations

import math
from typing import Callable
from dataclasses import dataclass, field

import numpy as np

from drivers.physics.rocking_ode import BlockState, Dynamics, free_peak_ratio, integrate, resample_ground

from drivers.units import G

# Internal integration step: at most this fraction of 1/p (RK4 error ~ (p h)^4 per step).
_MAX_PH = 0.02
# After an impact the block is considered at rest when |theta'| < _REST_FRACTION * p * alpha
# (its next excursion would be below ~5e-5 alpha).
_REST_FRACTION = 1e-2


@dataclass(frozen=True)
class BlockGeometry:
    """Derived parameters of a rectangular rocking block."""

    half_width_m: float
    half_height_m: float
    restitution: float

    @property
    def R(self) -> float:
        """Half-diagonal, m."""
        return math.hypot(self.half_width_m, self.half_height_m)

    @property
    def alpha(self) -> float:
        """Slenderness angle atan(b/h), rad."""
        return math.atan2(self.half_width_m, self.half_height_m)

    @property
    def p(self) -> float:
        """Frequency parameter sqrt(3 g / (4 R)), rad/s."""
        return math.sqrt(3.0 * G / (4.0 * self.R))

    @property
    def uplift_g(self) -> float:
        """Ground acceleration that starts rocking, tan(alpha), in g."""
        return self.half_width_m / self.half_height_m


def housner_restitution(alpha: float) -> float:
    """Housner's coefficient of restitution e = 1 - 1.5 sin^2(alpha) (angular-momentum balance)."""
    return 1.0 - 1.5 * math.sin(alpha) ** 2


def block_geometry(b: float, h: float, e: float | None = None) -> BlockGeometry:
    """Validate b, h (m) and e, filling e from Housner's formula when None."""
    if not (isinstance(b, (int, float)) and math.isfinite(b) and b > 0):
        raise ValueError(f"half-width b = {b!r}: must be a positive number of metres")
    if not (isinstance(h, (int, float)) and math.isfinite(h) and h > 0):
        raise ValueError(f"half-height h = {h!r}: must be a positive number of metres")
    alpha = math.atan2(b, h)
    if e is None:
        e = housner_restitution(alpha)
    if not (isinstance(e, (int, float)) and math.isfinite(e) and 0.0 <= e <= 1.0):
        raise ValueError(f"restitution e = {e!r}: must be a number in [0, 1]")
    return BlockGeometry(float(b), float(h), float(e))


@dataclass(frozen=True)
class RockingResult:
    """Response of a rocking block to one ground motion.

    theta/omega are sampled on `t` (the input time grid, extended by the free tail that was
    integrated after the motion). max_theta_ratio is max |theta| / alpha over the whole response,
    including the analytic peak of the free motion after the record (>= 1 when toppled).
    """

    toppled: bool
    t_topple: float | None
    max_theta_ratio: float
    rocked: bool
    t: np.ndarray = field(repr=False)
    theta: np.ndarray = field(repr=False)
    omega: np.ndarray = field(repr=False)
    impact_times: tuple[float, ...] = field(default=(), repr=False)
    alpha: float = 0.0
    p: float = 0.0
    restitution: float = 0.0

    @property
    def impacts(self) -> int:
        return len(self.impact_times)


def _dynamics(geo: BlockGeometry) -> Dynamics:
    """The integrator's constants for this block."""
    alpha, p = geo.alpha, geo.p
    return Dynamics(alpha, p * p, math.sin(alpha), math.cos(alpha), geo.restitution, _REST_FRACTION * p * alpha)


def _checked_motion(t: np.ndarray, a_ground: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """t and a_ground as float arrays; ValueError unless 1-D, same length >= 2, finite, t increasing."""
    t = np.asarray(t, dtype=float)
    a_ground = np.asarray(a_ground, dtype=float)
    if t.ndim != 1 or a_ground.shape != t.shape or len(t) < 2:
        raise ValueError(f"t and a_ground must be 1-D arrays of the same length >= 2 "
                         f"(got shapes {t.shape} and {a_ground.shape})")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(a_ground))):
        raise ValueError("t and a_ground must be finite")
    if np.any(np.diff(t) <= 0):
        raise ValueError("t must be strictly increasing")
    return t, a_ground


def _initial_state(theta0: float, omega0: float, alpha: float) -> BlockState:
    """The block at theta0 (rad, |theta0| < alpha) with omega0 (rad/s): rocking on the side it
    leans or moves to, at rest when both are 0."""
    if abs(theta0) >= alpha:
        raise ValueError(f"|theta0| = {abs(theta0)!r} rad must be below alpha = {alpha:.6g} rad")
    if theta0 != 0.0:
        s0 = math.copysign(1.0, theta0)
    elif omega0 != 0.0:
        s0 = math.copysign(1.0, omega0)
    else:
        s0 = 0.0
    return BlockState(float(theta0), float(omega0), s0, rocked=s0 != 0.0, max_ratio=abs(theta0) / alpha)


@dataclass
class _Trace:
    """The pieces of the response trace, joined at the end."""

    t: list[np.ndarray] = field(default_factory=list)
    theta: list[np.ndarray] = field(default_factory=list)
    omega: list[np.ndarray] = field(default_factory=list)

    def add(self, t: np.ndarray, theta: np.ndarray, omega: np.ndarray, record: bool) -> None:
        self.t.append(t)
        if record:
            self.theta.append(theta)
            self.omega.append(omega)

    def arrays(self, record: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if not record:
            return np.zeros(0), np.zeros(0), np.zeros(0)
        return np.concatenate(self.t), np.concatenate(self.theta), np.concatenate(self.omega)


def _free_after_record(st: BlockState, geo: BlockGeometry, t_end: float, h_max: float, tail_s: float,
                       impacts: list[float], trace: _Trace, record: bool) -> None:
    """The ground is at rest after t_end (s): decide the outcome from the energy now, integrate
    tail_s seconds of the free motion into the trace (when it rocks and is recorded or topples),
    and set st.toppled / st.t_topple / st.max_ratio accordingly."""
    top, peak = free_peak_ratio(st.theta, st.omega, st.s, geo.alpha, geo.restitution, geo.p * geo.p)
    st.max_ratio = max(st.max_ratio, peak)
    if tail_s > 0 and st.s != 0.0 and (record or top):
        n_tail = max(1, int(math.ceil(tail_s / h_max)))
        t_tail = t_end + np.linspace(0.0, tail_s, n_tail + 1)
        th2, om2, j = integrate(t_tail, np.zeros(n_tail + 1), st, _dynamics(geo), impacts, record)
        trace.add(t_tail[1: j + 1], th2[1: j + 1], om2[1: j + 1], record)
    if top:
        st.toppled = True
        st.max_ratio = max(st.max_ratio, 1.0)
        if st.t_topple is None:
            # decided by the energy, but the fall took longer than the integrated tail
            st.t_topple = float(trace.t[-1][-1])
    else:
        st.toppled = False
        st.t_topple = None


def rocking_response(t: np.ndarray, a_ground: np.ndarray, b: float, h: float, e: float | None = None,
                     *, theta0: float = 0.0, omega0: float = 0.0, tail_s: float = 1.0,
                     record: bool = True) -> RockingResult:
    """Integrate the Housner block (half-width b, half-height h, m) on ground acceleration a_ground
    (m/s^2, sampled at times t, s, increasing). `e` = restitution (None: Housner's).

    theta0/omega0 (rad, rad/s) start the block already rocking (free-rocking experiments). After the
    record the ground is at rest: the final outcome (topple or not) is decided exactly from the
    conserved energy, and `tail_s` seconds of that free motion are integrated for the trace and
    t_topple. `record=False` skips storing the trace (faster for boundary scans).
    """
    geo = block_geometry(b, h, e)
    t, a_ground = _checked_motion(t, a_ground)
    alpha, p = geo.alpha, geo.p
    st = _initial_state(theta0, omega0, alpha)
    h_max = _MAX_PH / p
    impacts: list[float] = []
    tg, ag = resample_ground(t, a_ground, h_max)
    th, om, i = integrate(tg, ag / G, st, _dynamics(geo), impacts, record)
    trace = _Trace()
    trace.add(tg[: i + 1], th[: i + 1], om[: i + 1], record)
    if not st.toppled:
        _free_after_record(st, geo, float(tg[-1]), h_max, tail_s, impacts, trace, record)
    tt, th_arr, om_arr = trace.arrays(record)
    return RockingResult(toppled=st.toppled, t_topple=st.t_topple,
                         max_theta_ratio=float(min(st.max_ratio, 1.0) if not st.toppled
                                               else max(st.max_ratio, 1.0)),
                         rocked=st.rocked, t=tt, theta=th_arr, omega=om_arr,
                         impact_times=tuple(impacts), alpha=alpha, p=p,
                         restitution=geo.restitution)


# ---------------------------------------------------------------------------------------------
# Closed-form results (linearised, small alpha) used as independent checks and quick predictions


def free_rocking_period(theta0: float, alpha: float, p: float) -> float:
    """Period of free rocking (e = 1) from rest at theta0 (rad): T = (4/p) acosh(1/(1 - theta0/alpha)), s."""
    if not 0.0 < theta0 < alpha:
        raise ValueError(f"theta0 = {theta0!r} rad must be in (0, alpha = {alpha!r})")
    return 4.0 / p * math.acosh(1.0 / (1.0 - theta0 / alpha))


def rectangular_pulse_threshold(alpha: float, p: float, t1: float) -> float:
    """Minimum amplitude (m/s^2) of a rectangular acceleration pulse of duration t1 (s) that
    overturns a block (small alpha, linearised): a = g alpha / (1 - exp(-p t1))."""
    if t1 <= 0:
        raise ValueError(f"pulse duration t1 = {t1!r} s must be positive")
    return G * alpha / (1.0 - math.exp(-p * t1))


# ---------------------------------------------------------------------------------------------
# Single-pulse cosine (the architecture guide's pulse) and its overturning boundary


def cosine_pulse_acceleration(pga_g: float, pgv_pga_s: float, *, dt: float = 1e-3
                              ) -> tuple[np.ndarray, np.ndarray]:
    """Ground acceleration of d(t) = A - A cos(2 pi f t), t in [0, 1/f], f = 1/(2 pi kappa):
    a(t) = A (2 pi f)^2 cos(2 pi f t) with PGA = A (2 pi f)^2 = pga_g g. Returns (t s, a m/s^2)."""
    if pgv_pga_s <= 0:
        raise ValueError(f"pgv_pga_s = {pgv_pga_s!r}: must be positive (s)")
    f = 1.0 / (2.0 * math.pi * pgv_pga_s)
    w = 2.0 * math.pi * f
    pga = pga_g * G
    A = pga / (w * w)
    n = max(8, int(math.ceil((1.0 / f) / dt)))
    t = np.linspace(0.0, 1.0 / f, n + 1)
    return t, A * w * w * np.cos(w * t)


def topples_cosine(pga_g: float, pgv_pga_s: float, b: float, h: float, e: float | None = None
                   ) -> bool:
    """True when the single cosine pulse (pga_g, pgv_pga_s) overturns the block (b, h, e)."""
    geo = block_geometry(b, h, e)
    dt = min(1e-3, _MAX_PH / geo.p, pgv_pga_s * 2.0 * math.pi / 200.0)
    t, a = cosine_pulse_acceleration(pga_g, pgv_pga_s, dt=dt)
    return rocking_response(t, a, b, h, geo.restitution, tail_s=0.0, record=False).toppled


@dataclass(frozen=True)
class BoundaryPoint:
    """The overturning boundary on one PGV/PGA line.

    pga_g: lowest toppling PGA found (None when nothing up to the scan's maximum topples).
    islands: (lo, hi) PGA ranges (g) ABOVE pga_g where the block survives again ("safe islands").
    """

    pgv_pga_s: float
    pga_g: float | None
    islands: tuple[tuple[float, float], ...] = ()


def _scan(top: Callable[[float], bool], lo0: float, pga_max_g: float, scan_step_g: float,
          window_g: float, window_span_g: float) -> tuple[list[float], list[bool]]:
    """Outcomes on the coarse scan, with the stretch just below the first toppling level
    rescanned every window_g (narrow toppling windows sit just below the boundary), again below
    each earlier toppling level such a rescan finds, until one finds none."""
    levels = np.arange(lo0, pga_max_g + 1e-12, scan_step_g).tolist()
    if not levels or levels[-1] < pga_max_g:
        levels.append(pga_max_g)
    seen = dict(zip(levels, (top(x) for x in levels)))
    end = next((x for x in sorted(seen) if seen[x]), None)
    while end is not None and end > lo0 and window_g < scan_step_g:
        fine = [x for x in np.arange(max(lo0, end - window_span_g), end, window_g).tolist()
                if min(abs(x - v) for v in seen) > 1e-9]
        for x in fine:
            seen[x] = top(x)
        earlier = [x for x in fine if seen[x]]
        end = min(earlier) if earlier else None
    xs = sorted(seen)
    return xs, [seen[x] for x in xs]


def cosine_pulse_overturn_boundary(b: float, h: float, pgv_pga_values, e: float | None = None, *,
                                   pga_max_g: float = 3.0, scan_step_g: float = 0.02,
                                   tol_g: float = 1e-3, window_g: float | None = None,
                                   window_span_g: float | None = None) -> list[BoundaryPoint]:
    """Minimum toppling PGA (g) of a Housner block for single cosine pulses, one per PGV/PGA (s).

    A scan from g tan(alpha) (nothing below can even uplift it) to pga_max_g in steps of
    scan_step_g, with the window_span_g (default 2 scan steps) below its first toppling level
    rescanned every window_g (default scan_step_g / 4), and below every earlier toppling level
    that finds, finds every change of outcome; each is refined by bisection to tol_g. The first
    balanced->toppled change is the boundary; later toppled->balanced->toppled stretches are
    reported as safe islands. Stated tolerance: the boundary is exact to tol_g unless a toppling
    window narrower than window_g lies within window_span_g below it (or below a window found),
    or one narrower than scan_step_g lies further below (b 0.02, h 0.08, PGV/PGA 0.0823 s has a
    0.0045 g window from 0.2838 g that a plain 0.02 g scan misses).
    """
    geo = block_geometry(b, h, e)
    lo0 = geo.uplift_g
    wg = scan_step_g / 4.0 if window_g is None else window_g
    span = 2.0 * scan_step_g if window_span_g is None else window_span_g
    out: list[BoundaryPoint] = []
    for kappa in np.atleast_1d(np.asarray(pgv_pga_values, dtype=float)).tolist():
        def top(x: float) -> bool:
            return topples_cosine(x, kappa, b, h, geo.restitution)

        levels, results = _scan(top, lo0, pga_max_g, scan_step_g, wg, span)
        edges: list[float] = []
        for k in range(1, len(levels)):
            if results[k] != results[k - 1]:
                lo, hi = levels[k - 1], levels[k]
                r_lo = results[k - 1]
                while hi - lo > tol_g:
                    mid = 0.5 * (lo + hi)
                    if top(mid) == r_lo:
                        lo = mid
                    else:
                        hi = mid
                edges.append(0.5 * (lo + hi))
        if results[0]:
            edges.insert(0, levels[0])  # topples at uplift (cannot happen physically, kept safe)
        if not edges:
            out.append(BoundaryPoint(kappa, None))
            continue
        boundary = edges[0]
        rest = edges[1:]
        islands = tuple((rest[k], rest[k + 1] if k + 1 < len(rest) else pga_max_g)
                        for k in range(0, len(rest), 2))
        out.append(BoundaryPoint(kappa, boundary, islands))
    return out
