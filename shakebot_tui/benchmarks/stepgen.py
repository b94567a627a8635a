"""Step generation benchmark: speed against real time and a naive per-step solver, and position
error against the original Shakebot method (velocity held for 5 ms, step rate = |v|/step, no step
counting), all measured in this process on the same motions."""

from __future__ import annotations

import math
import time
from typing import Callable, TypeVar

import numpy as np
from scipy.optimize import brentq

from drivers.rigconfig import Mechanics
from shakebot_tui.benchmarks import BenchResult
from shakebot_tui.motion.pulses import cosine_pulse
from shakebot_tui.motion.stepgen import StepSchedule, generate_steps, step_error
from shakebot_tui.motion.trajectory import Trajectory

HOLD_S = 0.005  # the original software's velocity update period


def synthetic_record(duration_s: float = 60.0, peak_velocity_mps: float = 0.5, *,
                     dt: float = 1e-3, seed: int = 7) -> Trajectory:
    """A deterministic broadband (0.3-8 Hz) record-like motion with a sin^2 envelope, scaled
    to the given peak velocity; starts and ends at rest. Its displacement is the exact trapezoid
    integral of its velocity."""
    rng = np.random.default_rng(seed)
    n = int(round(duration_s / dt)) + 1
    t = np.arange(n) * dt
    v = np.zeros(n)
    for f in rng.uniform(0.3, 8.0, 40):
        v += np.sin(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi)) / f
    v *= np.sin(np.pi * t / t[-1]) ** 2
    v *= peak_velocity_mps / np.max(np.abs(v))
    x = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * dt)])
    # remove the end offset smoothly (quintic smooth step keeps v = 0 at both ends)
    u = t / t[-1]
    x_end = x[-1]
    x = x - x_end * u ** 3 * (10 - 15 * u + 6 * u * u)
    v = v - x_end * 30 * u * u * (1 - u) ** 2 / t[-1]
    return Trajectory(t, x, v, np.gradient(v, dt), "record", {"name": "synthetic", "seed": seed})


def naive_generate_steps(traj: Trajectory, step_m: float, *, t_start: float = 0.0,
                         t_end: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Baseline: a plain Python loop over grid intervals, one scipy brentq per step (with the
    same split at interior extrema, so it is just as exact), over [t_start, t_end]."""
    h = traj.dt
    c0, c1, c2, c3 = (list((c / step_m).tolist()) for c in traj.cubic_coefficients())
    i0 = int(t_start / h)
    n_int = len(c0) if t_end is None else min(len(c0), int(t_end / h))
    times: list[float] = []
    dirs: list[int] = []
    m = math.floor(c0[i0] + 0.5)
    for i in range(i0, n_int):
        a0, a1, a2, a3 = c0[i], c1[i], c2[i], c3[i]

        def p(u: float) -> float:
            return a0 + u * (a1 + u * (a2 + u * a3))

        pts = [0.0]
        A, B, C = 3 * a3, 2 * a2, a1
        if A != 0.0:
            disc = B * B - 4 * A * C
            if disc > 0:
                sq = math.sqrt(disc)
                pts += sorted(r for r in ((-B - sq) / (2 * A), (-B + sq) / (2 * A)) if 0 < r < 1)
        elif B != 0.0 and 0 < -C / B < 1:
            pts.append(-C / B)
        pts.append(1.0)
        for lo, hi in zip(pts, pts[1:]):
            m_hi = math.floor(p(hi) + 0.5)
            while m != m_hi:
                d = 1 if m_hi > m else -1
                level = m + 0.5 * d
                try:
                    u = brentq(lambda s: p(s) - level, lo, hi, xtol=1e-12)
                except ValueError:
                    u = hi
                times.append((i + u) * h)
                dirs.append(d)
                m += d
    return np.asarray(times), np.asarray(dirs, dtype=np.int8)


def hold_method_steps(traj: Trajectory, step_m: float, *, hold_s: float = HOLD_S) -> StepSchedule:
    """Pulses the original method would emit: every hold_s the velocity v(t_k) is sampled and
    held, the pulse rate set to |v_k|/step with DIR = sign(v_k); the pulse train keeps its phase
    across updates (the kindest assumption for it) and nothing counts steps."""
    tk = np.arange(0.0, traj.duration_s, hold_s)
    vk = traj.velocity(tk)
    fk = np.abs(vk) / step_m
    phase = np.concatenate([[0.0], np.cumsum(fk * hold_s)])
    n0 = np.floor(phase[:-1])
    cnt = (np.floor(phase[1:]) - n0).astype(np.int64)
    w = np.repeat(np.arange(tk.size), cnt)
    starts = np.cumsum(cnt) - cnt
    j = np.arange(cnt.sum()) - starts[w] + 1  # 1..cnt in each window
    times = tk[w] + (n0[w] + j - phase[:-1][w]) / fk[w]
    dirs = np.where(vk[w] >= 0, 1, -1).astype(np.int8)
    return StepSchedule(times, dirs, step_m)


T = TypeVar("T")


def _best_time(fn: Callable[[], T], repeats: int) -> tuple[float, T]:
    """(the shortest wall time of max(1, repeats) calls of fn, s; the last call's result)."""
    t0 = time.perf_counter()
    out = fn()
    best = time.perf_counter() - t0
    for _ in range(repeats - 1):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def _errors(sched: StepSchedule, traj: Trajectory) -> tuple[float, float]:
    """(max |stepped - ideal| during the motion, |stepped - ideal| at the end), m."""
    _, err = step_error(sched, traj)
    end = traj.duration_s
    from shakebot_tui.motion.stepgen import stepped_position

    final = abs(float(stepped_position(sched, end)) - float(traj.position(end)))
    return float(np.max(np.abs(err))), final


def run(quick: bool = False) -> list[BenchResult]:
    step = Mechanics().step_m
    duration = 10.0 if quick else 60.0
    rec = synthetic_record(duration, 0.5)
    repeats = 2 if quick else 5
    ours_s, sched = _best_time(lambda: generate_steps(rec, step), repeats)
    n = len(sched)
    slice_s = 1.0 if quick else 3.0
    mid = 0.5 * (duration - slice_s)  # the busy middle of the record
    naive_repeats = 2 if quick else 3  # best-of for both sides, so load affects them alike
    naive_s, (nt, _) = _best_time(
        lambda: naive_generate_steps(rec, step, t_start=mid, t_end=mid + slice_s), naive_repeats)
    ours_rate = n / ours_s
    naive_rate = max(len(nt), 1) / naive_s
    res = [
        BenchResult("stepgen.real_time_factor", duration / ours_s, "x real time",
                    "real time", 1.0, duration / ours_s,
                    f"{duration:.0f} s record, peak 0.5 m/s, {n} steps in {ours_s * 1e3:.1f} ms "
                    f"(best of {repeats})"),
        BenchResult("stepgen.steps_per_s", ours_rate, "steps/s",
                    "naive per-step brentq", naive_rate, ours_rate / naive_rate,
                    f"naive timed on {slice_s:g} s from t = {mid:g} s ({len(nt)} steps, best of "
                    f"{naive_repeats}), extrapolated per step"),
    ]
    pulse = cosine_pulse(0.5, 0.1)  # 0.49 m/s, 4.9 m/s^2, the table's velocity edge
    for label, traj in (("record", rec), ("pulse", pulse)):
        ours = generate_steps(traj, step)
        hold = hold_method_steps(traj, step)
        e_ours, f_ours = _errors(ours, traj)
        e_hold, f_hold = _errors(hold, traj)
        res.append(BenchResult(
            f"stepgen.max_error_{label}", e_ours * 1e6, "um", "5 ms velocity hold", e_hold * 1e6,
            e_hold / e_ours if e_ours > 0 else None,
            f"half a step = {step / 2 * 1e6:.1f} um; hold method ends {f_hold * 1e3:.2f} mm off "
            f"(ours {f_ours * 1e6:.1f} um)"))
    pgas = (0.1, 1.2) if quick else (0.05, 0.3, 0.7, 1.2)
    kappas = (0.02, 0.2) if quick else (0.02, 0.06, 0.12, 0.2)
    grid = [cosine_pulse(a, k) for a in pgas for k in kappas]
    res.append(_worst_row("stepgen.max_error_pulse_grid", grid, step,
                          f"{len(grid)} cosine pulses, PGA {pgas[0]}-{pgas[-1]} g x PGV/PGA "
                          f"{kappas[0]}-{kappas[-1]} s"))
    if not quick:
        recs = _shared_records()
        if recs:
            res.append(_worst_row("stepgen.max_error_shared_records", recs, step,
                                  f"{len(recs)} PEER records ({', '.join(r.meta['name'][:5] for r in recs)})"))
    return res


def _worst_row(name: str, trajs: list[Trajectory], step: float, what: str) -> BenchResult:
    """Worst error over several motions; ours also checked against step/2 + |v| 1 us."""
    worst_ours = worst_hold = excess = 0.0
    for traj in trajs:
        ours = generate_steps(traj, step)
        t, err = step_error(ours, traj)
        worst_ours = max(worst_ours, float(np.max(np.abs(err))))
        excess = max(excess, float(np.max(np.abs(err) - step / 2 - np.abs(traj.velocity(t)) * 1e-6)))
        worst_hold = max(worst_hold, _errors(hold_method_steps(traj, step), traj)[0])
    verdict = "within" if excess <= 1e-12 else f"EXCEEDS by {excess:.2e} m"
    return BenchResult(name, worst_ours * 1e6, "um", "5 ms velocity hold", worst_hold * 1e6,
                       worst_hold / worst_ours if worst_ours > 0 else None,
                       f"{what}; ours {verdict} step/2 + |v| 1 us")


def _shared_records() -> list[Trajectory]:
    """The PEER records shipped with the tests (or ../shared/records beside the checkout)."""
    from pathlib import Path

    from shakebot_tui.motion.processing import record_trajectory
    from shakebot_tui.motion.records import read_record

    root = Path(__file__).resolve().parents[2]
    for folder in (root / "tests" / "data", root.parent / "shared" / "records"):
        files = sorted(folder.glob("RSN*.AT2")) if folder.is_dir() else []
        if files:
            return [record_trajectory(read_record(f)) for f in files]
    return []
