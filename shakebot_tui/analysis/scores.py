"""Held-out scores of the boundary fit: accuracy, log-loss and Brier score, by k-fold or
leave-one-group-out cross-validation.

Every row's P(toppled) comes from a fit that did not see it (k-fold: stratified folds; group:
the fit that left out the row's whole ground motion / record, which is the honest test of how
the boundary predicts a motion nobody has played yet). Then, over all rows:

    accuracy = mean(1[p >= 0.5] == y)
    log-loss = -mean(y ln p + (1 - y) ln(1 - p))     (nats; p clipped to [1e-15, 1 - 1e-15])
    Brier    = mean((p - y)^2)

The base rate's log-loss and Brier score (always predicting the share of toppled trials) are
given beside them, so a reader sees what the fit adds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shakebot_tui.analysis.boundary import DEFAULT_PENALTY, _check_inputs, fit_boundary, stratified_folds

CV_SCHEMES = ("kfold", "group")
P_CLIP = 1e-15


@dataclass(frozen=True)
class HeldOutScores:
    """Cross-validated scores. scheme "kfold" (n_folds folds) or "group" (n_folds = groups left out)."""

    scheme: str
    n_folds: int
    n: int
    accuracy: float
    log_loss: float
    brier: float
    base_log_loss: float
    base_brier: float


def log_loss(p: np.ndarray, y: np.ndarray) -> float:
    """Mean negative log-likelihood of outcomes y (0/1) under probabilities p, nats."""
    q = np.clip(np.asarray(p, dtype=float), P_CLIP, 1.0 - P_CLIP)
    yy = np.asarray(y, dtype=float)
    return float(-np.mean(yy * np.log(q) + (1.0 - yy) * np.log(1.0 - q)))


def brier(p: np.ndarray, y: np.ndarray) -> float:
    """Mean squared difference between probabilities p and outcomes y (0/1)."""
    return float(np.mean((np.asarray(p, dtype=float) - np.asarray(y, dtype=float)) ** 2))


def _fold_labels(y: np.ndarray, scheme: str, folds: int, seed: int, groups) -> np.ndarray:
    if scheme == "kfold":
        if not 2 <= folds <= y.size:
            raise ValueError(f"folds = {folds}: must be between 2 and the number of outcomes ({y.size})")
        return stratified_folds(y, folds, seed)
    if scheme != "group":
        raise ValueError(f"cv = {scheme!r}: must be one of {', '.join(CV_SCHEMES)}")
    if groups is None or len(groups) != y.size:
        raise ValueError("leave-one-group-out cross-validation needs one group label per outcome")
    _, code = np.unique(np.asarray(groups), return_inverse=True)
    if code.max() < 1:
        raise ValueError("leave-one-group-out cross-validation needs at least 2 groups")
    return code


def held_out_probabilities(pga_g, pgv_pga_s, toppled, *, scheme: str = "kfold", folds: int = 5,
                           seed: int = 0, groups=None, curvature: bool = True,
                           penalty: float = DEFAULT_PENALTY) -> tuple[np.ndarray, int]:
    """P(toppled) of every row from the fit without its fold (or its group); and the fold count."""
    a, k, y = _check_inputs(pga_g, pgv_pga_s, toppled)
    label = _fold_labels(y, scheme, folds, seed, groups)
    p = np.full(a.size, np.nan)
    for f in np.unique(label):
        test = label == f
        train = ~test
        if not train.any():
            continue
        fit = fit_boundary(a[train], k[train], y[train], curvature=curvature, penalty=penalty)
        p[test] = fit.probability(a[test], k[test])
    return p, int(np.unique(label).size)


def cross_validate(pga_g, pgv_pga_s, toppled, *, scheme: str = "kfold", folds: int = 5,
                   seed: int = 0, groups=None, curvature: bool = True,
                   penalty: float = DEFAULT_PENALTY) -> HeldOutScores:
    """Accuracy, log-loss and Brier score of held-out predictions (see the module docstring)."""
    p, n_folds = held_out_probabilities(pga_g, pgv_pga_s, toppled, scheme=scheme, folds=folds,
                                        seed=seed, groups=groups, curvature=curvature,
                                        penalty=penalty)
    y = np.asarray(toppled, dtype=float).ravel()
    base = np.full(y.size, y.mean())
    return HeldOutScores(scheme=scheme, n_folds=n_folds, n=int(y.size),
                         accuracy=float(np.mean((p >= 0.5) == (y == 1))), log_loss=log_loss(p, y),
                         brier=brier(p, y), base_log_loss=log_loss(base, y), base_brier=brier(base, y))
