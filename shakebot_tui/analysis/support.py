"""Where the data support a fitted boundary: the PGA range tested near each PGV/PGA.

A logistic fit gives a boundary PGA at every PGV/PGA, also where nobody shook the specimen that
hard (or that gently): there the number is an extrapolation of the fitted surface. At each grid
PGV/PGA k the tested range is the lowest and highest PGA (g) among the trials whose ln PGV/PGA lies
within `half_window` of ln k (at least `min_trials` of them: when fewer lie inside, the nearest
ones in ln PGV/PGA). A boundary point outside that range is extrapolated.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MIN_TRIALS = 5


@dataclass(frozen=True)
class SupportedRange:
    """The PGA range (g) tested near each grid PGV/PGA (s), from n trials each."""

    pgv_pga_s: np.ndarray
    pga_min_g: np.ndarray
    pga_max_g: np.ndarray
    n: np.ndarray

    def extrapolated(self, pga_g) -> np.ndarray:
        """True where pga_g (one per grid point) lies outside the tested range (NaN: True)."""
        a = np.asarray(pga_g, dtype=float)
        with np.errstate(invalid="ignore"):
            inside = (a >= self.pga_min_g) & (a <= self.pga_max_g)
        return ~inside


def default_half_window(grid: np.ndarray) -> float:
    """Half the grid's spacing in ln PGV/PGA (0.1 for a single point)."""
    lg = np.log(np.asarray(grid, dtype=float))
    return float(np.max(np.diff(lg)) / 2.0) if lg.size > 1 else 0.1


def supported_range(pga_g, pgv_pga_s, grid, *, half_window: float | None = None,
                 min_trials: int = MIN_TRIALS) -> SupportedRange:
    """The tested PGA range at each grid PGV/PGA (see the module docstring)."""
    a = np.asarray(pga_g, dtype=float)
    lk = np.log(np.asarray(pgv_pga_s, dtype=float))
    g = np.atleast_1d(np.asarray(grid, dtype=float))
    if a.size == 0:
        raise ValueError("no trials to take the tested range from")
    w = default_half_window(g) if half_window is None else half_window
    lo = np.empty(g.size)
    hi = np.empty(g.size)
    n = np.empty(g.size, dtype=int)
    for j, x in enumerate(np.log(g)):
        d = np.abs(lk - x)
        near = d <= w
        if near.sum() < min(min_trials, a.size):
            near = np.zeros(a.size, dtype=bool)
            near[np.argsort(d, kind="stable")[:min_trials]] = True
        lo[j], hi[j], n[j] = a[near].min(), a[near].max(), int(near.sum())
    return SupportedRange(pgv_pga_s=g, pga_min_g=lo, pga_max_g=hi, n=n)
