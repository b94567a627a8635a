"""Step shaping: place the steps so their quantisation error lands where the identified table does
not pass it (pure maths, SI units).

Rounding to the nearest step (motion.stepgen) keeps the stepped position within half a step of
the command, but the error it leaves is a staircase at the step rate: where a motion is slow (the
start and turning points of a pulse, where its peak acceleration is) steps come at tens to a few
hundred per second, right at the belt's resonance, and each one rings the table (about
step x (2 pi f_n)^2 of acceleration; +8 % PGA at 0.1 g on the shipped 30 Hz table).

Shaping is a noise-shaping quantiser against the identified plant. On a tick grid (TICK_S) it
decides, tick by tick, how many steps (-2..+2) to take so that the bed-side reference u (the
motor position through the model's belt dead band, a play operator: the gap is part of the
quantiser, not an afterthought) follows the drive r, judged by what the table does with the error
e = u - r: the bed's position error and its acceleration error through the identified plant and a
30 Hz low-pass (the band the 25 Hz fidelity measure sees). Each decision minimises the weighted
error the next HORIZON_S would see if e were held for HOLD_TICKS and zero after; that is a
closed form (the desired u is r minus a fixed linear function of the weighting filter's state), so
a tick costs a few dozen multiplications. The error is pushed up to where the plant and the
measure do not pass it: the steps dither back and forth where the motion is slow, a
high-frequency buzz the belt's resonance and the driver's lag filter out.

What the motor is asked to do stays a motor's: two steps in one tick only where the drive itself
moves at half a step per tick or faster (and then in its direction), no reversal within
REVERSAL_TICKS of the last (dither at 1 kHz at most) and none against a drive faster than
SLOW_STEPS_PER_TICK. Without these the shaper found schedules that buzz at 5 kHz or burst 16 steps
back and forth within a millisecond, whose windowed acceleration (what the simulator's lost-step
model, and a real motor's torque, see) is far past what the motor gives: steps were lost and the
bed went off by hundreds of per cent on the simulator's true bed (benchmarks.coverage).

Bounds (tests/test_motion_shaping.py holds them on random motions and plants): the bed-side
reference stays within MAX_ERROR_STEPS of the drive at every tick, the schedule ends exactly at the
drive's final position, and it never takes more than 2 steps per tick (steps >= TICK_S / 2 apart,
so the step drivers' pulse and reversal spacing always holds).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy import signal
from scipy.linalg import expm

from shakebot_tui.motion.dynamics import PlantModel
from shakebot_tui.motion.stepgen import StepSchedule
from shakebot_tui.motion.trajectory import Trajectory

TICK_S = 1e-4              # decision grid, s (10 kHz)
HORIZON_S = 0.2            # how far ahead a decision's weighted error is counted, s
HOLD_TICKS = 5             # a decision's error is assumed held this many ticks
WEIGHT_LOWPASS_HZ = 30.0   # the acceleration error is weighted through this low-pass
TAIL_S = 0.05              # after the drive ends: the shaper settles, then steps to the exact end
MAX_ERROR_STEPS = 2.0      # |u - r| never exceeds this (steps); asserted by the tests
REVERSAL_TICKS = 5         # ticks between two reversals at least (the dither stays at or below 1 kHz)
FAST_STEPS_PER_TICK = 0.5  # two steps in one tick only where the drive itself moves this fast
SLOW_STEPS_PER_TICK = 0.1  # a reversal against the drive's own direction only where it is slower than this
GAP_STEP = 0.25            # steps of bed-side error that move the motor into the dead band towards it
ACCEL_WINDOW = 16          # steps a window of the torque check (a stepper's load sees the mean over a few)
TORQUE_SHARE = 0.9         # of the torque acceleration a dither step may demand
RUNAWAY_STEPS = 1.9        # ... unless the bed side would fall this far behind a drive that moves


@dataclass(frozen=True)
class _Weights:
    """The weighting filter discretised at the tick (x' = Ad x + Bd e) and the decision's gains:
    the desired u is r - (G . x) / S2."""

    Ad: tuple[tuple[float, ...], ...]
    Bd: tuple[float, ...]
    G: tuple[float, ...]
    S2: float


def _weighting(model: PlantModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, Cw) of the continuous weighting filter: the plant's shape S behind a 2nd-order
    Butterworth low-pass; outputs the bed's position error and its acceleration error / wn^2."""
    wn = 2.0 * math.pi * model.natural_freq_hz
    wc = 2.0 * math.pi * WEIGHT_LOWPASS_HZ
    den = np.polymul(np.polymul([model.lag_s, 1.0], [1.0, 2.0 * model.damping_ratio * wn, wn * wn]),
                     [1.0, math.sqrt(2.0) * wc, wc * wc])
    A, B, C, _ = signal.tf2ss([wn * wn * wc * wc], den)
    # relative degree >= 3, so the acceleration output is C A^2 x (no feedthrough)
    return A, B[:, 0], np.vstack([C, C @ A @ A / (wn * wn)])


@lru_cache(maxsize=32)
def _weights(fn: float, zeta: float, lag: float, tick: float) -> _Weights:
    A, B, Cw = _weighting(PlantModel(fn, zeta, lag))
    n = A.shape[0]
    M = np.zeros((n + 1, n + 1))
    M[:n, :n], M[:n, n] = A * tick, B * tick
    E = expm(M)
    Ad, Bd = E[:n, :n], E[:n, n]
    K = max(1, int(round(HORIZON_S / tick)))
    P = np.eye(n)
    CA = np.empty((K + 1, Cw.shape[0], n))       # Cw Ad^k
    H = np.empty((K + 1, Cw.shape[0]))           # impulse response Cw Ad^k Bd
    for k in range(K + 1):
        CA[k], H[k] = Cw @ P, Cw @ P @ Bd
        P = Ad @ P
    csum = np.cumsum(H, axis=0)
    # the weighted error at tick n + k of an error e held for HOLD_TICKS from tick n: e * p_k
    p = np.array([csum[k - 1] - (csum[k - 1 - HOLD_TICKS] if k - 1 - HOLD_TICKS >= 0 else 0.0)
                  for k in range(1, K + 1)])
    G = np.einsum("ko,kon->n", p, CA[1:])
    return _Weights(tuple(tuple(float(v) for v in row) for row in Ad), tuple(float(v) for v in Bd),
                    tuple(float(v) for v in G), float(np.sum(p * p)))


def shaped_steps(drive: Trajectory, step_m: float, model: PlantModel, *, gamma: float = 1.0,
                 first_dir: int = 1, tick_s: float = TICK_S, accel_limit_mps2: float = math.inf) -> StepSchedule:
    """The step schedule of `drive` (the bed-side motion wanted, m, from 0) shaped against `model`
    (module doc). step_m: metres per motor step as commanded; a step moves the bed-side reference
    step_m / gamma through the model's dead band, its gap taken up in first_dir (+1 / -1: the
    engine's approach to the start). Times on the drive's clock (0 = its start).
    accel_limit_mps2: what the motor's torque gives (m/s^2); a dither step whose windowed
    commanded acceleration (ACCEL_WINDOW steps a window, as a stepper's torque sees it) would pass
    it is not taken."""
    if not (math.isfinite(step_m) and step_m > 0 and math.isfinite(gamma) and gamma > 0):
        raise ValueError(f"step_m = {step_m!r}, gamma = {gamma!r}: both must be finite and > 0")
    w = _weights(model.natural_freq_hz, model.damping_ratio, model.lag_s, tick_s)
    step_bed = step_m / gamma
    n_ticks = int(math.ceil((drive.duration_s + TAIL_S) / tick_s)) + 1
    t = np.arange(n_ticks) * tick_s
    h = 0.5 * model.backlash_m / step_bed
    u0 = -h * (1 if first_dir >= 0 else -1)
    r = (drive.position(np.minimum(t, drive.duration_s)) / step_bed + u0).tolist()
    times, dirs, m, u = _run(w, r, h, u0, tick_s, accel_limit_mps2 / step_m)
    # the end: approach the final position in the take-up direction, so the bed-side reference
    # rests on the drive's end (within half a step) with the gap where the next motion expects it
    s0 = 1 if first_dir >= 0 else -1
    m_end = int(round(r[-1] + h * s0))
    if m != m_end or abs(u - (m_end - h * s0)) > 1e-9:
        # from far enough back that the last steps take up the whole dead band (it may pass a step)
        via, cur, path = m_end - s0 * (1 + int(math.floor(2.0 * h))), m, []
        while cur != via:
            cur += 1 if via > cur else -1
            path.append(cur)
        while cur != m_end:
            cur += s0
            path.append(cur)
        t_end = t[-1]
        for k, target in enumerate(path, start=1):
            times.append(t_end + 0.5 * k * tick_s)
            dirs.append(1 if target > m else -1)
            m = target
    return StepSchedule(np.asarray(times, dtype=float), np.asarray(dirs, dtype=np.int8), step_m)


def _window_accel(times: list[float], pos: list[int], t_new: float, m_new: int,
                  pending: tuple[float, int] | None = None) -> float:
    """The commanded acceleration (steps/s^2) of two consecutive ACCEL_WINDOW-step windows ending
    with a step to m_new at t_new (after `pending`, a step not yet in the lists); 0 when they span a
    rest (not a demand)."""
    n = ACCEL_WINDOW
    extra = 1 if pending is not None else 0
    if len(times) + extra < 2 * n:
        return 0.0

    def at(k: int) -> tuple[float, int]:     # the k-th step before the new one (k >= 1)
        if extra and k == 1:
            assert pending is not None
            return pending
        return times[-(k - extra)], pos[-(k - extra)]

    t1, p1 = at(n)
    t0, p0 = at(2 * n)
    span = 0.5 * (t_new - t0)
    if span > 0.05 or span <= 0.0:
        return 0.0
    v1 = (m_new - p1) / max(t_new - t1, 1e-9)
    v0 = (p1 - p0) / max(t1 - t0, 1e-9)
    return abs(v1 - v0) / span


def _too_hard(times: list[float], pos: list[int], t: float, m: int, dm: int, tick: float, limit: float) -> bool:
    """Whether any step of the move (dm steps from m at tick time t, half a tick apart) demands a
    windowed acceleration beyond `limit` (steps/s^2)."""
    if limit == math.inf:
        return False
    s = 1 if dm > 0 else -1
    if _window_accel(times, pos, t, m + s) > limit:
        return True
    return abs(dm) == 2 and _window_accel(times, pos, t + 0.5 * tick, m + 2 * s, pending=(t, m + s)) > limit


def _run(w: _Weights, r: list[float], h: float, u0: float, tick: float,
         accel_limit: float = math.inf) -> tuple[list[float], list[int], int, float]:
    """The tick loop (module doc): (step times, directions, final motor position, final u).
    accel_limit: steps/s^2 a dither step's windowed acceleration may not pass."""
    Ad, Bd, G, inv = w.Ad, w.Bd, w.G, 1.0 / w.S2
    nx = len(Bd)
    x = [0.0] * nx
    m, u = 0, u0
    times: list[float] = []
    dirs: list[int] = []
    pos: list[int] = []            # the motor position after each step (for the torque check)
    last_dir, last_rev = 0, -REVERSAL_TICKS
    prev = r[0]
    for i, ri in enumerate(r):
        want = ri - inv * sum(G[j] * x[j] for j in range(nx))
        best_dm, best_u, best_e = 0, u, abs(u - want)
        fast = ri - prev          # the drive's own steps this tick: two at once only with it, at speed
        prev = ri
        for dm in (1, -1, 2, -2):
            if dm * last_dir < 0 and (i - last_rev < REVERSAL_TICKS or (abs(fast) > SLOW_STEPS_PER_TICK
                                                                         and dm * fast < 0)):
                continue        # no reversal soon after the last, nor against a drive at speed (module doc)
            if abs(dm) == 2 and not (dm * fast > FAST_STEPS_PER_TICK or dm * last_dir < 0):
                continue        # two at once: with a fast drive, or to cross the dead band at a reversal
            mm = m + dm
            if not (dm * fast > 0 and abs(u - want) > RUNAWAY_STEPS) and _too_hard(times, pos, i * tick, m, dm,
                                                                                 tick, accel_limit):
                continue        # a step the torque could not follow (unless the drive itself runs away)
            uu = mm - h if u < mm - h else (mm + h if u > mm + h else u)
            e = abs(uu - want)
            # a step that only moves the motor across the dead band (the bed side stays) is taken
            # when the bed side must go that way: it is what lets it follow after a reversal
            into_gap = uu == u and best_dm == 0 and dm * (want - u) > GAP_STEP
            if e < best_e - 1e-12 or into_gap:
                best_dm, best_u, best_e = dm, uu, e
        if best_dm:
            s = 1 if best_dm > 0 else -1
            if s != last_dir:
                last_dir, last_rev = s, i
            ti = i * tick
            for k in range(abs(best_dm)):
                times.append(ti + 0.5 * k * tick)
                dirs.append(s)
                pos.append(m + s * (k + 1))
            m += best_dm
            u = best_u
        e = u - ri
        x = [sum(Ad[a][b] * x[b] for b in range(nx)) + Bd[a] * e for a in range(nx)]
    return times, dirs, m, u
