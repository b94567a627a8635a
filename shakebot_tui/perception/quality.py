"""Run quality of one trial from the accelerometer (pure): how closely the measured bed
acceleration reproduced the target, in the figures shake-table labs report.

Both signals go through the same zero-phase low-pass (25 Hz) on the accelerometer's grid, the
target at rest before and after its motion; the measurement is aligned to the target by the lag of
their cross-correlation (reported: a pure delay changes no peak). Then:

- pga_ratio: achieved / target PGA (like for like);
- rms_error: RMS of (achieved - target) over the motion, relative to the target's RMS;
- trac: time response assurance criterion (a . t)^2 / ((a . a)(t . t)), 1 for a perfect shape;
- sa_outside: share of the 5 %-damped pseudo-spectral accelerations over 0.05-2 s (where the
  target's is at least a fifth of its peak) that differ from the target's by more than 10 %.

A trial outside the tolerance (QualityTolerance) is flagged with the figures that missed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from shakebot_tui.perception.accel import lowpass
from shakebot_tui.perception.spectra import response_spectrum

LOWPASS_HZ = 25.0
MAX_LAG_S = 0.05
SA_PERIODS_S = np.geomspace(0.05, 2.0, 30)
SA_BAND = 0.10
SA_FLOOR = 0.2


@dataclass(frozen=True)
class QualityTolerance:
    """When a trial is flagged: |pga_ratio - 1| > pga, rms_error > rms, trac < trac, sa_outside > sa."""

    pga: float = 0.10
    rms: float = 0.35
    trac: float = 0.85
    sa: float = 0.25


@dataclass(frozen=True)
class RunQuality:
    pga_ratio: float
    rms_error: float
    trac: float
    sa_outside: float
    lag_s: float
    achieved_pga_mps2: float = math.nan   # the measured peak through the same low-pass
    flags: tuple[str, ...] = field(default_factory=tuple)

    @property
    def ok(self) -> bool:
        return not self.flags

    def verdict(self) -> str:
        """'ok' or 'flagged: <what missed>' (the row's run_quality)."""
        return "ok" if self.ok else "flagged: " + "; ".join(self.flags)

    def as_row(self) -> dict[str, object]:
        return {"run_pga_ratio": self.pga_ratio, "run_rms_error": self.rms_error, "run_trac": self.trac,
                "run_sa_outside": self.sa_outside, "run_lag_s": self.lag_s, "run_quality": self.verdict()}


def _best_lag(a: np.ndarray, b: np.ndarray, max_shift: int) -> int:
    """Shift k (samples, |k| <= max_shift) maximising sum a[i + k] b[i]."""
    best, best_k = -math.inf, 0
    n = a.size
    for k in range(-max_shift, max_shift + 1):
        lo, hi = max(0, -k), min(n, n - k)
        c = float(np.dot(a[lo + k:hi + k], b[lo:hi]))
        if c > best:
            best, best_k = c, k
    return best_k


def run_quality(target_t: np.ndarray, target_a: np.ndarray, t0: float, t_acc: np.ndarray, a_acc: np.ndarray, *,
                tolerance: QualityTolerance | None = None, settle_s: float = 0.3) -> RunQuality:
    """The run-quality figures (module doc) of a trial whose target acceleration (target_a m/s^2
    at target_t s from its start) starts at rig time t0, from the bias-free bed-axis acceleration
    a_acc (m/s^2) at times t_acc (rig clock). ValueError when the samples cannot support them (too
    few, or none during the motion)."""
    tt = np.asarray(target_t, dtype=float)
    ta = np.asarray(target_a, dtype=float)
    duration = float(tt[-1])
    tol = tolerance or QualityTolerance()
    t = np.asarray(t_acc, dtype=float)
    y = np.asarray(a_acc, dtype=float)
    if t.size < 16:
        raise ValueError(f"run quality: {t.size} accelerometer samples, at least 16 are needed")
    order = np.argsort(t, kind="stable")
    t, y = t[order], y[order]
    rate = (t.size - 1) / float(t[-1] - t[0])
    grid = np.arange(t[0], t[-1], 1.0 / rate)
    meas = lowpass(np.interp(grid, t, y), rate, min(LOWPASS_HZ, 0.4 * rate))
    tgt = lowpass(np.interp(grid - t0, tt, ta, left=0.0, right=0.0), rate, min(LOWPASS_HZ, 0.4 * rate))
    win = (grid >= t0 - 0.05) & (grid <= t0 + duration + settle_s)
    if win.sum() < 8:
        raise ValueError("run quality: the accelerometer has no samples during the motion")
    k = _best_lag(meas, tgt, int(round(MAX_LAG_S * rate)))
    shifted = np.roll(meas, -k)
    m, g = shifted[win], tgt[win]
    pga_t = float(np.max(np.abs(g)))
    pga_ratio = float(np.max(np.abs(m))) / pga_t if pga_t > 0 else math.nan
    rms_t = float(np.sqrt(np.mean(g * g)))
    rms_error = float(np.sqrt(np.mean((m - g) ** 2))) / rms_t if rms_t > 0 else math.nan
    den = float(np.dot(m, m) * np.dot(g, g))
    trac = float(np.dot(m, g) ** 2) / den if den > 0 else math.nan
    dt = 1.0 / rate
    _, sa_m = response_spectrum(m, dt, SA_PERIODS_S)
    _, sa_t = response_spectrum(g, dt, SA_PERIODS_S)
    # periods where the target has content (>= SA_FLOOR x its peak): a short pulse's Sa at 2 s is
    # a tiny number that noise and bias dominate
    keep = sa_t >= SA_FLOOR * float(np.max(sa_t))
    sa_out = float(np.mean(np.abs(sa_m[keep] / sa_t[keep] - 1.0) > SA_BAND)) if keep.any() else math.nan
    flags = []
    if not abs(pga_ratio - 1.0) <= tol.pga:
        flags.append(f"PGA ratio {pga_ratio:.3f} (allowed 1 +/- {tol.pga:.2f})")
    if not rms_error <= tol.rms:
        flags.append(f"RMS error {rms_error:.0%} (allowed {tol.rms:.0%})")
    if not trac >= tol.trac:
        flags.append(f"TRAC {trac:.3f} (at least {tol.trac:.2f})")
    if not sa_out <= tol.sa:
        flags.append(f"Sa outside +/-{SA_BAND:.0%} at {sa_out:.0%} of periods (allowed {tol.sa:.0%})")
    return RunQuality(pga_ratio, rms_error, trac, sa_out, k / rate, float(np.max(np.abs(m))), tuple(flags))
