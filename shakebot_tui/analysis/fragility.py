"""Fragility: P(topple | PGA, PGV/PGA) contours and lognormal fragility curves per PGV/PGA line.

A lognormal fragility along one PGV/PGA line is

    P(topple | PGA = a) = Phi((ln a - ln theta) / beta)      theta: median PGA (g), beta: log sd

fitted by maximum likelihood to the line's binary outcomes: probit regression
P = Phi(c0 + c1 ln a) by Fisher scoring, so ln theta = -c0 / c1 and beta = 1 / c1. The median's
interval at `level` is Fieller's for the ratio -c0 / c1 (as in Finney's probit analysis for a
median lethal dose); beta's is the Wald interval ln beta +/- z se(c1) / c1. Outcomes that separate perfectly (every
balanced PGA below every toppled one) have no finite beta: the median is then bracketed by the
highest balanced and lowest toppled PGA, beta is None and the note says so.

Lines are the data's own PGV/PGA values when there are few of them (an adaptive or grid session)
or, for records with PGV/PGA all over the place, bins of about equal count in ln PGV/PGA.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import stats

from shakebot_tui.analysis.boundary import BoundaryFit

CONTOUR_LEVELS = (0.1, 0.5, 0.9)
MAX_LINES = 12       # distinct PGV/PGA values taken as lines; more are binned
MIN_PER_LINE = 4     # trials for a line's fragility
BIN_TRIALS = 60      # about this many trials per bin when binning


@dataclass(frozen=True)
class LognormalFragility:
    """One line's lognormal fragility: median PGA theta (g) and log sd beta with `level` intervals."""

    pgv_pga_s: float
    pgv_pga_range: tuple[float, float]
    n: int
    n_toppled: int
    median_g: float | None
    median_lo_g: float | None
    median_hi_g: float | None
    beta: float | None
    beta_lo: float | None
    beta_hi: float | None
    level: float
    note: str = ""


def _probit_fit(la: np.ndarray, y: np.ndarray, max_iter: int = 100) -> tuple[np.ndarray, np.ndarray]:
    """Probit regression P = Phi(c0 + c1 ln a) by Fisher scoring: coefficients and their covariance
    (the inverse expected information)."""
    X = np.column_stack([np.ones_like(la), la])
    sd = max(float(np.std(la)), 1e-3)
    c = np.array([-float(np.mean(la)) / sd, 1.0 / sd])
    for _ in range(max_iter):
        eta = np.clip(X @ c, -30.0, 30.0)
        cdf = np.clip(stats.norm.cdf(eta), 1e-300, 1.0 - 1e-16)
        pdf = stats.norm.pdf(eta)
        w = pdf * pdf / (cdf * (1.0 - cdf))
        info = (X * w[:, None]).T @ X
        score = X.T @ (pdf * (y - cdf) / (cdf * (1.0 - cdf)))
        step = np.linalg.solve(info, score)
        c = c + step
        if np.max(np.abs(step)) < 1e-10:
            break
    eta = X @ c
    cdf = np.clip(stats.norm.cdf(eta), 1e-300, 1.0 - 1e-16)
    pdf = stats.norm.pdf(eta)
    cov = np.linalg.inv((X * (pdf * pdf / (cdf * (1.0 - cdf)))[:, None]).T @ X)
    return c, cov


def _fieller(c: np.ndarray, cov: np.ndarray, z: float) -> tuple[float, float]:
    """Fieller interval of mu = -c0 / c1: the mu with (c0 + c1 mu)^2 <= z^2 Var(c0 + c1 mu);
    (-inf, inf) when c1 is not clearly positive."""
    a2 = c[1] ** 2 - z * z * cov[1, 1]
    if a2 <= 0:
        return -math.inf, math.inf
    b = c[0] * c[1] - z * z * cov[0, 1]
    cc = c[0] ** 2 - z * z * cov[0, 0]
    disc = max(b * b - a2 * cc, 0.0)
    return (-b - math.sqrt(disc)) / a2, (-b + math.sqrt(disc)) / a2


def fit_lognormal(pga_g, toppled, *, level: float = 0.9, pgv_pga_s: float = math.nan,
                  pgv_pga_range: tuple[float, float] | None = None) -> LognormalFragility:
    """Maximum-likelihood lognormal fragility of one line's outcomes (see the module docstring)."""
    a = np.asarray(pga_g, dtype=float)
    y = np.asarray(toppled, dtype=bool)
    rng = pgv_pga_range or (pgv_pga_s, pgv_pga_s)

    def result(median: tuple[float | None, float | None, float | None] = (None, None, None),
               beta: tuple[float | None, float | None, float | None] = (None, None, None),
               note: str = "") -> LognormalFragility:
        return LognormalFragility(float(pgv_pga_s), rng, int(a.size), int(y.sum()), *median, *beta,
                                  level=level, note=note)

    if a.size < 2 or y.all() or not y.any():
        return result(note="needs both toppled and balanced trials")
    hi_bal, lo_top = float(a[~y].max()), float(a[y].min())
    if hi_bal < lo_top:
        return result((math.sqrt(hi_bal * lo_top), hi_bal, lo_top),
                      note="separable: no beta; median between the highest balanced and the lowest toppled PGA")
    try:
        c, cov = _probit_fit(np.log(a), y.astype(float))
    except np.linalg.LinAlgError:
        return result(note="the fit did not converge")
    if not c[1] > 0:
        return result(note="toppling does not grow with PGA on this line")
    z = float(stats.norm.ppf(0.5 + level / 2.0))
    mu_lo, mu_hi = _fieller(c, cov, z)
    se_lb = math.sqrt(max(cov[1, 1], 0.0)) / c[1]   # ln beta = -ln c1
    lb = -math.log(c[1])
    return result((math.exp(-c[0] / c[1]), _exp(mu_lo), _exp(mu_hi)),
                  (math.exp(lb), math.exp(lb - z * se_lb), math.exp(lb + z * se_lb)))


def _exp(x: float) -> float | None:
    return math.exp(x) if math.isfinite(x) else None


def line_labels(pgv_pga_s) -> tuple[np.ndarray, list[tuple[float, float, float]]]:
    """Line number of each trial and each line's (PGV/PGA s representative, lo, hi): the distinct
    values when there are at most MAX_LINES, else bins of about BIN_TRIALS trials in ln PGV/PGA
    (the representative is the bin's geometric mean)."""
    k = np.asarray(pgv_pga_s, dtype=float)
    values = np.unique(np.round(k, 9))
    if values.size <= MAX_LINES:
        label = np.searchsorted(values, np.round(k, 9))
        return label, [(float(v), float(v), float(v)) for v in values]
    n_bins = max(1, min(MAX_LINES, k.size // BIN_TRIALS))
    edges = np.quantile(np.log(k), np.linspace(0.0, 1.0, n_bins + 1))
    label = np.clip(np.searchsorted(edges, np.log(k), side="right") - 1, 0, n_bins - 1)
    lines = []
    for j in range(n_bins):
        kk = k[label == j]
        lines.append((float(np.exp(np.mean(np.log(kk)))), float(kk.min()), float(kk.max())))
    return label, lines


def line_fragilities(pga_g, pgv_pga_s, toppled, *, level: float = 0.9) -> list[LognormalFragility]:
    """A lognormal fragility per PGV/PGA line (lines with fewer than MIN_PER_LINE trials skipped)."""
    a = np.asarray(pga_g, dtype=float)
    y = np.asarray(toppled, dtype=bool)
    label, lines = line_labels(pgv_pga_s)
    out = []
    for j, (rep, lo, hi) in enumerate(lines):
        sel = label == j
        if sel.sum() >= MIN_PER_LINE:
            out.append(fit_lognormal(a[sel], y[sel], level=level, pgv_pga_s=rep, pgv_pga_range=(lo, hi)))
    return out


def probability_contours(fit: BoundaryFit, grid, levels=CONTOUR_LEVELS) -> dict[float, np.ndarray]:
    """PGA (g) at which the fitted P(topple) reaches each level, at each grid PGV/PGA (s)."""
    g = np.atleast_1d(np.asarray(grid, dtype=float))
    return {float(p): fit.boundary_pga(g, p) for p in levels}
