"""Logistic boundary fitting (shakebot_tui/analysis/boundary.py) against known generating boundaries."""

import math

import numpy as np
import pytest

from shakebot_tui.analysis.bootstrap import bootstrap_band
from shakebot_tui.analysis.boundary import (
    cross_validated_accuracy,
    fit_boundary,
    log_grid,
)


def true_boundary(k):
    """A curved boundary in log space: ln PGA* = ln 0.3 - 0.8 ln(k/0.05) + 0.3 ln(k/0.05)^2."""
    lk = np.log(np.asarray(k) / 0.05)
    return 0.3 * np.exp(-0.8 * lk + 0.3 * lk * lk)


def synthetic(n, seed, noise_scale=0.0):
    """Outcomes drawn in the (PGV/PGA, PGA) plane; toppled when above the true boundary (with a
    logistic blur of noise_scale in ln PGA when > 0)."""
    rng = np.random.default_rng(seed)
    k = np.exp(rng.uniform(math.log(0.01), math.log(0.25), n))
    a = true_boundary(k) * np.exp(rng.uniform(-1.2, 1.2, n))
    margin = np.log(a / true_boundary(k))
    if noise_scale > 0:
        p = 1 / (1 + np.exp(-margin / noise_scale))
        y = rng.random(n) < p
    else:
        y = margin > 0
    return a, k, y


def test_recovers_a_known_curved_boundary_from_noise_free_outcomes():
    a, k, y = synthetic(400, 1)
    fit = fit_boundary(a, k, y)
    grid = log_grid(0.015, 0.2, 9)
    assert fit.increasing
    np.testing.assert_allclose(fit.boundary_pga(grid), true_boundary(grid), rtol=0.06)
    assert fit.train_accuracy > 0.97


def test_curvature_term_matters_for_a_curved_boundary():
    a, k, y = synthetic(600, 2)
    with_c = cross_validated_accuracy(a, k, y, folds=5)
    without = cross_validated_accuracy(a, k, y, folds=5, curvature=False)
    assert with_c > 0.97
    assert with_c > without + 0.01


def test_noisy_outcomes_boundary_and_bootstrap_band_cover_the_truth():
    grid = log_grid(0.015, 0.2, 7)
    truth = true_boundary(grid)
    covered = 0
    for seed in (3, 4, 5):
        a, k, y = synthetic(500, seed, noise_scale=0.15)
        band = bootstrap_band(a, k, y, grid, n_boot=120, level=0.95, seed=1)
        assert band.n_boot > 100
        assert np.all(band.lower_g <= band.pga_g) and np.all(band.pga_g <= band.upper_g)
        assert np.all(band.upper_g / band.lower_g < 1.6)  # informative, not vacuous
        covered += int(np.sum((truth >= band.lower_g) & (truth <= band.upper_g)))
        # about as accurate as the generating model itself could be on these noisy outcomes
        assert cross_validated_accuracy(a, k, y) > 0.8
    # a 95 % band covers the truth at (nearly) every point of 3 independent data sets
    assert covered >= 18


def test_probability_is_a_half_on_the_boundary_and_predict_agrees():
    a, k, y = synthetic(300, 4)
    fit = fit_boundary(a, k, y)
    kk = np.array([0.02, 0.05, 0.1])
    b = fit.boundary_pga(kk)
    np.testing.assert_allclose(fit.probability(b, kk), 0.5, atol=1e-9)
    assert np.all(fit.predict(b * 1.01, kk)) and not np.any(fit.predict(b * 0.99, kk))
    assert np.all(fit.boundary_pga(kk, 0.75) > b) and np.all(fit.pga_spread(kk) > 0)


def test_separable_single_line_stays_finite():
    """A noise-free adaptive line (one PGV/PGA) is perfectly separable: the fit stays finite and
    the boundary sits between the highest balanced and the lowest toppled PGA."""
    a = np.array([0.3, 0.4, 0.45, 0.5, 0.55, 0.7])
    y = a > 0.47
    fit = fit_boundary(a, np.full(6, 0.05), y, curvature=False)
    assert np.all(np.isfinite(fit.coef))
    assert 0.45 < fit.boundary_pga(0.05)[0] < 0.5


def test_bad_input_is_refused_with_a_message():
    with pytest.raises(ValueError, match="same length"):
        fit_boundary([0.1, 0.2], [0.1], [0, 1])
    with pytest.raises(ValueError, match="positive"):
        fit_boundary([0.1, -0.2], [0.1, 0.1], [0, 1])
    with pytest.raises(ValueError, match="0/1"):
        fit_boundary([0.1, 0.2], [0.1, 0.1], [0, 2])
    with pytest.raises(ValueError, match="folds"):
        cross_validated_accuracy([0.1, 0.2], [0.1, 0.1], [0, 1], folds=5)
