"""Exact step schedules: the time of every motor step, so the stepped position is the commanded
position rounded to the nearest step at every instant (Klipper's itersolve idea, vectorised).

With c(t) = gamma * x(t) / step (the commanded position in steps, x = the trajectory's cubic
Hermite interpolant), the stepped count is n(t) = floor(c(t) + 1/2). A step happens exactly when
c(t) crosses a half-step boundary k + 1/2: upwards -> +1, downwards -> -1. So

    |n(t) step - gamma x(t)| <= step / 2   at every t   (never accumulates)

up to the root-solver tolerance (< 1 ns). Every interval's interior extrema are found in closed
form (the derivative is a quadratic), which splits the motion into monotonic pieces; the crossings
of each piece are solved together with a bracketed Newton iteration on the cubic.

A reversal that just touches a boundary yields a +1/-1 pair at (nearly) the same instant; such
pairs closer than `merge_s` (default 2 us) are cancelled: the extra error that leaves is below
|v| x 1 us (near a reversal the overshoot is a dt^2/8 while |v| = a dt/2).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from shakebot_tui.motion.trajectory import Trajectory, cubic_extrema

MERGE_S = 2e-6  # s: opposite steps closer than this cancel (a reversal grazing a boundary)
MAX_STEPS = 20_000_000  # a schedule holding more is refused (~1 h at the 0.5 m/s step rate)
_U_TOL = 1e-10  # solver tolerance in the interval variable u (x 1 ms = 0.1 ps)
_F_TOL = 1e-9   # solver tolerance in steps

FloatArray = NDArray[np.float64]


class StepLimitError(ValueError):
    """The trajectory needs more steps than generate_steps' max_steps (`count` is the estimate)."""

    def __init__(self, count: float, max_steps: int) -> None:
        self.count = count
        self.max_steps = max_steps
        super().__init__(f"the motion needs about {count:.3g} steps; at most {max_steps} are "
                         f"generated (lower the amplitude or the duration)")


@dataclass(frozen=True, eq=False)
class StepSchedule:
    """Step times (s, non-decreasing, relative to the clock origin t0 given to generate_steps),
    directions (+1 / -1, int8) and the step size (m)."""

    times_s: np.ndarray
    dirs: np.ndarray
    step_m: float

    def __len__(self) -> int:
        return int(self.times_s.size)

    @property
    def n_steps(self) -> int:
        return int(self.times_s.size)

    @property
    def net_steps(self) -> int:
        return int(np.sum(self.dirs, dtype=np.int64))

    def max_step_rate_hz(self) -> float:
        """1 / shortest interval between consecutive steps (0 if fewer than 2 steps)."""
        if self.times_s.size < 2:
            return 0.0
        d = np.diff(self.times_s)
        m = float(np.min(d))
        return float("inf") if m <= 0 else 1.0 / m

    def shifted(self, dt: float) -> "StepSchedule":
        """The same steps dt seconds later."""
        return StepSchedule(self.times_s + dt, self.dirs, self.step_m)

    def between(self, t_from: float, t_to: float) -> "StepSchedule":
        """The steps with t_from <= time < t_to (a chunk for streaming to the step output)."""
        i, j = np.searchsorted(self.times_s, [t_from, t_to], side="left")
        return StepSchedule(self.times_s[i:j], self.dirs[i:j], self.step_m)


def _cubic(c0: FloatArray, c1: FloatArray, c2: FloatArray, c3: FloatArray,
           u: FloatArray) -> FloatArray:
    return c0 + u * (c1 + u * (c2 + u * c3))


def _dcubic(c1: FloatArray, c2: FloatArray, c3: FloatArray, u: FloatArray) -> FloatArray:
    return c1 + u * (2.0 * c2 + u * 3.0 * c3)


def _solve(c0: FloatArray, c1: FloatArray, c2: FloatArray, c3: FloatArray, level: FloatArray,
           lo: FloatArray, hi: FloatArray, rising: NDArray[np.bool_]) -> FloatArray:
    """u in [lo, hi] with cubic(u) = level, the cubic monotonic on [lo, hi].

    Three plain Newton steps from the chord's guess on the whole array (quadratic convergence:
    enough almost everywhere), then a bracketed Newton/bisection on whatever is left."""
    flo = _cubic(c0, c1, c2, c3, lo) - level
    fhi = _cubic(c0, c1, c2, c3, hi) - level
    den = fhi - flo
    with np.errstate(divide="ignore", invalid="ignore"):
        u = lo - flo * (hi - lo) / den
        u = np.where(np.isfinite(u), np.clip(u, lo, hi), 0.5 * (lo + hi))
        for _ in range(3):
            un = u - (_cubic(c0, c1, c2, c3, u) - level) / _dcubic(c1, c2, c3, u)
            u = np.where((un >= lo) & (un <= hi), un, u)
    f = _cubic(c0, c1, c2, c3, u) - level
    left = np.nonzero(~(np.abs(f) < _F_TOL))[0]
    if left.size:
        u[left] = _solve_bracketed(c0[left], c1[left], c2[left], c3[left], level[left],
                                   lo[left].copy(), hi[left].copy(), rising[left])
    return u


def _solve_bracketed(c0: FloatArray, c1: FloatArray, c2: FloatArray, c3: FloatArray,
                     level: FloatArray, lo: FloatArray, hi: FloatArray,
                     rising: NDArray[np.bool_]) -> FloatArray:
    """Bracketed Newton with bisection fallback (robust near extrema where the slope -> 0)."""
    u = 0.5 * (lo + hi)
    active = np.arange(u.size)
    for _ in range(100):
        if active.size == 0:
            break
        a0, a1, a2, a3 = c0[active], c1[active], c2[active], c3[active]
        ua, la, ha, lv, rs = u[active], lo[active], hi[active], level[active], rising[active]
        f = _cubic(a0, a1, a2, a3, ua) - lv
        # keep the bracket: f > 0 on the far side of a rising root, f < 0 for a falling one
        beyond = (f > 0) == rs
        ha = np.where(beyond, ua, ha)
        la = np.where(beyond, la, ua)
        d = _dcubic(a1, a2, a3, ua)
        with np.errstate(divide="ignore", invalid="ignore"):
            un = ua - f / d
        bad = ~((un > la) & (un < ha))
        un = np.where(bad, 0.5 * (la + ha), un)
        done = (np.abs(f) < _F_TOL) | ((ha - la) < _U_TOL)
        un = np.where(np.abs(f) < _F_TOL, ua, un)  # converged: keep the point that met the tolerance
        u[active], lo[active], hi[active] = un, la, ha
        active = active[~done]
    return u


def _cancel_grazing_pairs(times: np.ndarray, dirs: np.ndarray,
                          merge_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Drop +1/-1 pairs closer than merge_s (a reversal grazing a half-step boundary)."""
    while times.size >= 2:
        cand = np.nonzero((dirs[1:] != dirs[:-1]) & (np.diff(times) < merge_s))[0]
        if cand.size == 0:
            break
        keep = np.ones(times.size, bool)
        last = -2
        for j in cand.tolist():  # greedy, non-overlapping pairs
            if j > last + 1:
                keep[j] = keep[j + 1] = False
                last = j
        times, dirs = times[keep], dirs[keep]
    return times, dirs


Cubics = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]  # c0..c3 per interval, local u in [0, 1]


def _monotonic_pieces(c: Cubics) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Breakpoints (interval index, local u, value) in time order: every interval start, its
    interior extrema (closed form; few) and the end of the last interval. Each piece between two
    breakpoints is monotonic."""
    c0, c1, c2, c3 = c
    nint = c0.size
    ei, eu = cubic_extrema(c1, c2, c3)
    o = np.lexsort((eu, ei))
    ei, eu = ei[o], eu[o]
    per = np.bincount(ei, minlength=nint) if ei.size else np.zeros(nint, np.int64)
    cnt_b = 1 + per
    first = np.cumsum(cnt_b) - cnt_b  # slot of each interval's start
    nb = int(cnt_b.sum()) + 1
    bi = np.empty(nb, np.int64)
    bi[:-1] = np.repeat(np.arange(nint, dtype=np.int64), cnt_b)
    bi[-1] = nint - 1
    bu = np.zeros(nb)
    bu[-1] = 1.0
    val = np.empty(nb)
    val[first] = c0
    val[-1] = c0[-1] + c1[-1] + c2[-1] + c3[-1]
    if ei.size:
        start_of = np.searchsorted(ei, ei, side="left")  # rank of each extremum in its interval
        slot = first[ei] + 1 + (np.arange(ei.size) - start_of)
        bu[slot] = eu
        val[slot] = _cubic(c0[ei], c1[ei], c2[ei], c3[ei], eu)
    return bi, bu, val


def _half_step_crossings(c: Cubics, bi: np.ndarray, bu: np.ndarray, val: np.ndarray
                         ) -> tuple[np.ndarray, np.ndarray]:
    """(local times iv + u in intervals, directions +1/-1) of every half-step level the monotonic
    pieces cross, in time order (a step is taken where the position crosses m + 1/2)."""
    c0, c1, c2, c3 = c
    m = np.floor(val + 0.5).astype(np.int64)
    dm = np.diff(m)
    seg = np.nonzero(dm)[0]  # pieces with at least one crossing
    if seg.size == 0:
        return np.zeros(0), np.zeros(0, np.int8)
    cnt = np.abs(dm[seg])
    total = int(cnt.sum())
    rep = np.repeat(np.arange(seg.size), cnt)
    starts = np.cumsum(cnt) - cnt
    kk = np.arange(total) - starts[rep]  # 0 .. cnt-1 within each piece
    s = seg[rep]
    rising = dm[s] > 0
    level = np.where(rising, m[s] + kk + 0.5, m[s] - kk - 0.5)
    iv = bi[s]
    lo = bu[s].copy()
    # a piece ends at the next breakpoint: same interval, or the next interval's u = 0 (= u 1 here)
    hi = np.where(bi[s + 1] == iv, bu[s + 1], 1.0)
    u = _solve(c0[iv], c1[iv], c2[iv], c3[iv], level, lo, hi, rising)
    return iv + u, np.where(rising, 1, -1).astype(np.int8)


def generate_steps(traj: Trajectory, step_m: float, *, gamma: float = 1.0, t0: float = 0.0,
                   merge_s: float = MERGE_S, max_steps: int | None = MAX_STEPS) -> StepSchedule:
    """Every step time of `traj` commanded as gamma * x(t), with step size `step_m` (m).

    Returns times on the clock where the trajectory starts at `t0` (times_s = t0 + t_traj).
    Raises StepLimitError (before allocating anything per step) when the motion's total travel
    exceeds max_steps steps.
    """
    step = float(step_m)
    if not np.isfinite(step) or step <= 0:
        raise ValueError(f"step_m = {step_m!r}: must be a finite number > 0 m")
    g = float(gamma)
    if not np.isfinite(g) or g <= 0:
        raise ValueError(f"gamma = {gamma!r}: must be a finite number > 0")
    k = g / step
    c0, c1, c2, c3 = (c * k for c in traj.cubic_coefficients())  # in steps, local u in [0, 1]
    cubics = (c0, c1, c2, c3)
    bi, bu, val = _monotonic_pieces(cubics)
    if max_steps is not None:  # each piece is monotonic: its crossings are ~ its change in steps
        with np.errstate(over="ignore", invalid="ignore"):
            travel = float(np.sum(np.abs(np.diff(val))))
        if not travel <= max_steps:
            raise StepLimitError(travel, max_steps)
    local, dirs = _half_step_crossings(cubics, bi, bu, val)
    if local.size == 0:
        return StepSchedule(np.zeros(0), np.zeros(0, np.int8), step)
    times = np.maximum.accumulate(local * traj.dt)
    times, dirs = _cancel_grazing_pairs(times, dirs, merge_s)
    return StepSchedule(times + float(t0), dirs, step)


def stepped_position(schedule: StepSchedule, t: np.ndarray | float) -> np.ndarray:
    """Bed position (m, relative to the start) produced by the schedule at clock times t.
    A step at time t_k counts from t_k on."""
    cum = np.concatenate([[0], np.cumsum(schedule.dirs, dtype=np.int64)])
    idx = np.searchsorted(schedule.times_s, np.asarray(t, dtype=np.float64), side="right")
    return cum[idx] * schedule.step_m


def step_error(schedule: StepSchedule, traj: Trajectory, *, gamma: float = 1.0, t0: float = 0.0,
               oversample: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """(times, stepped - ideal) on a dense set of instants: `oversample` points per grid
    interval plus both sides (1 ns) of every step. Ideal = gamma * x(t - t0)."""
    h = traj.dt
    dense = np.arange(traj.n * oversample) * (h / oversample)
    ts = schedule.times_s - t0
    tt = np.concatenate([dense, ts, ts - 1e-9])
    tt = tt[(tt >= 0) & (tt <= traj.duration_s)]
    err = stepped_position(schedule, tt + t0) - gamma * traj.position(tt)
    return tt + t0, err


def max_step_error_m(schedule: StepSchedule, traj: Trajectory, *, gamma: float = 1.0,
                     t0: float = 0.0) -> float:
    """max |stepped - ideal| over step_error's instants, m."""
    _, err = step_error(schedule, traj, gamma=gamma, t0=t0)
    return float(np.max(np.abs(err))) if err.size else 0.0
