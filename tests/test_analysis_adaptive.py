"""Adaptive boundary search (shakebot_tui/analysis/adaptive.py).

The oracle is the Housner block itself (drivers.physics.rocking, single cosine pulse, noise-free): the
truth is a dense 0.005 g scan of the same oracle. The engine-driven version is wired by the lead."""

import numpy as np
import pytest

from drivers.rigconfig import Mechanics
from drivers.physics.rocking import topples_cosine
from drivers.units import G
from shakebot_tui.analysis.adaptive import (
    AdaptiveSearch,
    SearchLine,
    cosine_pulse_pga_limit_g,
    pga_limit_for,
    suggest_next,
)

B, H = 0.02, 0.08  # the shipped sim specimen
LINES = (0.03, 0.05, 0.08, 0.12)
MECH = Mechanics()


def envelope_max(kappa):
    return pga_limit_for(MECH, kappa)


def dense_boundary(kappa, hi):
    """Lowest PGA of a 0.005 g scan that topples the block."""
    for x in np.arange(0.05, hi + 1e-9, 0.005):
        if topples_cosine(float(x), kappa, B, H):
            return float(x)
    return None


def test_envelope_limit_follows_the_pulse_peaks():
    # PGV = k PGA <= 0.5 m/s, 2 A = 2 k^2 PGA <= usable travel 0.365 m, PGA <= 11.8 m/s^2
    assert cosine_pulse_pga_limit_g(0.1, max_velocity_mps=0.5, max_acceleration_mps2=11.8,
                                    max_displacement_m=0.365) == pytest.approx(0.5 / 0.1 / G)
    assert cosine_pulse_pga_limit_g(0.01, max_velocity_mps=0.5, max_acceleration_mps2=11.8,
                                    max_displacement_m=0.365) == pytest.approx(11.8 / G)
    assert cosine_pulse_pga_limit_g(0.5, max_velocity_mps=5, max_acceleration_mps2=11.8,
                                    max_displacement_m=0.365) == pytest.approx(0.365 / 2 / 0.25 / G)


@pytest.mark.parametrize("order", [LINES, LINES[::-1]])
def test_finds_the_rocking_block_boundary_within_2cg_in_at_most_8_trials(order):
    search = AdaptiveSearch([SearchLine(k, 0.05, envelope_max(k), 0.02, 8) for k in order])
    calls = []

    def oracle(kappa, pga):
        calls.append((kappa, pga))
        assert 0.05 <= pga <= envelope_max(kappa) + 1e-9  # never outside the envelope
        return topples_cosine(pga, kappa, B, H)

    results = search.run(oracle)
    assert len(results) == 4
    for lr in results:
        truth = dense_boundary(lr.line.pgv_pga_s, lr.line.pga_max_g)
        assert truth is not None
        assert len(lr.observations) <= 8
        assert lr.estimate_g == pytest.approx(truth, abs=0.02), (lr.line, lr.observations)
    assert len(calls) <= 32


def test_safe_island_over_the_top_of_the_range_is_not_taken_for_no_boundary():
    """Topples from 0.40 g except a safe island 0.70-1.00 g; the range's top (0.9 g) is in it."""
    def oracle(pga):
        return pga >= 0.40 and not 0.70 <= pga <= 1.00

    obs = []
    for _ in range(20):
        s = suggest_next(obs, pga_min_g=0.05, pga_max_g=0.9, tolerance_g=0.02, max_trials=20)
        if s.done:
            break
        obs.append((s.pga_g, oracle(s.pga_g)))
    assert s.estimate_g == pytest.approx(0.40, abs=0.02)


def test_island_below_a_converged_bracket_is_found_with_budget_to_spare():
    """Bisection first lands in a safe island (0.5-0.9 g) above the true boundary (0.3 g) and
    converges on the island's upper edge; the hidden-region probe finds the real boundary."""
    def oracle(pga):
        return pga >= 0.30 and not 0.50 <= pga <= 0.90

    obs = []
    for _ in range(30):
        s = suggest_next(obs, pga_min_g=0.05, pga_max_g=1.2, tolerance_g=0.02, max_trials=30)
        if s.done:
            break
        obs.append((s.pga_g, oracle(s.pga_g)))
    assert s.estimate_g == pytest.approx(0.30, abs=0.02)
    # without the probe (monotonicity assumed) the same search is fooled
    obs = []
    for _ in range(30):
        s = suggest_next(obs, pga_min_g=0.05, pga_max_g=1.2, tolerance_g=0.02, max_trials=30,
                         island_gap_g=None)
        if s.done:
            break
        obs.append((s.pga_g, oracle(s.pga_g)))
    assert s.estimate_g == pytest.approx(0.90, abs=0.02)


def _noisy_runs(retest, seeds=range(30), budget=16, flip=0.1, boundary=0.45):
    good = 0
    for seed in seeds:
        rng = np.random.default_rng(seed)
        obs = []
        for _ in range(budget):
            s = suggest_next(obs, pga_min_g=0.05, pga_max_g=1.2, tolerance_g=0.02,
                             max_trials=budget, retest=retest)
            if s.done:
                break
            top = s.pga_g >= boundary
            obs.append((s.pga_g, (not top) if rng.random() < flip else top))
        if s.estimate_g is not None and abs(s.estimate_g - boundary) <= 0.04:
            good += 1
    return good


def test_noisy_outcomes_are_re_tested_and_still_converge():
    """A specimen whose outcome flips with probability 0.1: re-testing the bracket ends (until
    each leads by two votes) and breaking ties keeps the estimate within 0.04 g of the 0.45 g
    boundary in most of 30 seeded runs - clearly more often than plain bisection does."""
    robust = _noisy_runs(True)
    plain = _noisy_runs(False)
    assert robust >= 22
    assert robust >= plain + 3


def test_suggestions_stay_in_range_and_respect_the_budget():
    obs = []
    s = suggest_next(obs, pga_min_g=0.1, pga_max_g=0.5, max_trials=3)
    assert s.pga_g == pytest.approx(0.3) and not s.done
    obs = [(0.3, False), (0.4, False), (0.45, False)]
    s = suggest_next(obs, pga_min_g=0.1, pga_max_g=0.5, max_trials=3)
    assert s.done and "budget" in s.reason
    # nothing topples anywhere: reported as no boundary, not a made-up one
    obs = []
    for _ in range(12):
        s = suggest_next(obs, pga_min_g=0.1, pga_max_g=0.5, max_trials=12)
        if s.done:
            break
        assert 0.1 <= s.pga_g <= 0.5
        obs.append((s.pga_g, False))
    assert s.done and s.estimate_g is None and "nothing toppled" in s.reason
    with pytest.raises(ValueError, match="min < max"):
        suggest_next([], pga_min_g=0.5, pga_max_g=0.1)


def test_observe_refuses_unknown_lines():
    search = AdaptiveSearch([SearchLine(0.05)])
    with pytest.raises(ValueError, match="not one of the search lines"):
        search.observe(0.07, 0.3, True)


def test_lines_are_capped_to_the_envelope():
    search = AdaptiveSearch([SearchLine(0.12, 0.05, 1.2), SearchLine(0.03, 0.05, 2.0)],
                            pga_limit_g=lambda k: pga_limit_for(MECH, k))
    caps = [lr.line.pga_max_g for lr in search.lines]
    assert caps[0] == pytest.approx(0.5 / 0.12 / G)  # PGV 0.5 m/s at PGV/PGA 0.12 s
    assert caps[1] == pytest.approx(MECH.max_acceleration_mps2 / G)
    with pytest.raises(ValueError, match="envelope allows at most"):
        AdaptiveSearch([SearchLine(5.0, 0.05, 1.2)], pga_limit_g=lambda k: pga_limit_for(MECH, k))


def test_a_refusal_cuts_the_line_and_the_search_goes_on_inside_what_is_left():
    """One refused PGA never ends a line: above an envelope limit the range ends below it, a
    too-small (or predicted-to-miss) PGA moves its start above it; only a range cut to nothing
    ends the line, naming the engine's reason (issue 23: the search played nothing)."""
    s = AdaptiveSearch([SearchLine(0.1, 0.05, 1.2, 0.02, 8)])
    k, first = s.next_motion()
    s.refuse(k, first, "velocity: peak too high", above=True)
    k2, nxt = s.next_motion()
    assert k2 == k and nxt < first and s.lines[0].line.pga_max_g < first
    s.refuse(k, 0.06, "predicted to miss", above=False)
    assert s.lines[0].line.pga_min_g > 0.06
    res = s.run(lambda kk, pga: topples_cosine(pga, kk, B, H))
    want = dense_boundary(0.1, first)
    assert res[0].estimate_g == pytest.approx(want, abs=0.03)
    assert [p for p, _ in res[0].refused] == [first, 0.06]
    s2 = AdaptiveSearch([SearchLine(0.1, 0.2, 0.3, 0.02, 8), SearchLine(0.05, 0.2, 1.2, 0.02, 8)])
    s2.refuse(0.1, 0.2, "acceleration", above=True)        # nothing of the first line is left
    assert s2.next_motion()[0] == 0.05                      # the next line goes on
    first_line = s2.results()[0]
    assert first_line.done and "refuses this line from 0.2 g: acceleration" in first_line.suggestion.reason
