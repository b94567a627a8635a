"""Adaptive search: trials per PGV/PGA line with the fit-guided bracket probe against plain
bisection (AdaptiveSearch(guided=False)), an ideal Housner block answering (drivers.physics.rocking,
the physics the simulated specimen runs), noise-free and with per-trial noise near the boundary
(the table's PGA off by a normal factor, sigma NOISE). Truth: the block's cosine-pulse boundary
(lowest toppling PGA, bisected to 1e-3 g). A line counts as found when its estimate is within its
tolerance of the truth. Not a timing: the ratio is bisection's trials over the guided search's
(> 1: fewer trials), both measured here on the same blocks and noise draws.

    shakebot bench --only adaptive [--quick] [--json]
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drivers.physics.rocking import cosine_pulse_overturn_boundary, topples_cosine
from shakebot_tui.analysis.adaptive import AdaptiveSearch, SearchLine
from shakebot_tui.benchmarks import BenchResult

BLOCKS = ((0.02, 0.08), (0.015, 0.1), (0.03, 0.09), (0.025, 0.12), (0.02, 0.06), (0.01, 0.08))
LINES = (0.035, 0.045, 0.055, 0.07, 0.085, 0.1, 0.12)
TOLERANCE_G = 0.02
MAX_TRIALS = 16
PGA_MAX_G = 1.2
NOISE = 0.03
SEEDS = (1, 2, 3, 4, 5)


@dataclass(frozen=True)
class Tally:
    """One strategy over many searched lines: trials, lines, lines found within tolerance, the
    largest |estimate - truth| (g) of a found boundary, and each line's trial count."""

    trials: int
    lines: int
    within: int
    worst_g: float
    per_line: tuple[int, ...]

    @property
    def mean(self) -> float:
        return self.trials / self.lines


def truth(b: float, h: float, lines: tuple[float, ...] = LINES) -> dict[float, float | None]:
    """The block's boundary (g) per line within the searched range (None: none up to PGA_MAX_G)."""
    return {p.pgv_pga_s: p.pga_g for p in cosine_pulse_overturn_boundary(b, h, list(lines), pga_max_g=PGA_MAX_G)}


def search_block(b: float, h: float, *, guided: bool, noise: float = 0.0, seed: int = 0,
                 lines: tuple[float, ...] = LINES) -> list[tuple[float, int, float | None]]:
    """(pgv_pga_s, trials, estimate g) per line of one adaptive session on the block (b, h m),
    lines from 0.75 x the uplift PGA b/h g (as experiments.plan starts them) to PGA_MAX_G."""
    rng = np.random.default_rng(seed)
    lo = 0.75 * b / h
    search = AdaptiveSearch([SearchLine(k, lo, PGA_MAX_G, TOLERANCE_G, MAX_TRIALS) for k in lines],
                            guided=guided)

    def oracle(k: float, pga: float) -> bool:
        factor = 1.0 + noise * float(rng.standard_normal()) if noise else 1.0
        return topples_cosine(pga * factor, k, b, h)

    return [(lr.line.pgv_pga_s, len(lr.observations), lr.estimate_g) for lr in search.run(oracle)]


def tally(guided: bool, *, noise: float, seeds: tuple[int, ...],
          blocks: tuple[tuple[float, float], ...] = BLOCKS, lines: tuple[float, ...] = LINES) -> Tally:
    """Every block x seed searched with one strategy (see Tally)."""
    trials, within, worst, per = 0, 0, 0.0, []
    for b, h in blocks:
        true = truth(b, h, lines)
        for seed in seeds:
            for k, n, est in search_block(b, h, guided=guided, noise=noise, seed=seed, lines=lines):
                trials += n
                per.append(n)
                t = true[k]
                ok = (est is None and t is None) or (est is not None and t is not None
                                                     and abs(est - t) <= TOLERANCE_G)
                within += ok
                if ok and est is not None and t is not None:
                    worst = max(worst, abs(est - t))
    return Tally(trials, len(per), within, worst, tuple(per))


def _row(name: str, noise: float, seeds: tuple[int, ...], blocks: tuple[tuple[float, float], ...]) -> BenchResult:
    g = tally(True, noise=noise, seeds=seeds, blocks=blocks)
    s = tally(False, noise=noise, seeds=seeds, blocks=blocks)
    return BenchResult(name, g.mean, "trials per line", baseline="bisection", baseline_value=s.mean,
                       ratio=s.mean / g.mean,
                       note=f"{g.trials} vs {s.trials} trials over {g.lines} lines ({len(blocks)} blocks x "
                            f"{len(seeds)} seeds x {len(LINES)} lines, tolerance {TOLERANCE_G} g); within "
                            f"tolerance {g.within} vs {s.within}")


def run(quick: bool = False) -> list[BenchResult]:
    blocks = BLOCKS[:2] if quick else BLOCKS
    seeds = SEEDS[:1] if quick else SEEDS
    return [_row("adaptive.noise_free", 0.0, (0,), blocks),
            _row(f"adaptive.noise_{NOISE:g}", NOISE, seeds, blocks)]
