"""Least-squares scale fit against synthetic data with a known truth."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shakebot_tui.calibration.errors import CalibrationError
from shakebot_tui.calibration.fit import fit_scale, lstsq_scale, mad_sigma


def test_lstsq_matches_closed_form():
    rng = np.random.default_rng(1)
    x = rng.uniform(0.01, 0.3, 40)
    y = 1.013 * x + rng.normal(0, 1e-4, 40)
    # closed form of the normal equation: s = sum(x y) / sum(x^2)
    assert lstsq_scale(x, y) == pytest.approx(np.dot(x, y) / np.dot(x, x), rel=1e-12)


@settings(max_examples=30, deadline=None)
@given(truth=st.floats(0.8, 1.25), noise=st.floats(0.0, 2e-4), seed=st.integers(0, 2**31))
def test_recovers_truth_within_noise(truth, noise, seed):
    rng = np.random.default_rng(seed)
    x = rng.uniform(0.02, 0.35, 30)
    y = truth * x + rng.normal(0, noise, x.size)
    f = fit_scale(x, y, noise_floor=1e-6)
    # the standard error of s is noise / sqrt(sum x^2); allow 6 of them (and rounding)
    bound = 6 * noise / np.sqrt(np.sum(x * x)) + 1e-12
    assert abs(f.value - truth) <= bound + 6 * 1e-6 / np.sqrt(np.sum(x * x))


def test_outliers_rejected():
    rng = np.random.default_rng(7)
    x = rng.uniform(0.02, 0.35, 25)
    y = 0.987 * x + rng.normal(0, 5e-5, x.size)
    y[[3, 11]] += [0.01, -0.006]  # two gross errors (a misdetected tag)
    f = fit_scale(x, y, noise_floor=1e-5)
    assert set(np.nonzero(~f.kept)[0]) == {3, 11}
    assert abs(f.value - 0.987) < 1e-4
    assert f.rms < 1e-4
    plain = lstsq_scale(x, y)
    assert abs(plain - 0.987) > abs(f.value - 0.987)


def test_too_few_samples():
    with pytest.raises(CalibrationError, match="at least 5"):
        fit_scale([0.1, 0.2, 0.3], [0.1, 0.2, 0.3], what="sigma")
    with pytest.raises(CalibrationError, match="usable samples"):
        fit_scale([0.1, 0.2, np.nan, 0.3, 0.4, 0.5], [0.1, 0.2, 0.3, np.nan, np.nan, 0.5])


def test_zero_x_undetermined():
    with pytest.raises(CalibrationError, match="undetermined"):
        fit_scale(np.zeros(6), np.ones(6))


def test_too_many_outliers_refused():
    rng = np.random.default_rng(3)
    x = rng.uniform(0.02, 0.35, 20)
    y = x.copy()
    y[:8] += rng.uniform(0.01, 0.02, 8)
    with pytest.raises(CalibrationError, match="outliers"):
        fit_scale(x, y, noise_floor=1e-5)


def test_mad_sigma_of_normal():
    r = np.random.default_rng(0).normal(0, 2.0, 20000)
    assert mad_sigma(r) == pytest.approx(2.0, rel=0.03)


def test_intercept_fit_recovers_slope_and_offset():
    rng = np.random.default_rng(5)
    x = rng.uniform(-0.1, 0.3, 30)
    y = 0.994 * x + 0.0123 + rng.normal(0, 2e-5, x.size)
    f = fit_scale(x, y, intercept=True, noise_floor=1e-6)
    assert abs(f.value - 0.994) < 2e-4 and abs(f.offset - 0.0123) < 2e-5
    # through the origin the offset biases the slope: the intercept model is needed here
    assert abs(fit_scale(x, y).value - 0.994) > 1e-3
    with pytest.raises(CalibrationError, match="undetermined"):
        fit_scale(np.full(6, 0.1), np.arange(6.0), intercept=True)


def test_a_reading_whose_frames_disagree_is_retaken():
    """Issue 13 item 14: a sample taken while the bed still moves (frames spread over 0.2 mm) is
    retaken after a longer settle, not handed to the fit as an outlier."""
    from shakebot_tui.calibration.sigma import STILL_SPREAD_M, steady_reading
    from shakebot_tui.calibration.tagview import TagReading

    moving = TagReading(value=0.1003, spread=2e-4, frames=4, tags=4.0)
    still = TagReading(value=0.1000, spread=3e-6, frames=4, tags=4.0)
    readings, waits = [moving, moving, still], []
    got, tries = steady_reading(lambda: readings.pop(0), lambda: waits.append(1))
    assert got is still and tries == 2 and len(waits) == 2
    # never settles: the last reading after the allowed retakes; no tag: None at once
    got, tries = steady_reading(lambda: moving, lambda: None, retakes=3)
    assert got is moving and tries == 3
    assert steady_reading(lambda: None, lambda: None) == (None, 0)
    assert still.spread < STILL_SPREAD_M < moving.spread
