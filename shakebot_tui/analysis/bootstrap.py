"""Bootstrap confidence bands for the overturning boundary, resampled by group.

Shake-table tests come in groups: a ground motion (record) is played at several scales, and the
trials of one motion share its peculiarities (its spectrum, its duration). Resampling rows treats
them as independent and makes the band too narrow. With group labels, whole groups are drawn with
replacement (the cluster bootstrap); without, rows are.

A resample is a weight per row (how often its group or the row itself was drawn), so all
resamples are fitted at once by a batched Newton iteration on the weighted, ridge-penalised
log-likelihood - the same model and penalty as boundary.fit_boundary.

Two bands from the same resamples, both of the boundary PGA (g) at each grid PGV/PGA (s):
- pointwise: the central interval of the resampled boundaries at each PGV/PGA, at the level
  expanded for the number n of resampled units (groups or rows) as in Hesterberg's expanded
  percentile interval: alpha' / 2 = Phi(-sqrt(n / (n - 1)) t_{n-1}(1 - alpha / 2)), because a
  plain percentile interval from few units is too narrow;
- simultaneous: ln PGA0(k) +/- q sd(k), where sd(k) is the resamples' spread of ln PGA and q the
  `level` quantile of the largest standardised deviation over the grid (sup-t), so the whole curve
  lies inside with probability `level`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import stats

from shakebot_tui.analysis.boundary import DEFAULT_PENALTY, _check_inputs, _features, fit_boundary


@dataclass(frozen=True)
class BoundaryBand:
    """The boundary PGA(k) (g) on a PGV/PGA grid (s) with bootstrap confidence bands.

    resample is "group" (whole groups drawn, n_groups of them) or "row"; n_boot counts the
    resamples used (those with both outcomes and PGA-increasing fits)."""

    pgv_pga_s: np.ndarray
    pga_g: np.ndarray
    lower_g: np.ndarray
    upper_g: np.ndarray
    level: float
    n_boot: int
    simultaneous_lower_g: np.ndarray | None = None
    simultaneous_upper_g: np.ndarray | None = None
    resample: str = "row"
    n_groups: int = 0


def resample_weights(n: int, n_boot: int, rng: np.random.Generator,
                     groups: np.ndarray | None = None) -> np.ndarray:
    """(n_boot, n) weights: how many times each row is in each resample. With groups (one label
    per row), whole groups are drawn with replacement, as many as there are groups."""
    if groups is None:
        draws = rng.integers(0, n, (n_boot, n))
        return np.stack([np.bincount(d, minlength=n) for d in draws]).astype(float)
    _, code = np.unique(np.asarray(groups), return_inverse=True)
    n_groups = int(code.max()) + 1
    draws = rng.integers(0, n_groups, (n_boot, n_groups))
    counts = np.stack([np.bincount(d, minlength=n_groups) for d in draws]).astype(float)
    return counts[:, code]


def _weighted_loglik(Xs: np.ndarray, y: np.ndarray, W: np.ndarray, beta: np.ndarray,
                     P: np.ndarray) -> np.ndarray:
    z = beta @ Xs.T
    return np.sum(W * (y * z - np.logaddexp(0.0, z)), axis=1) - 0.5 * np.sum(P * beta * beta, axis=1)


def batched_fit(Xs: np.ndarray, y: np.ndarray, W: np.ndarray, penalty: float,
                beta0: np.ndarray | None = None, max_iter: int = 100) -> np.ndarray:
    """Coefficients (n_boot, m) of the weighted penalised logistic fits, one per weight row of W,
    on standardised features Xs (n, m; column 0 the intercept), started from beta0 (m,) (e.g.
    the fit to all the data). Damped Newton, all at once."""
    nb = W.sum(axis=1)
    m = Xs.shape[1]
    P = penalty * nb[:, None] * np.ones(m)
    P[:, 0] = 1e-9 * nb
    beta = np.zeros((W.shape[0], m)) if beta0 is None else np.tile(beta0, (W.shape[0], 1))
    ll = _weighted_loglik(Xs, y, W, beta, P)
    for _ in range(max_iter):
        mu = 1.0 / (1.0 + np.exp(-np.clip(beta @ Xs.T, -35.0, 35.0)))
        w = np.maximum(mu * (1.0 - mu), 1e-10) * W
        grad = (W * (y - mu)) @ Xs - P * beta
        H = np.matmul((w[:, :, None] * Xs).transpose(0, 2, 1), Xs) + P[:, :, None] * np.eye(m)
        step = np.linalg.solve(H, grad[:, :, None])[:, :, 0]
        t = np.ones(W.shape[0])
        cand = beta + step
        ll_new = _weighted_loglik(Xs, y, W, cand, P)
        for _ in range(30):  # halve the step where the penalised log-likelihood went down
            bad = ll_new < ll - 1e-12
            if not bad.any():
                break
            t[bad] *= 0.5
            cand = beta + t[:, None] * step
            ll_new = _weighted_loglik(Xs, y, W, cand, P)
        done = np.abs(ll_new - ll) < 1e-10 * (1.0 + np.abs(ll_new))
        beta, ll = cand, ll_new
        if done.all():
            break
    return beta


def _boundary_curves(coef: np.ndarray, grid: np.ndarray, curvature: bool) -> np.ndarray:
    """ln PGA (g) of the p = 0.5 contour for each coefficient row (raw features) at each grid k."""
    lx = np.log(grid)
    rest = coef[:, [0]] + coef[:, [2]] * lx + (coef[:, [3]] * lx * lx if curvature else 0.0)
    return -rest / coef[:, [1]]


def expanded_tail(level: float, n_units: int) -> float:
    """Tail probability for each end of an expanded percentile interval of nominal `level` from
    n_units resampled units (Hesterberg 2015): Phi(-sqrt(n/(n-1)) t_{n-1, (1+level)/2})."""
    if n_units < 2:
        return (1.0 - level) / 2.0
    t = float(stats.t.ppf(0.5 + level / 2.0, n_units - 1))
    return float(stats.norm.cdf(-math.sqrt(n_units / (n_units - 1)) * t))


def _sup_t_band(curves: np.ndarray, centre: np.ndarray, level: float) -> tuple[np.ndarray, np.ndarray]:
    """Simultaneous band (ln PGA) around centre from resampled ln-PGA curves (sup-t)."""
    sd = np.std(curves, axis=0)
    sd = np.where(sd > 0, sd, np.nan)
    t = np.nanmax(np.abs(curves - centre) / sd, axis=1)
    q = float(np.nanquantile(t, level)) if np.isfinite(t).any() else math.nan
    return centre - q * sd, centre + q * sd


def bootstrap_band(pga_g, pgv_pga_s, toppled, pgv_pga_grid, *, n_boot: int = 200,
                   level: float = 0.9, seed: int = 0, curvature: bool = True,
                   penalty: float = DEFAULT_PENALTY, groups=None) -> BoundaryBand:
    """Refit on n_boot resamples (whole groups when `groups` labels each row, else rows) and give
    the pointwise and simultaneous `level` bands of the boundary PGA at each grid PGV/PGA.
    Resamples without both outcomes or with a non-increasing fit are skipped."""
    a, k, y = _check_inputs(pga_g, pgv_pga_s, toppled)
    grid = np.atleast_1d(np.asarray(pgv_pga_grid, dtype=float))
    if not 0 < level < 1:
        raise ValueError(f"level = {level!r}: must be in (0, 1)")
    if groups is not None and len(groups) != a.size:
        raise ValueError(f"groups has {len(groups)} labels for {a.size} outcomes")
    base = fit_boundary(a, k, y, curvature=curvature, penalty=penalty)
    centre = np.log(base.boundary_pga(grid))
    X = _features(a, k, curvature)
    mean, std = X[:, 1:].mean(axis=0), X[:, 1:].std(axis=0)
    std[std < 1e-12] = 1.0
    Xs = X.copy()
    Xs[:, 1:] = (X[:, 1:] - mean) / std
    W = resample_weights(a.size, n_boot, np.random.default_rng(seed), groups)
    both = (W @ y > 0) & (W @ (1.0 - y) > 0)
    b0 = base.coef.copy()
    b0[1:] = base.coef[1:] * std
    b0[0] = base.coef[0] + float(base.coef[1:] @ mean)
    bs = batched_fit(Xs, y, W[both], penalty, b0)
    coef = np.empty_like(bs)
    coef[:, 1:] = bs[:, 1:] / std
    coef[:, 0] = bs[:, 0] - bs[:, 1:] @ (mean / std)
    coef = coef[coef[:, 1] > 0]
    nan = np.full(grid.shape, np.nan)
    lo = hi = s_lo = s_hi = nan
    if coef.shape[0] >= 2:
        curves = _boundary_curves(coef, grid, curvature)
        n_units = a.size if groups is None else int(np.unique(np.asarray(groups)).size)
        q = expanded_tail(level, n_units)
        lo, hi = np.exp(np.nanquantile(curves, q, axis=0)), np.exp(np.nanquantile(curves, 1 - q, axis=0))
        s_lo, s_hi = (np.exp(c) for c in _sup_t_band(curves, centre, level))
    return BoundaryBand(pgv_pga_s=grid, pga_g=np.exp(centre), lower_g=lo, upper_g=hi, level=level,
                        n_boot=int(coef.shape[0]), simultaneous_lower_g=s_lo,
                        simultaneous_upper_g=s_hi, resample="row" if groups is None else "group",
                        n_groups=0 if groups is None else int(np.unique(np.asarray(groups)).size))
