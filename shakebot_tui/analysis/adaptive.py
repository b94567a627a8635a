"""Adaptive boundary search: which PGA to try next on each PGV/PGA line.

The boundary on a line is the LOWEST PGA that topples the specimen. Rocking blocks are not
monotonic in PGA (short pulses show "safe islands" above the boundary) and real outcomes are noisy,
so the search never trusts monotonicity blindly:

- outcomes are pooled per PGA level by majority (a tie is re-tested to break it);
- the bracket is (highest balanced level below the lowest toppling level, lowest toppling level):
  a toppling outcome found lower down - an island's lower edge, a surprise - restarts the bracket
  there automatically;
- the first probe on a line is where the current fit of the other lines is most uncertain (its
  p = 0.5 contour), then the bracket is found by galloping outwards from it; without a fit the
  whole allowed range is bisected; inside a bracket the fit's belief (centre, spread) places the
  probe (analysis.adaptive_guide: never more trials than bisection, fewer when the fit is right);
- before a converged bracket is trusted both its ends are re-tested (budget permitting); a
  disagreement turns the level into a tie and the search goes on;
- if nothing topples even at the range's top, lower untested gaps are probed (an island may cover
  the top) before "no boundary in range" is reported.

`suggest_next` is a pure function of one line's observation history; `AdaptiveSearch` runs several
lines in order and carries a fitted prior from the finished lines to the next.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

from shakebot_tui.analysis.adaptive_guide import gallop_step, guided_probe
from shakebot_tui.analysis.adaptive_line import (
    LineState, SearchLine, Suggestion, before_toppling, below_first_topple, converged,
)
from shakebot_tui.analysis.boundary import fit_boundary
from shakebot_tui.analysis.pga_limits import cosine_pulse_pga_limit_g, pga_limit_for
def suggest_next(observations: Sequence[tuple[float, bool]], *, pga_min_g: float, pga_max_g: float,
                 tolerance_g: float = 0.02, max_trials: int = 8, prior_g: float | None = None,
                 prior_spread_g: float | None = None, retest: bool = True,
                 island_gap_g: float | None = -1.0, guided: bool = False) -> Suggestion:
    """The next PGA (g) to test on one line given its (pga_g, toppled) history.

    The search stops when the bracket is narrower than 1.5 tolerance_g (so its midpoint is within
    0.75 tolerance_g of the boundary, leaving room for a coarse reference grid) and its ends have
    been re-tested, or when max_trials are used. With budget left, any untested gap wider than
    island_gap_g between the balanced levels below the bracket is probed too (a toppling outcome
    there means the bracket sat on a safe island); the default (-1) is a quarter of the range,
    None turns the check off. guided: a bracket is probed where the prior (prior_g, spread)
    expects the fewest trials (adaptive_guide.guided_probe) instead of at its midpoint.
    """
    lo_lim, hi_lim = float(pga_min_g), float(pga_max_g)
    if not (0 < lo_lim < hi_lim):
        raise ValueError(f"PGA range [{pga_min_g!r}, {pga_max_g!r}] g: need 0 < min < max")
    if island_gap_g is not None and island_gap_g < 0:
        island_gap_g = 0.25 * (hi_lim - lo_lim)
    if tolerance_g <= 0:
        raise ValueError(f"tolerance_g = {tolerance_g!r}: must be positive")
    st = LineState.of(observations, lo_lim, hi_lim, tolerance_g, max_trials)
    if prior_spread_g is None and prior_g is not None:
        prior_spread_g = 0.1 * prior_g
    spread = max(2.0 * tolerance_g, prior_spread_g or 0.0)
    if guided and prior_spread_g:
        spread = gallop_step(st.stop_w, prior_spread_g)
    t_star, b_star = st.t_star, st.b_star
    # 1. a level with a tied outcome is re-tested first (breaks noise ties near the boundary)
    ties = sorted(x for x, l in st.labels.items() if l == "?" and (b_star is None or x > b_star))
    if ties and st.n < max_trials:
        return st.out(ties[0], f"outcomes tie at {ties[0]:.4g} g: re-test")
    if t_star is None:                       # 2. no toppling yet
        return before_toppling(st, prior_g, spread)
    if b_star is None:                       # 3. toppled somewhere but nothing balanced below it
        return below_first_topple(st, t_star, prior_g, spread)
    if st.hi - st.lo > st.stop_w:            # 4. a bracket: bisect it, or probe it where the fit says
        mid = 0.5 * (st.lo + st.hi)
        x = guided_probe(st.lo, st.hi, st.stop_w, prior_g, prior_spread_g) if guided else mid
        return st.out(x, "bisect the bracket" if x == mid else "probe the bracket where the fit expects it")
    return converged(st, t_star, b_star, retest, island_gap_g)  # 5./6. converged


@dataclass
class LineResult:
    line: SearchLine
    observations: list[tuple[float, bool]] = field(default_factory=list)
    suggestion: Suggestion | None = None
    refused: list[tuple[float, str]] = field(default_factory=list)   # (PGA g, the engine's reason)
    closed: str | None = None        # why the refusals left nothing of the line to search

    @property
    def done(self) -> bool:
        return self.suggestion is not None and self.suggestion.done

    @property
    def estimate_g(self) -> float | None:
        return None if self.suggestion is None else self.suggestion.estimate_g


class AdaptiveSearch:
    """Several PGV/PGA lines searched one after another.

    next_motion() -> (pgv_pga_s, pga_g) or None when all lines are done; observe() records the
    outcome of that motion. Lines after the first start where the logistic fit of all outcomes so
    far is most uncertain (or at a caller-given prior(pgv_pga_s) -> pga_g, e.g. rocking theory).
    """

    def __init__(self, lines: Sequence[Any], *, prior: Callable[[float], float] | None = None,
                 retest: bool = True, island_gap_g: float | None = -1.0,
                 pga_limit_g: Callable[[float], float] | None = None, guided: bool = True) -> None:
        """lines: SearchLine-like objects (e.g. experiment profile adaptive lines).
        pga_limit_g(pgv_pga_s) -> the envelope's largest PGA (g) on that line (e.g. a partial of
        pga_limit_for(mechanics, ...)): each line's pga_max_g is lowered to it. guided: brackets
        are probed where the fit expects the boundary (False: plain bisection)."""
        lines = [SearchLine.of(x) for x in lines]
        if not lines:
            raise ValueError("adaptive search needs at least one PGV/PGA line")
        if pga_limit_g is not None:
            capped = []
            for ln in lines:
                cap = float(pga_limit_g(ln.pgv_pga_s))
                if cap <= ln.pga_min_g:
                    raise ValueError(f"PGV/PGA {ln.pgv_pga_s:g} s: the envelope allows at most "
                                     f"{cap:.4g} g, not above pga_min_g = {ln.pga_min_g:g} g")
                capped.append(dataclasses.replace(ln, pga_max_g=min(ln.pga_max_g, cap)))
            lines = capped
        self.lines = [LineResult(x) for x in lines]
        self._prior = prior
        self._retest = retest
        self._island_gap = island_gap_g
        self._current = 0
        self._guided = guided

    def _prior_for(self, line: SearchLine) -> tuple[float | None, float | None]:
        if self._prior is not None:
            return float(self._prior(line.pgv_pga_s)), None
        a, k, y = [], [], []
        for lr in self.lines:
            if not lr.done or lr.line is line:
                continue  # only finished lines: the prior stays fixed while a line is searched
            for pga, top in lr.observations:
                a.append(pga)
                k.append(lr.line.pgv_pga_s)
                y.append(top)
        done_k = {lr.line.pgv_pga_s for lr in self.lines if lr.done and lr.estimate_g is not None}
        if len(done_k) < 2 or not any(y) or all(y):
            return None, None
        fit = fit_boundary(a, k, y, curvature=len(done_k) >= 3)
        if not fit.increasing:
            return None, None
        est = float(fit.boundary_pga(line.pgv_pga_s)[0])
        if not math.isfinite(est):
            return None, None
        # how far off the fit has been on the finished lines sets the galloping step
        errs = [abs(float(fit.boundary_pga(lr.line.pgv_pga_s)[0]) - lr.estimate_g)
                for lr in self.lines if lr.done and lr.estimate_g is not None]
        return est, max(errs + [0.05 * est])

    def _suggest(self, lr: LineResult) -> Suggestion:
        if lr.closed is not None:                         # refusals left nothing to search
            st = LineState.of(lr.observations, lr.line.pga_min_g, lr.line.pga_max_g, lr.line.tolerance_g,
                               lr.line.max_trials)
            lr.suggestion = Suggestion(None, True, st.estimate(), (st.b_star, st.t_star), lr.closed,
                                       len(lr.observations))
            return lr.suggestion
        prior, spread = self._prior_for(lr.line)
        s = suggest_next(lr.observations, pga_min_g=lr.line.pga_min_g, pga_max_g=lr.line.pga_max_g,
                         tolerance_g=lr.line.tolerance_g, max_trials=lr.line.max_trials,
                         prior_g=prior, prior_spread_g=spread, retest=self._retest,
                         island_gap_g=self._island_gap, guided=self._guided)
        lr.suggestion = s
        return s

    def next_motion(self) -> tuple[float, float] | None:
        while self._current < len(self.lines):
            lr = self.lines[self._current]
            s = self._suggest(lr)
            if not s.done and s.pga_g is not None:
                return lr.line.pgv_pga_s, s.pga_g
            self._current += 1
        return None

    def observe(self, pgv_pga_s: float, pga_g: float, toppled: bool) -> None:
        for lr in self.lines:
            if math.isclose(lr.line.pgv_pga_s, pgv_pga_s, rel_tol=1e-9, abs_tol=1e-12):
                lr.observations.append((float(pga_g), bool(toppled)))
                lr.suggestion = None
                return
        raise ValueError(f"pgv_pga_s = {pgv_pga_s!r} s is not one of the search lines "
                         f"({', '.join(f'{l.line.pgv_pga_s:g}' for l in self.lines)})")

    def refuse(self, pgv_pga_s: float, pga_g: float, reason: str, *, above: bool = True) -> None:
        """The engine refused (or would refuse) this motion: the line's range is cut there and the
        search goes on inside what is left. above=True: every larger PGA is refused too (an
        envelope limit), so the range ends just below pga_g; False (too small to make, predicted
        to miss): it starts just above. A range cut to nothing ends the line, saying why."""
        lr = self._line(pgv_pga_s)
        lr.refused.append((float(pga_g), reason))
        ln = lr.line
        lo, hi = ln.pga_min_g, ln.pga_max_g
        if above:
            hi = min(hi, float(pga_g) * (1.0 - 1e-3))
        else:
            lo = max(lo, float(pga_g) * (1.0 + 1e-3))
        if hi > lo:
            lr.line = dataclasses.replace(ln, pga_min_g=lo, pga_max_g=hi)
        else:
            lr.closed = f"the rig refuses this line from {pga_g:.4g} g: {reason}"
        lr.suggestion = None

    def _line(self, pgv_pga_s: float) -> LineResult:
        for lr in self.lines:
            if math.isclose(lr.line.pgv_pga_s, pgv_pga_s, rel_tol=1e-9, abs_tol=1e-12):
                return lr
        raise ValueError(f"pgv_pga_s = {pgv_pga_s!r} s is not one of the search lines "
                         f"({', '.join(f'{l.line.pgv_pga_s:g}' for l in self.lines)})")

    @property
    def done(self) -> bool:
        return self.next_motion() is None

    def results(self) -> list[LineResult]:
        for lr in self.lines:
            if lr.suggestion is None:
                self._suggest(lr)
        return self.lines

    def run(self, oracle: Callable[[float, float], bool], max_total: int = 10_000) -> list[LineResult]:
        """Drive the search with oracle(pgv_pga_s, pga_g) -> toppled (a simulator, a model)."""
        for _ in range(max_total):
            nxt = self.next_motion()
            if nxt is None:
                break
            self.observe(nxt[0], nxt[1], bool(oracle(*nxt)))
        return self.results()


__all__ = ["Suggestion", "SearchLine", "suggest_next", "AdaptiveSearch", "LineResult", "cosine_pulse_pga_limit_g",
           "pga_limit_for"]
