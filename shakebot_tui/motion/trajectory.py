"""A bed trajectory: sampled displacement, velocity and acceleration on a uniform time grid (SI).

`Trajectory.position(t)` is the ideal position used for step generation: a piecewise cubic Hermite
interpolant of the samples (x, v), so it is C1, passes through every sample with the sampled
velocity, and is exact to ~h^4 for smooth motions (h = 1 ms gives < 1e-11 m on a cosine pulse).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

KINDS = ("pulse", "half_cosine", "record", "move", "sine", "sweep", "noise")
# meta entries that are amplitudes (scaled by Trajectory.scaled); "source_*" entries never are
AMPLITUDE_KEYS = frozenset({
    "amplitude_m", "pga_g", "pga_mps2", "pgv_mps", "pgd_m", "distance_m", "peak_velocity_mps",
    "peak_acceleration_mps2", "v_peak_mps", "a_peak_mps2",
})


@dataclass(frozen=True, eq=False)
class Trajectory:
    """Relative bed motion: t from 0 (uniform), x (m, x[0] == 0), v (m/s), a (m/s^2)."""

    t: np.ndarray
    x: np.ndarray
    v: np.ndarray
    a: np.ndarray
    kind: str
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        arrays = {}
        for name in ("t", "x", "v", "a"):
            arr = np.ascontiguousarray(getattr(self, name), dtype=np.float64)
            if arr.ndim != 1:
                raise ValueError(f"Trajectory.{name} must be 1-D, got shape {arr.shape}")
            arr.setflags(write=False)
            arrays[name] = arr
        n = arrays["t"].size
        if n < 2:
            raise ValueError(f"a trajectory needs at least 2 samples, got {n}")
        for name in ("x", "v", "a"):
            if arrays[name].size != n:
                raise ValueError(f"Trajectory.{name} has {arrays[name].size} samples, t has {n}")
            if not np.all(np.isfinite(arrays[name])):
                raise ValueError(f"Trajectory.{name} holds non-finite values")
        t = arrays["t"]
        if t[0] != 0.0:
            raise ValueError(f"Trajectory.t must start at 0 s, starts at {t[0]!r}")
        dt = (t[-1] - t[0]) / (n - 1)
        if not dt > 0 or np.max(np.abs(np.diff(t) - dt)) > 1e-9 * max(1.0, t[-1]):
            raise ValueError("Trajectory.t must be uniformly spaced and increasing")
        if abs(arrays["x"][0]) > 1e-12:
            raise ValueError(f"Trajectory.x must start at 0 m (relative motion), starts at {arrays['x'][0]!r}")
        if self.kind not in KINDS:
            raise ValueError(f"Trajectory.kind = {self.kind!r}: must be one of {', '.join(KINDS)}")
        for name, arr in arrays.items():
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "meta", dict(self.meta))

    # --- grid -------------------------------------------------------------------------------
    @property
    def dt(self) -> float:
        """Sample interval, s."""
        return float(self.t[-1] / (self.t.size - 1))

    @property
    def duration_s(self) -> float:
        return float(self.t[-1])

    @property
    def n(self) -> int:
        return int(self.t.size)

    # --- peaks (of the interpolant the steps follow, not only of the samples) ----------------
    @cached_property
    def _x_range(self) -> tuple[float, float]:
        c0, c1, c2, c3 = self.cubic_coefficients()
        i, u = cubic_extrema(c1, c2, c3)
        xe = c0[i] + u * (c1[i] + u * (c2[i] + u * c3[i]))
        lo = min(float(np.min(self.x)), float(np.min(xe)) if xe.size else np.inf)
        hi = max(float(np.max(self.x)), float(np.max(xe)) if xe.size else -np.inf)
        return lo, hi

    @cached_property
    def peak_velocity_mps(self) -> float:
        """max |dx/dt| of the interpolant (its derivative is quadratic per interval), m/s."""
        _, c1, c2, c3 = self.cubic_coefficients()
        peak = float(np.max(np.abs(self.v)))
        with np.errstate(divide="ignore", invalid="ignore"):
            u = -c2 / (3.0 * c3)
        sel = np.isfinite(u) & (u > 0) & (u < 1)
        if np.any(sel):
            uu = u[sel]
            d = (c1[sel] + uu * (2.0 * c2[sel] + 3.0 * c3[sel] * uu)) / self.dt
            peak = max(peak, float(np.max(np.abs(d))))
        return peak

    @property
    def peak_displacement_m(self) -> float:
        """max |x| (from the start position), m."""
        lo, hi = self._x_range
        return max(-lo, hi)

    @property
    def peak_acceleration_mps2(self) -> float:
        """max |a| of the samples, m/s^2."""
        return float(np.max(np.abs(self.a)))

    @property
    def x_min(self) -> float:
        return self._x_range[0]

    @property
    def x_max(self) -> float:
        return self._x_range[1]

    # --- interpolation ----------------------------------------------------------------------
    def cubic_coefficients(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Per-interval Hermite coefficients (c0..c3) of x in the local variable u in [0, 1]:
        x(t_i + u h) = c0 + c1 u + c2 u^2 + c3 u^3 (m)."""
        h = self.dt
        x0, x1 = self.x[:-1], self.x[1:]
        m0, m1 = self.v[:-1] * h, self.v[1:] * h
        c2 = -3.0 * x0 - 2.0 * m0 + 3.0 * x1 - m1
        c3 = 2.0 * x0 + m0 - 2.0 * x1 + m1
        return x0, m0, c2, c3

    def _locate(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        h = self.dt
        tt = np.clip(np.asarray(t, dtype=np.float64), 0.0, self.t[-1])
        i = np.minimum((tt / h).astype(np.int64), self.t.size - 2)
        u = tt / h - i
        return i, u

    def position(self, t: np.ndarray | float) -> np.ndarray:
        """Ideal position x(t), m (cubic Hermite on (x, v)); held at the ends outside [0, T]."""
        i, u = self._locate(t)
        x0, x1 = self.x[i], self.x[i + 1]
        h = self.dt
        m0, m1 = self.v[i] * h, self.v[i + 1] * h
        u2 = u * u
        u3 = u2 * u
        x: np.ndarray = ((2 * u3 - 3 * u2 + 1) * x0 + (u3 - 2 * u2 + u) * m0
                         + (-2 * u3 + 3 * u2) * x1 + (u3 - u2) * m1)
        return x

    def velocity(self, t: np.ndarray | float) -> np.ndarray:
        """dx/dt of the interpolant, m/s (0 outside [0, T])."""
        tt = np.asarray(t, dtype=np.float64)
        i, u = self._locate(tt)
        x0, x1 = self.x[i], self.x[i + 1]
        h = self.dt
        m0, m1 = self.v[i] * h, self.v[i + 1] * h
        u2 = u * u
        d = ((6 * u2 - 6 * u) * x0 + (3 * u2 - 4 * u + 1) * m0
             + (-6 * u2 + 6 * u) * x1 + (3 * u2 - 2 * u) * m1) / h
        return np.where((tt < 0) | (tt > self.t[-1]), 0.0, d)

    # --- transforms -------------------------------------------------------------------------
    def scaled(self, factor: float, **meta: Any) -> "Trajectory":
        """Amplitude-scaled copy (x, v, a and the amplitude entries of meta all x factor)."""
        f = float(factor)
        if not np.isfinite(f):
            raise ValueError(f"scale factor must be finite, got {factor!r}")
        m = {k: (v * (f if k == "distance_m" else abs(f))
                 if k in AMPLITUDE_KEYS and isinstance(v, (int, float)) else v)
             for k, v in self.meta.items()}
        m["scale"] = self.meta.get("scale", 1.0) * f
        m.update(meta)
        return Trajectory(self.t, self.x * f, self.v * f, self.a * f, self.kind, m)

    def summary(self) -> dict[str, float]:
        """Peak values in SI (keys in the JSON/CSV style)."""
        return {
            "duration_s": self.duration_s,
            "pgd_m": self.peak_displacement_m,
            "peak_velocity_mps": self.peak_velocity_mps,
            "peak_acceleration_mps2": self.peak_acceleration_mps2,
            "x_min_m": self.x_min,
            "x_max_m": self.x_max,
        }


def cubic_extrema(c1: np.ndarray, c2: np.ndarray, c3: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Interior extrema of the per-interval cubics: roots in (0, 1) of c1 + 2 c2 u + 3 c3 u^2,
    as (interval index, u) arrays."""
    A = 3.0 * c3
    B = 2.0 * c2
    C = c1
    # cheap filter: a root in (0, 1) needs a sign change of the derivative between the ends, or
    # a vertex inside (0, 1) whose value has the other sign (two roots)
    with np.errstate(divide="ignore", invalid="ignore"):
        end = A + B + C
        uv = -B / (2.0 * A)
        cand = (C * end <= 0) | ((uv > 0) & (uv < 1) & ((C - B * B / (4.0 * A)) * C < 0))
    cand = np.nonzero(cand)[0]
    A, B, C = A[cand], B[cand], C[cand]
    idx_all = []
    u_all = []
    scale = np.abs(A) + np.abs(B) + np.abs(C)
    quad = np.abs(A) > 1e-12 * scale
    disc = B * B - 4.0 * A * C
    ok = quad & (disc > 0)
    if np.any(ok):  # stable roots: q = -(B + sign(B) sqrt(disc)) / 2, r1 = q/A, r2 = C/q
        j = np.nonzero(ok)[0]
        b, a_, c = B[j], A[j], C[j]
        sq = np.sqrt(disc[j])
        q = -0.5 * (b + np.where(b >= 0, sq, -sq))
        with np.errstate(divide="ignore", invalid="ignore"):
            r1 = q / a_
            r2 = np.where(q != 0, c / q, np.nan)
        for r in (r1, r2):
            sel = (r > 0.0) & (r < 1.0)
            idx_all.append(cand[j[sel]])
            u_all.append(r[sel])
    lin = ~quad & (np.abs(B) > 0)
    if np.any(lin):
        j = np.nonzero(lin)[0]
        r = -C[j] / B[j]
        sel = (r > 0.0) & (r < 1.0)
        idx_all.append(cand[j[sel]])
        u_all.append(r[sel])
    if not idx_all:
        return np.zeros(0, np.int64), np.zeros(0)
    return np.concatenate(idx_all).astype(np.int64), np.concatenate(u_all)
