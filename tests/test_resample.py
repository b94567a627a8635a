"""Accelerometer samples read on other times (perception.resample) against the analytic signal:
no amplitude lost between samples, a drifting chip clock and a missing sample included."""

import numpy as np
import pytest

from shakebot_tui.perception.resample import regular_samples, samples_at


def _sensor(f_hz: float, *, ppm: float = 20.0, drop: int | None = 57):
    k = np.arange(400)
    t = 3.0001 + k * 0.005 * (1 + ppm * 1e-6)
    y = np.sin(2 * np.pi * f_hz * t)
    if drop is not None:
        t, y = np.delete(t, drop), np.delete(y, drop)
    return t, y


@pytest.mark.parametrize("f_hz", [2.0, 10.0, 25.0])
def test_reading_halfway_between_samples_keeps_the_amplitude(f_hz):
    t, y = _sensor(f_hz)
    grid = np.arange(3.05, 4.9, 0.005) + 0.0025            # halfway between the samples
    got = samples_at(grid, t, y)
    err = np.max(np.abs(got - np.sin(2 * np.pi * f_hz * grid)))
    assert err < 2e-3
    linear = np.interp(grid, t, y)                          # what the grid read before: a low-pass
    assert np.max(np.abs(linear - np.sin(2 * np.pi * f_hz * grid))) > 5 * err


def test_the_grid_follows_the_chip_clock_and_marks_the_filled_sample():
    t, y = _sensor(10.0)
    s = regular_samples(t, y)
    assert s is not None and s.dt == pytest.approx(0.005 * (1 + 20e-6), rel=1e-9)
    assert s.filled.sum() == 1 and bool(s.filled[57])
    assert np.isnan(samples_at(np.array([2.9, 5.1]), t, y)).all()


def test_irregular_samples_fall_back_to_linear_reading():
    t = np.sort(np.random.default_rng(1).uniform(0.0, 1.0, 200))
    y = 2.0 * t
    assert regular_samples(t, y) is None
    grid = np.linspace(0.1, 0.9, 50)
    assert samples_at(grid, t, y) == pytest.approx(2.0 * grid, abs=1e-9)
