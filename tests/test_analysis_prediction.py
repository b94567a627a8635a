"""Rocking prediction (shakebot_tui/analysis/prediction.py): the shared Housner physics as a band."""

import math

import numpy as np

import drivers.physics.rocking as rocking
from shakebot_tui.analysis import prediction
from shakebot_tui.analysis.prediction import rocking_prediction


def test_uses_the_simulators_physics_not_a_copy():
    assert prediction.cosine_pulse_overturn_boundary is rocking.cosine_pulse_overturn_boundary


def test_band_brackets_nominal_and_long_pulses_tend_to_uplift():
    band = rocking_prediction(0.02, 0.08, [0.05, 0.1, 1.0], pga_max_g=1.5)
    assert np.all(band.lower_g <= band.pga_g) and np.all(band.pga_g <= band.upper_g)
    assert band.uplift_g == 0.25
    # quasi-static limit: a pulse much longer than the block's 1/p topples once it uplifts
    assert math.isclose(band.pga_g[-1], 0.25, rel_tol=0.03)
    # the slimmer (-5 % b, +5 % h) block is the lower edge: tan(alpha) 0.2262 at long pulses
    assert math.isclose(band.lower_g[-1], 0.02 * 0.95 / (0.08 * 1.05), rel_tol=0.03)
    assert band.contains([0.05], [band.pga_g[0]])[0]
    assert not band.contains([0.05], [band.upper_g[0] + 0.05])[0]


def test_no_geometry_tolerance_and_no_spread_collapses_the_band():
    band = rocking_prediction(0.02, 0.08, [0.08], geometry_tolerance=0.0, restitution_spread=0.0)
    assert band.lower_g[0] == band.upper_g[0] == band.pga_g[0]
