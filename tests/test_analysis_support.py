"""Where a boundary is supported by trials (shakebot_tui/analysis/support.py)."""

import numpy as np

from shakebot_tui.analysis.support import supported_range


def test_tested_range_is_the_pga_span_of_the_nearby_trials():
    k = np.array([0.01, 0.01, 0.011, 0.05, 0.05, 0.05, 0.05, 0.05, 0.2])
    a = np.array([0.1, 0.9, 0.5, 0.2, 0.3, 0.4, 0.5, 0.6, 3.0])
    r = supported_range(a, k, [0.0105, 0.05], half_window=0.1, min_trials=3)
    np.testing.assert_allclose(r.pga_min_g, [0.1, 0.2])
    np.testing.assert_allclose(r.pga_max_g, [0.9, 0.6])
    assert list(r.n) == [3, 5]
    assert list(r.extrapolated([1.5, 0.45])) == [True, False]
    assert list(r.extrapolated([np.nan, 0.1])) == [True, True]


def test_too_few_trials_nearby_takes_the_nearest_ones():
    k = np.array([0.01, 0.02, 0.04, 0.08, 0.16])
    a = np.array([0.1, 0.2, 0.3, 0.4, 0.5])
    r = supported_range(a, k, [0.03], half_window=0.01, min_trials=2)
    assert r.n[0] == 2 and r.pga_min_g[0] == 0.2 and r.pga_max_g[0] == 0.3
