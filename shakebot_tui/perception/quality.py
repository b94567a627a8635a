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
from scipy import signal

from shakebot_tui.perception.accel import lowpass
from shakebot_tui.perception.resample import regular_samples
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


def _best_lag(a: np.ndarray, b: np.ndarray, max_shift: int) -> float:
    """Shift k (samples, |k| <= max_shift, fractional) maximising sum a[i + k] b[i]: the best
    whole-sample shift refined by a parabola through its neighbours' correlations (an alignment to
    the nearest sample is up to half a sample off: 9 degrees at 10 Hz on a 200 Hz sensor, several
    per cent of RMS error that the table did not make)."""
    n = a.size
    shifts = np.arange(-max_shift, max_shift + 1)
    corr = np.empty(shifts.size)
    for i, k in enumerate(shifts.tolist()):
        lo, hi = max(0, -k), min(n, n - k)
        corr[i] = float(np.dot(a[lo + k:hi + k], b[lo:hi]))
    i = int(np.argmax(corr))
    if 0 < i < corr.size - 1:
        c0, c1, c2 = corr[i - 1], corr[i], corr[i + 1]
        den = c0 - 2.0 * c1 + c2
        if den < 0.0:
            return float(shifts[i]) + float(np.clip(0.5 * (c0 - c2) / den, -0.5, 0.5))
    return float(shifts[i])


def shifted(y: np.ndarray, lag: float) -> np.ndarray:
    """y advanced by `lag` samples (out[i] = y(i + lag), band-limited interpolation; zero-padded,
    so y should be at rest at both ends)."""
    n = y.size
    size = 1 << int(np.ceil(np.log2(2 * n)))
    f = np.fft.rfftfreq(size)
    out: np.ndarray = np.fft.irfft(np.fft.rfft(y, size) * np.exp(2j * np.pi * f * lag), size)[:n]
    return out


def peak(y: np.ndarray, upsample: int = 8) -> float:
    """Peak |y| of a band-limited signal between its samples too (y upsampled `upsample` x): the
    samples of a 10 Hz peak on a 200 Hz grid can miss it by 1.2 %, which is most of a 2 % tolerance."""
    if y.size < 4:
        return float(np.max(np.abs(y))) if y.size else math.nan
    return float(np.max(np.abs(signal.resample_poly(y, upsample, 1))))


def _band_limited(tt: np.ndarray, ta: np.ndarray, cutoff_hz: float, dt: float = 5e-4
                  ) -> tuple[np.ndarray, np.ndarray]:
    """(t, a) of the target low-passed on a fine grid (dt s) with rest around it, before it is
    sampled like the measurement: a cosine pulse's acceleration jumps at both ends, and a jump
    point-sampled where the sensor's samples happen to fall is several per cent of RMS error
    between two copies of the same motion."""
    pad = 0.5
    t = np.arange(-pad, float(tt[-1]) + pad, dt)
    a = lowpass(np.interp(t, tt, ta, left=0.0, right=0.0), 1.0 / dt, cutoff_hz)
    return t, a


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
    reg = regular_samples(t, y)
    if reg is not None:               # the samples themselves (see perception.resample)
        grid, rate, raw = reg.t, 1.0 / reg.dt, reg.y
    else:
        order = np.argsort(t, kind="stable")
        t, y = t[order], y[order]
        rate = (t.size - 1) / float(t[-1] - t[0])
        grid = np.arange(t[0], t[-1], 1.0 / rate)
        raw = np.interp(grid, t, y)
    meas = lowpass(raw, rate, min(LOWPASS_HZ, 0.4 * rate))
    tgt = np.interp(grid - t0, *_band_limited(tt, ta, min(LOWPASS_HZ, 0.4 * rate)), left=0.0, right=0.0)
    win = (grid >= t0 - 0.05) & (grid <= t0 + duration + settle_s)
    if win.sum() < 8:
        raise ValueError("run quality: the accelerometer has no samples during the motion")
    k = _best_lag(meas, tgt, int(round(MAX_LAG_S * rate)))
    m, g = shifted(meas, k)[win], tgt[win]
    pga_t = peak(g)
    pga_ratio = peak(m) / pga_t if pga_t > 0 else math.nan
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
