"""Sensor samples onto other times without losing amplitude (pure).

An accelerometer's samples are (nearly) uniform on its own clock. Linear interpolation onto a
grid that falls between them is a low-pass: halfway between 200 Hz samples it keeps
(1 + cos(2 pi f / 200)) / 2 of a component, 97.6 % at 10 Hz, and where a grid drifts against the
samples (a mean rate over a record with one missing sample) the loss wanders along the record.
Here the samples are put on their own index grid (a missing sample filled with the value that
adds the least content above 0.4 x the sample rate) and read between samples with a Lanczos
(windowed-sinc) kernel, which keeps band-limited content below ~0.4 x the sample rate within 0.1 %.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal

LANCZOS_A = 8          # kernel half-width, samples
MAX_OFF_GRID = 0.25    # samples further than this share of a period off their index are "irregular"


@dataclass(frozen=True)
class RegularSamples:
    """y[k] at t0 + k dt (s); filled[k] when the sample was missing and filled linearly."""

    t0: float
    dt: float
    y: np.ndarray
    filled: np.ndarray

    @property
    def t(self) -> np.ndarray:
        out: np.ndarray = self.t0 + self.dt * np.arange(self.y.size)
        return out


def regular_samples(t: np.ndarray, y: np.ndarray) -> RegularSamples | None:
    """The samples (t s, any order, finite y) on their own uniform grid (median interval), or None
    when they are not regular enough for it (fewer than 4, or some sample more than MAX_OFF_GRID
    of an interval off its index, or two on one index)."""
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    ok = np.isfinite(t) & np.isfinite(y)
    t, y = t[ok], y[ok]
    if t.size < 4:
        return None
    order = np.argsort(t, kind="stable")
    t, y = t[order], y[order]
    dt = float(np.median(np.diff(t)))
    if not dt > 0:
        return None
    k = np.rint((t - t[0]) / dt).astype(np.int64)
    # the grid through the samples (least squares origin and rate: a chip clock's ppm)
    slope, origin = np.polyfit(k, t, 1)
    if np.any(np.diff(k) < 1) or np.max(np.abs(t - (origin + slope * k))) > MAX_OFF_GRID * slope:
        return None
    full = np.arange(int(k[-1]) + 1)
    vals = np.interp(full, k, y)
    filled = np.ones(full.size, dtype=bool)
    filled[k] = False
    if filled.any():
        vals = _fill_band_limited(vals, np.flatnonzero(filled))
    return RegularSamples(float(origin), float(slope), vals, filled)


_HIGH = signal.firwin(33, 0.8, pass_zero=False)     # what lies above 0.4 x the sample rate


def _fill_band_limited(vals: np.ndarray, missing: np.ndarray, half: int = 48) -> np.ndarray:
    """vals with the samples at `missing` replaced, gap by gap, by the values that minimise the
    sequence's energy above 0.4 x the sample rate around them (least squares)."""
    out = vals.copy()
    groups = np.split(missing, np.flatnonzero(np.diff(missing) > 2 * half) + 1)
    for g in groups:
        lo, hi = max(0, int(g[0]) - half), min(out.size, int(g[-1]) + half + 1)
        seg = out[lo:hi].copy()
        idx = g - lo
        seg[idx] = 0.0
        cols = np.zeros((seg.size, idx.size))
        cols[idx, np.arange(idx.size)] = 1.0
        a = np.stack([np.convolve(c, _HIGH, mode="same") for c in cols.T], axis=1)
        b = np.convolve(seg, _HIGH, mode="same")
        x, *_ = np.linalg.lstsq(a, -b, rcond=None)
        out[lo + idx] = x
    return out


def lanczos_at(s: RegularSamples, t_out: np.ndarray) -> np.ndarray:
    """The band-limited interpolant of s at times t_out (s); NaN outside s's span."""
    t_out = np.asarray(t_out, dtype=float)
    u = (t_out - s.t0) / s.dt
    base = np.floor(u).astype(np.int64)
    out = np.zeros(t_out.size)
    norm = np.zeros(t_out.size)
    n = s.y.size
    for j in range(-LANCZOS_A + 1, LANCZOS_A + 1):
        idx = base + j
        x = u - idx
        w = np.sinc(x) * np.sinc(x / LANCZOS_A)
        inside = (idx >= 0) & (idx < n)
        out += np.where(inside, w * s.y[np.clip(idx, 0, n - 1)], 0.0)
        norm += np.where(inside, w, 0.0)
    result: np.ndarray = np.where(np.abs(norm) > 1e-9, out / np.where(np.abs(norm) > 1e-9, norm, 1.0), np.nan)
    result[(u < 0) | (u > n - 1)] = np.nan
    return result


def samples_at(t_out: np.ndarray, t: np.ndarray, y: np.ndarray) -> np.ndarray:
    """y sampled at t read at t_out: band-limited when the samples are regular, else linear; NaN
    outside the samples."""
    s = regular_samples(t, y)
    if s is not None:
        return lanczos_at(s, t_out)
    t = np.asarray(t, dtype=float)
    if t.size < 2:
        return np.full(np.asarray(t_out).size, np.nan)
    order = np.argsort(t, kind="stable")
    tt, yy = t[order], np.asarray(y, dtype=float)[order]
    out: np.ndarray = np.interp(t_out, tt, yy)
    out[(t_out < tt[0]) | (t_out > tt[-1])] = np.nan
    return out
