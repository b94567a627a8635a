"""Lognormal fragility per PGV/PGA line and P(topple) contours (shakebot_tui/analysis/fragility.py)."""

import math

import numpy as np
import pytest
from scipy import stats

from shakebot_tui.analysis.boundary import fit_boundary
from shakebot_tui.analysis.fragility import (
    BIN_TRIALS,
    fit_lognormal,
    line_fragilities,
    line_labels,
    probability_contours,
)


def _draw(rng, theta, beta, n_levels=8, per_level=8):
    a = np.repeat(theta * np.exp(np.linspace(-2 * beta, 2 * beta, n_levels)), per_level)
    return a, rng.random(a.size) < stats.norm.cdf(np.log(a / theta) / beta)


def test_medians_recover_known_lognormals_within_their_intervals():
    """300 lines, each from its own lognormal (theta 0.2-0.8 g, beta 0.15-0.5), 64 trials: the
    90 % median interval holds the true median 0.85-0.95 of the time (measured 0.89 over 1000),
    beta's 0.83-0.95 (0.87), and the medians are unbiased."""
    rng = np.random.default_rng(8)
    hit_m = hit_b = 0
    err = []
    for _ in range(300):
        theta, beta = rng.uniform(0.2, 0.8), rng.uniform(0.15, 0.5)
        f = fit_lognormal(*_draw(rng, theta, beta), level=0.9)
        assert f.beta is not None and f.median_lo_g < f.median_g < f.median_hi_g
        hit_m += f.median_lo_g <= theta <= f.median_hi_g
        hit_b += f.beta_lo <= beta <= f.beta_hi
        err.append(math.log(f.median_g / theta))
    assert 0.85 <= hit_m / 300 <= 0.95, hit_m
    assert 0.83 <= hit_b / 300 <= 0.95, hit_b
    assert abs(np.mean(err)) < 0.01 and np.std(err) < 0.12


@pytest.mark.parametrize("theta,beta", [(0.31, 0.2), (0.74, 0.45)])
def test_a_large_line_pins_the_lognormal(theta, beta):
    rng = np.random.default_rng(int(theta * 100))
    f = fit_lognormal(*_draw(rng, theta, beta, 10, 60), level=0.99)
    assert f.median_lo_g <= theta <= f.median_hi_g and f.median_g == pytest.approx(theta, rel=0.05)
    assert f.beta_lo <= beta <= f.beta_hi and f.beta == pytest.approx(beta, rel=0.2)
    wide = fit_lognormal(*_draw(rng, theta, beta, 10, 60), level=0.99)
    narrow = fit_lognormal(*_draw(rng, theta, beta, 10, 60), level=0.5)
    assert (wide.median_hi_g / wide.median_lo_g) > (narrow.median_hi_g / narrow.median_lo_g)


def test_separable_and_one_sided_lines_say_so():
    f = fit_lognormal([0.1, 0.2, 0.3, 0.4], [0, 0, 1, 1])
    assert f.beta is None and f.median_lo_g == 0.2 and f.median_hi_g == 0.3
    assert f.median_g == pytest.approx(math.sqrt(0.06)) and "separable" in f.note
    g = fit_lognormal([0.1, 0.2], [0, 0])
    assert g.median_g is None and "both" in g.note


def test_lines_are_the_data_values_when_few_else_bins():
    k = np.repeat([0.05, 0.1, 0.2], 5)
    label, lines = line_labels(k)
    assert [x[0] for x in lines] == [0.05, 0.1, 0.2] and list(label) == [0] * 5 + [1] * 5 + [2] * 5
    rng = np.random.default_rng(0)
    k = np.exp(rng.uniform(math.log(0.01), math.log(0.3), 600))
    label, lines = line_labels(k)
    counts = np.bincount(label)
    assert len(lines) == 600 // BIN_TRIALS and np.all(np.abs(counts - BIN_TRIALS) <= 1)
    for j, (rep, lo, hi) in enumerate(lines):
        assert lo <= rep <= hi and k[label == j].min() == lo


def test_line_fragilities_follow_a_known_surface_and_contours_hit_their_probability():
    """Outcomes from P = Phi((ln a - ln m(k)) / 0.3) on three lines: each line's median near m(k);
    the logistic fit's 10/50/90 % contours have exactly those probabilities under the fit."""
    rng = np.random.default_rng(3)

    def m(k):
        return 0.3 * (k / 0.05) ** -0.6

    k = np.repeat([0.03, 0.06, 0.12], 200)
    a = m(k) * np.exp(rng.uniform(-0.9, 0.9, k.size))
    y = rng.random(k.size) < stats.norm.cdf(np.log(a / m(k)) / 0.3)
    for f in line_fragilities(a, k, y):
        assert f.median_lo_g <= m(f.pgv_pga_s) <= f.median_hi_g
        assert 0.2 < f.beta < 0.45
    fit = fit_boundary(a, k, y, curvature=False)
    grid = np.array([0.03, 0.06, 0.12])
    c = probability_contours(fit, grid)
    for p, pga in c.items():
        np.testing.assert_allclose(fit.probability(pga, grid), p, atol=1e-9)
    assert np.all(c[0.1] < c[0.5]) and np.all(c[0.5] < c[0.9])
