"""Held-out accuracy, log-loss and Brier score (shakebot_tui/analysis/scores.py)."""

import math

import numpy as np
import pytest

from shakebot_tui.analysis.boundary import cross_validated_accuracy, fit_boundary
from shakebot_tui.analysis.scores import brier, cross_validate, held_out_probabilities, log_loss
from test_analysis_bootstrap import grouped_outcomes


def test_log_loss_and_brier_by_hand():
    p = np.array([0.9, 0.2, 0.5])
    y = np.array([1, 0, 1])
    assert log_loss(p, y) == pytest.approx(-(math.log(0.9) + math.log(0.8) + math.log(0.5)) / 3)
    assert brier(p, y) == pytest.approx((0.01 + 0.04 + 0.25) / 3)
    assert math.isfinite(log_loss(np.array([0.0, 1.0]), np.array([1, 0])))  # clipped, not inf


@pytest.mark.parametrize("seed,slope", [(1, 6.0), (2, 12.0)])
def test_held_out_scores_approach_those_of_the_true_model(seed, slope):
    """Outcomes drawn from a known logistic surface: the held-out log-loss and Brier score of the
    fit come within a few hundredths of what the true probabilities score on the same outcomes."""
    rng = np.random.default_rng(seed)
    n = 1500
    k = np.exp(rng.uniform(math.log(0.01), math.log(0.25), n))
    a = 0.3 * (k / 0.05) ** -0.7 * np.exp(rng.uniform(-1.0, 1.0, n))
    p_true = 1 / (1 + np.exp(-slope * (np.log(a) - np.log(0.3 * (k / 0.05) ** -0.7))))
    y = rng.random(n) < p_true
    sc = cross_validate(a, k, y, scheme="kfold", folds=5)
    assert sc.log_loss == pytest.approx(log_loss(p_true, y), abs=0.015)
    assert sc.brier == pytest.approx(brier(p_true, y), abs=0.006)
    assert sc.log_loss < 0.6 * sc.base_log_loss
    assert sc.accuracy == cross_validated_accuracy(a, k, y, folds=5)


def test_leave_one_group_out_predicts_each_group_from_a_fit_without_it():
    c, a, k, y, g = grouped_outcomes(np.random.default_rng(3))
    p, n_folds = held_out_probabilities(a, k, y, scheme="group", groups=g)
    assert n_folds == 40
    test = g == "7"
    fit = fit_boundary(a[~test], k[~test], y[~test])
    np.testing.assert_allclose(p[test], fit.probability(a[test], k[test]))


def test_group_cv_is_more_pessimistic_than_kfold_when_motions_differ():
    """Strong per-motion effects: k-fold sees other trials of the same motion, leave-one-motion-
    out does not, so its log-loss is higher (summed over data sets to keep it stable)."""
    rng = np.random.default_rng(4)
    kf = gr = 0.0
    for _ in range(5):
        c, a, k, y, g = grouped_outcomes(rng)
        kf += cross_validate(a, k, y, scheme="kfold").log_loss
        gr += cross_validate(a, k, y, scheme="group", groups=g).log_loss
    assert gr > kf


def test_bad_schemes_are_refused():
    a, k, y = np.array([0.1, 0.2, 0.3, 0.4]), np.full(4, 0.05), np.array([0, 0, 1, 1])
    with pytest.raises(ValueError, match="must be one of kfold, group"):
        cross_validate(a, k, y, scheme="loo")
    with pytest.raises(ValueError, match="needs one group label per outcome"):
        cross_validate(a, k, y, scheme="group")
    with pytest.raises(ValueError, match="at least 2 groups"):
        cross_validate(a, k, y, scheme="group", groups=["a"] * 4)
