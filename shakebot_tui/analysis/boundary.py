"""Overturning boundary from binary outcomes in the (PGV/PGA, PGA) plane.

Logistic regression in log space with a curvature term:

    P(toppled) = sigmoid(b0 + b1 ln PGA + b2 ln k + b3 (ln k)^2),   k = PGV/PGA (s), PGA in g

fitted by Newton / IRLS on the ridge-penalised log-likelihood (the penalty keeps separable data -
e.g. a noise-free simulated specimen - finite). The boundary is the p = 0.5 contour, solved for PGA:

    ln PGA = -(b0 + b2 ln k + b3 (ln k)^2) / b1      (b1 > 0: more PGA, more toppling)

with k-fold cross-validated classification accuracy (bootstrap bands: analysis.bootstrap; held-out
scores and leave-one-group-out: analysis.scores).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

DEFAULT_PENALTY = 1e-6   # ridge weight on the standardised slope coefficients (per sample):
                         # just enough to keep separable data finite (then ~ max-margin)


def _features(pga_g: np.ndarray, pgv_pga_s: np.ndarray, curvature: bool) -> np.ndarray:
    lx = np.log(np.asarray(pgv_pga_s, dtype=float))
    cols = [np.ones_like(lx), np.log(np.asarray(pga_g, dtype=float)), lx]
    if curvature:
        cols.append(lx * lx)
    return np.column_stack(cols)


def _check_inputs(pga_g, pgv_pga_s, toppled) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    a = np.asarray(pga_g, dtype=float).ravel()
    k = np.asarray(pgv_pga_s, dtype=float).ravel()
    y = np.asarray(toppled, dtype=float).ravel()
    if not (a.shape == k.shape == y.shape):
        raise ValueError(f"pga_g, pgv_pga_s and toppled must have the same length "
                         f"(got {a.size}, {k.size}, {y.size})")
    if a.size == 0:
        raise ValueError("no outcomes to fit")
    if not (np.all(np.isfinite(a)) and np.all(a > 0) and np.all(np.isfinite(k)) and np.all(k > 0)):
        raise ValueError("pga_g and pgv_pga_s must be finite and positive (they are fitted in log space)")
    if not np.all((y == 0) | (y == 1)):
        raise ValueError("toppled must be 0/1 (or booleans)")
    return a, k, y


def _irls(X: np.ndarray, y: np.ndarray, penalty: float, beta0: np.ndarray | None = None,
          max_iter: int = 100) -> np.ndarray:
    """Newton iterations on  sum log-lik - penalty n/2 |beta[1:]|^2  (X already standardised)."""
    n, m = X.shape
    beta = np.zeros(m) if beta0 is None else beta0.copy()
    P = np.full(m, penalty * n)
    P[0] = 1e-9 * n  # (almost) no penalty on the intercept
    prev = -np.inf
    for _ in range(max_iter):
        z = np.clip(X @ beta, -35.0, 35.0)
        mu = 1.0 / (1.0 + np.exp(-z))
        w = np.maximum(mu * (1.0 - mu), 1e-10)
        grad = X.T @ (y - mu) - P * beta
        H = (X * w[:, None]).T @ X + np.diag(P)
        step = np.linalg.solve(H, grad)
        # damped Newton: halve the step until the penalised log-likelihood does not decrease
        ll_old = _pen_loglik(X, y, beta, P)
        t = 1.0
        for _ in range(30):
            cand = beta + t * step
            ll = _pen_loglik(X, y, cand, P)
            if ll >= ll_old - 1e-12:
                break
            t *= 0.5
        beta = cand
        if abs(ll - prev) < 1e-10 * (1.0 + abs(ll)):
            break
        prev = ll
    return beta


def _pen_loglik(X, y, beta, P) -> float:
    z = X @ beta
    # log-likelihood of a logistic model, written stably: y z - log(1 + e^z)
    ll = float(np.sum(y * z - np.logaddexp(0.0, z)))
    return ll - 0.5 * float(np.sum(P * beta * beta))


@dataclass(frozen=True)
class BoundaryFit:
    """A fitted logistic boundary. coef are for raw features [1, ln PGA, ln k, (ln k)^2]."""

    coef: np.ndarray
    curvature: bool
    n: int
    n_toppled: int
    pgv_pga_range: tuple[float, float]
    pga_range: tuple[float, float]
    penalty: float = DEFAULT_PENALTY
    train_accuracy: float = float("nan")
    meta: dict = field(default_factory=dict, compare=False)

    def logit(self, pga_g, pgv_pga_s) -> np.ndarray:
        return _features(np.atleast_1d(pga_g), np.atleast_1d(pgv_pga_s), self.curvature) @ self.coef

    def probability(self, pga_g, pgv_pga_s) -> np.ndarray:
        """P(toppled) at the given points."""
        return 1.0 / (1.0 + np.exp(-np.clip(self.logit(pga_g, pgv_pga_s), -700, 700)))

    def predict(self, pga_g, pgv_pga_s) -> np.ndarray:
        """True where the fit says toppled (p >= 0.5)."""
        return self.logit(pga_g, pgv_pga_s) >= 0.0

    @property
    def increasing(self) -> bool:
        """True when toppling becomes more likely with PGA (a physically sensible fit)."""
        return float(self.coef[1]) > 0.0

    def boundary_pga(self, pgv_pga_s, p: float = 0.5) -> np.ndarray:
        """PGA (g) of the probability-p contour at each PGV/PGA (s); NaN when the fit has no
        PGA dependence of the right sign."""
        k = np.atleast_1d(np.asarray(pgv_pga_s, dtype=float))
        c = self.coef
        if c[1] <= 0:
            return np.full(k.shape, np.nan)
        lx = np.log(k)
        rest = c[0] + c[2] * lx + (c[3] * lx * lx if self.curvature else 0.0)
        target = math.log(p / (1.0 - p))
        return np.exp((target - rest) / c[1])

    def pga_spread(self, pgv_pga_s) -> np.ndarray:
        """Half the PGA distance between the p = 0.25 and p = 0.75 contours, g (the fit's own
        sharpness: how uncertain an outcome near the boundary is)."""
        return 0.5 * (self.boundary_pga(pgv_pga_s, 0.75) - self.boundary_pga(pgv_pga_s, 0.25))


def fit_boundary(pga_g, pgv_pga_s, toppled, *, curvature: bool = True,
                 penalty: float = DEFAULT_PENALTY) -> BoundaryFit:
    """Fit the logistic boundary to outcomes (pga_g in g, pgv_pga_s in s, toppled 0/1)."""
    a, k, y = _check_inputs(pga_g, pgv_pga_s, toppled)
    if penalty < 0 or not math.isfinite(penalty):
        raise ValueError(f"penalty = {penalty!r}: must be a finite number >= 0")
    X = _features(a, k, curvature)
    # standardise the slope columns so the penalty is scale-free, fit, then map back
    mean = X[:, 1:].mean(axis=0)
    std = X[:, 1:].std(axis=0)
    std[std < 1e-12] = 1.0  # a constant column (e.g. one PGV/PGA line): its slope stays ~0
    Xs = X.copy()
    Xs[:, 1:] = (X[:, 1:] - mean) / std
    bs = _irls(Xs, y, penalty)
    coef = np.empty_like(bs)
    coef[1:] = bs[1:] / std
    coef[0] = bs[0] - float(np.sum(bs[1:] * mean / std))
    fit = BoundaryFit(coef=coef, curvature=curvature, n=int(a.size), n_toppled=int(y.sum()),
                      pgv_pga_range=(float(k.min()), float(k.max())),
                      pga_range=(float(a.min()), float(a.max())), penalty=penalty)
    acc = float(np.mean(fit.predict(a, k) == (y == 1)))
    return BoundaryFit(coef=coef, curvature=curvature, n=fit.n, n_toppled=fit.n_toppled,
                       pgv_pga_range=fit.pgv_pga_range, pga_range=fit.pga_range, penalty=penalty,
                       train_accuracy=acc)


def stratified_folds(y: np.ndarray, folds: int, seed: int) -> np.ndarray:
    """Fold number of each row: toppled and balanced rows dealt out separately after a seeded
    shuffle, so every fold holds both outcomes in the data's proportion."""
    rng = np.random.default_rng(seed)
    fold_of = np.empty(y.size, dtype=int)
    for cls in (0.0, 1.0):
        idx = np.flatnonzero(y == cls)
        rng.shuffle(idx)
        fold_of[idx] = np.arange(idx.size) % folds
    return fold_of


def cross_validated_accuracy(pga_g, pgv_pga_s, toppled, *, folds: int = 5, seed: int = 0,
                             curvature: bool = True, penalty: float = DEFAULT_PENALTY) -> float:
    """k-fold cross-validated classification accuracy (pooled over the held-out rows).

    Folds are stratified (toppled and balanced rows dealt out separately) after a seeded shuffle.
    """
    a, k, y = _check_inputs(pga_g, pgv_pga_s, toppled)
    n = a.size
    if not 2 <= folds <= n:
        raise ValueError(f"folds = {folds}: must be between 2 and the number of outcomes ({n})")
    fold_of = stratified_folds(y, folds, seed)
    correct = 0
    for f in range(folds):
        test = fold_of == f
        train = ~test
        if not test.any():
            continue
        if train.sum() == 0:
            continue
        fit = fit_boundary(a[train], k[train], y[train], curvature=curvature, penalty=penalty)
        correct += int(np.sum(fit.predict(a[test], k[test]) == (y[test] == 1)))
    return correct / n


def log_grid(lo: float, hi: float, n: int = 12) -> np.ndarray:
    """n points evenly spaced in log between lo and hi (> 0)."""
    if not (lo > 0 and hi > 0):
        raise ValueError("log_grid needs positive bounds")
    return np.exp(np.linspace(math.log(lo), math.log(hi), n))
