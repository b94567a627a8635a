"""The fit-guided adaptive search (analysis/adaptive_guide.py, issue 15 item 6) against plain
bisection, an ideal Housner block answering (drivers.physics.rocking) on blocks of several b/h."""

import math
import re
from pathlib import Path

import numpy as np
import pytest

from drivers.physics.rocking import topples_cosine
from shakebot_tui.analysis.adaptive import AdaptiveSearch, SearchLine
from shakebot_tui.analysis.adaptive_guide import bisection_trials, gallop_step, guided_probe
from shakebot_tui.benchmarks import adaptive as bench

README = Path(__file__).resolve().parent.parent / "README.md"


def test_bisection_trials_is_the_log2_count():
    assert bisection_trials(0.03, 0.03) == 0
    assert bisection_trials(0.031, 0.03) == 1
    assert bisection_trials(0.06, 0.03) == 1
    assert bisection_trials(0.0601, 0.03) == 2
    assert bisection_trials(1.0, 0.03) == math.ceil(math.log2(1.0 / 0.03))


def test_a_guided_probe_never_costs_more_than_bisection_in_the_worst_case():
    """Whatever the belief, both halves the probe leaves need at most one bisection trial fewer
    than the bracket: the line converges within the trials bisection would use."""
    rng = np.random.default_rng(7)
    for _ in range(400):
        lo = rng.uniform(0.1, 1.0)
        hi = lo + rng.uniform(0.031, 0.8)
        centre, spread = rng.uniform(0.0, 2.0), rng.uniform(0.001, 0.3)
        x = guided_probe(lo, hi, 0.03, centre, spread)
        n = bisection_trials(hi - lo, 0.03)
        assert lo < x < hi
        assert max(bisection_trials(x - lo, 0.03), bisection_trials(hi - x, 0.03)) <= n - 1
    assert guided_probe(0.2, 0.5, 0.03, None, None) == pytest.approx(0.35)


def test_a_confident_belief_brackets_in_one_step_a_vague_one_gallops_wide():
    assert gallop_step(0.03, 0.005) < 0.03           # the two probes already bracket within tolerance
    assert gallop_step(0.03, 0.3) > 2 * gallop_step(0.03, 0.005)


def _final_bracket_is_a_true_transition(b, h, guided):
    """Noise-free: every line that converged ends on a balanced level and a toppling level at most
    1.5 tolerance apart (the bisection guarantee), for both strategies."""
    lo = 0.75 * b / h
    search = AdaptiveSearch([SearchLine(k, lo, bench.PGA_MAX_G, bench.TOLERANCE_G, bench.MAX_TRIALS)
                             for k in bench.LINES], guided=guided)
    for lr in search.run(lambda k, a: topples_cosine(a, k, b, h)):
        s = lr.suggestion
        assert s.done and s.reason == "bracket within tolerance", (b, h, lr.line, s)
        b_star, t_star = s.bracket
        assert t_star - b_star <= 1.5 * bench.TOLERANCE_G + 1e-12
        k = lr.line.pgv_pga_s
        assert topples_cosine(t_star, k, b, h) and not topples_cosine(b_star, k, b, h)


@pytest.mark.parametrize("b,h", bench.BLOCKS)
def test_every_line_converges_to_a_true_transition(b, h):
    _final_bracket_is_a_true_transition(b, h, guided=True)


def test_noise_free_fewer_trials_and_as_many_boundaries():
    """Over the blocks: fewer trials in total, and at least as many lines within tolerance of the
    block's lowest toppling PGA (where a narrow toppling window sits below a safe band, which
    strategy lands in it is luck: today each finds some the other misses)."""
    g_total = s_total = g_ok = s_ok = 0
    for b, h in bench.BLOCKS:
        true = bench.truth(b, h)
        g = bench.search_block(b, h, guided=True)
        s = bench.search_block(b, h, guided=False)
        for (k, ng, eg), (_, ns, es) in zip(g, s):
            g_total += ng
            s_total += ns
            g_ok += eg is not None and abs(eg - true[k]) <= bench.TOLERANCE_G
            s_ok += es is not None and abs(es - true[k]) <= bench.TOLERANCE_G
    assert g_total < s_total and g_ok >= s_ok


@pytest.fixture(scope="module")
def bench_rows():
    return {r.name: r for r in bench.run()}


def test_with_noise_fewer_trials_on_average_and_as_many_boundaries(bench_rows):
    """Per-trial noise near the boundary (PGA x N(1, 0.03)), 6 blocks x 5 seeds x 7 lines: the
    guided search needs fewer trials per line; it finds nearly as many boundaries within tolerance
    (fewer repeats leave a noisy flip less chance to be caught)."""
    row = bench_rows[f"adaptive.noise_{bench.NOISE:g}"]
    assert row.value < row.baseline_value
    g, s = map(int, re.search(r"within tolerance (\d+) vs (\d+)", row.note).groups())
    n = len(bench.BLOCKS) * len(bench.SEEDS) * len(bench.LINES)
    assert g / n >= 0.9 and g >= s - 0.02 * n


def test_readme_quotes_the_bench(bench_rows):
    """README's figures are what `shakebot bench --only adaptive` prints."""
    text = " ".join(README.read_text().split())   # figures may wrap across lines
    for row in bench_rows.values():
        trials = re.search(r"(\d+) vs (\d+) trials over (\d+) lines", row.note).group(0)
        within = re.search(r"within tolerance (\d+ vs \d+)", row.note).group(1)
        assert f"{row.value:.2f} vs {row.baseline_value:.2f} trials per line" in text, row
        assert trials in text and f"within tolerance {within}" in text, row
