"""Group bootstrap bands (shakebot_tui/analysis/bootstrap.py): coverage measured by simulation.

Outcomes are drawn from a known boundary ln PGA*(k) (a different one in every replicate) in groups
that mimic shake-table practice: a ground motion has one PGV/PGA and is played at ~9 scales, and
each motion has its own random effect u ~ N(0, sigma_u) on the overturning PGA (its spectrum,
its duration). The p = 0.5 contour of the population is ln PGA*(k) (u is symmetric), which the
band must cover with its nominal probability.
"""

import math

import numpy as np
import pytest

from shakebot_tui.analysis.bootstrap import (
    batched_fit,
    bootstrap_band,
    expanded_tail,
    resample_weights,
)
from shakebot_tui.analysis.boundary import _features, fit_boundary

GRID = np.exp(np.linspace(math.log(0.02), math.log(0.15), 5))


def _truth(c, k):
    lk = np.log(np.asarray(k) / 0.05)
    return np.exp(c[0] + c[1] * lk + c[2] * lk * lk)


def grouped_outcomes(rng, n_groups=40, per_group=9):
    """(truth coefficients, pga g, pgv/pga s, toppled, group labels) with per-motion effects."""
    c = (math.log(rng.uniform(0.2, 0.4)), rng.uniform(-1.0, -0.6), rng.uniform(0.1, 0.4))
    sigma_u = rng.uniform(0.15, 0.3)
    k_g = np.exp(rng.uniform(math.log(0.015), math.log(0.2), n_groups))
    u = rng.normal(0.0, sigma_u, n_groups)
    k = np.repeat(k_g, per_group)
    a = _truth(c, k) * np.exp(rng.uniform(-0.8, 0.8, k.size))
    margin = np.log(a / _truth(c, k)) - np.repeat(u, per_group) + 0.05 * rng.logistic(size=k.size)
    return c, a, k, margin > 0, np.repeat(np.arange(n_groups), per_group).astype(str)


def _coverage(replicates, n_boot, seed, grouped):
    rng = np.random.default_rng(seed)
    covered = []
    for r in range(replicates):
        c, a, k, y, g = grouped_outcomes(rng)
        band = bootstrap_band(a, k, y, GRID, n_boot=n_boot, level=0.9, seed=r,
                              groups=g if grouped else None)
        truth = _truth(c, GRID)
        covered.append(np.mean((truth >= band.lower_g) & (truth <= band.upper_g)))
    return float(np.mean(covered))


def test_group_bootstrap_pointwise_coverage_is_near_nominal():
    """120 data sets, 120 group resamples each: the 90 % pointwise band covers the true boundary
    0.85-0.95 of the time (measured 0.87-0.88 in 400-replicate runs)."""
    cov = _coverage(120, 120, seed=15, grouped=True)
    assert 0.85 <= cov <= 0.95, cov


def test_row_bootstrap_undercovers_grouped_data():
    """The same kind of data resampled row by row: the band is far too narrow (about 0.65)."""
    cov = _coverage(30, 100, seed=16, grouped=False)
    assert cov < 0.8, cov


def test_simultaneous_band_contains_the_pointwise_band_and_covers_whole_curves_more_often():
    rng = np.random.default_rng(17)
    joint_point = joint_sim = 0
    for r in range(40):
        c, a, k, y, g = grouped_outcomes(rng)
        band = bootstrap_band(a, k, y, GRID, n_boot=120, seed=r, groups=g)
        assert band.resample == "group" and band.n_groups == 40 and band.n_boot > 100
        assert np.all(band.simultaneous_lower_g <= band.lower_g * 1.0001)
        assert np.all(band.simultaneous_upper_g >= band.upper_g * 0.9999)
        t = _truth(c, GRID)
        joint_point += bool(np.all((t >= band.lower_g) & (t <= band.upper_g)))
        joint_sim += bool(np.all((t >= band.simultaneous_lower_g) & (t <= band.simultaneous_upper_g)))
    # measured 0.82-0.85 whole-curve coverage in 300-400 replicate runs (nominal 0.90), the
    # pointwise band 0.55-0.63
    assert joint_sim >= 0.65 * 40 and joint_sim > joint_point + 4, (joint_sim, joint_point)


def test_group_weights_keep_groups_whole():
    groups = np.array(list("aabbbcdddd"))
    w = resample_weights(groups.size, 50, np.random.default_rng(0), groups)
    for label in "abcd":
        rows = w[:, groups == label]
        assert np.all(rows == rows[:, :1])  # a group is drawn whole or not at all
    assert np.allclose(w[:, [0, 2, 5, 6]].sum(axis=1), 4)  # as many group draws as groups


@pytest.mark.parametrize("seed", [1, 2])
def test_batched_fit_equals_refitting_the_expanded_resample(seed):
    rng = np.random.default_rng(seed)
    c, a, k, y, g = grouped_outcomes(rng)
    W = resample_weights(a.size, 3, rng, g)
    X = _features(a, k, True)
    mean, std = X[:, 1:].mean(axis=0), X[:, 1:].std(axis=0)
    Xs = X.copy()
    Xs[:, 1:] = (X[:, 1:] - mean) / std
    bs = batched_fit(Xs, y.astype(float), W, 1e-6)
    for w, b in zip(W, bs):
        idx = np.repeat(np.arange(a.size), w.astype(int))
        direct = fit_boundary(a[idx], k[idx], y[idx])
        coef = np.r_[b[0] - b[1:] @ (mean / std), b[1:] / std]
        ln_pga = -(coef[0] + coef[2] * np.log(GRID) + coef[3] * np.log(GRID) ** 2) / coef[1]
        np.testing.assert_allclose(np.exp(ln_pga), direct.boundary_pga(GRID), rtol=1e-3)


def test_expanded_tail_follows_hesterberg():
    # n = 10: t_9(0.95) = 1.8331, sqrt(10/9) x 1.8331 = 1.9323, Phi(-1.9323) = 0.02666
    assert expanded_tail(0.9, 10) == pytest.approx(0.02666, abs=2e-5)
    assert expanded_tail(0.9, 100_000) == pytest.approx(0.05, abs=1e-4)
