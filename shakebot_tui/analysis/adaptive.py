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
from shakebot_tui.analysis.boundary import fit_boundary
from shakebot_tui.analysis.pga_limits import cosine_pulse_pga_limit_g, pga_limit_for

_LEVEL_DIGITS = 6  # PGA levels closer than 1e-6 g are the same level


@dataclass(frozen=True)
class Suggestion:
    """What to do next on one line. pga_g None when done; estimate_g is the current boundary."""

    pga_g: float | None
    done: bool
    estimate_g: float | None
    bracket: tuple[float | None, float | None]
    reason: str
    trials: int


@dataclass(frozen=True)
class SearchLine:
    """One PGV/PGA line to search (also an experiment profile's [[adaptive]] line)."""

    pgv_pga_s: float
    pga_min_g: float = 0.05
    pga_max_g: float = 1.2
    tolerance_g: float = 0.02
    max_trials: int = 8

    def __post_init__(self) -> None:
        for name in ("pgv_pga_s", "pga_min_g", "pga_max_g", "tolerance_g"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"adaptive line {name} = {v!r}: must be a positive number")
        if self.pga_max_g <= self.pga_min_g:
            raise ValueError(f"adaptive line pga_max_g = {self.pga_max_g!r} must exceed "
                             f"pga_min_g = {self.pga_min_g!r}")
        if not (isinstance(self.max_trials, int) and self.max_trials >= 1):
            raise ValueError(f"adaptive line max_trials = {self.max_trials!r}: must be an integer >= 1")

    @classmethod
    def of(cls, obj: Any) -> "SearchLine":
        """From any object (or mapping) with these field names, e.g. experiments' AdaptiveLine."""
        if isinstance(obj, SearchLine):
            return obj
        get = obj.get if isinstance(obj, dict) else (lambda k, d=None: getattr(obj, k, d))
        # values of any object's fields: __post_init__ checks them
        kw: dict[str, Any] = {k: get(k) for k in ("pgv_pga_s", "pga_min_g", "pga_max_g",
                                                  "tolerance_g", "max_trials")
                              if get(k) is not None}
        return cls(**kw)


def _levels(observations: Sequence[tuple[float, bool]]) -> dict[float, list[int]]:
    lv: dict[float, list[int]] = {}
    for pga, top in observations:
        key = round(float(pga), _LEVEL_DIGITS)
        c = lv.setdefault(key, [0, 0])
        c[0 if top else 1] += 1
    return lv


def _label(c: list[int]) -> str:
    return "T" if c[0] > c[1] else ("B" if c[1] > c[0] else "?")


@dataclass(frozen=True)
class _LineState:
    """One line's pooled history and its bracket (PGA levels in g).

    counts: level -> [toppled, balanced]; labels: level -> "T" / "B" / "?" (tie). t_star is the
    lowest toppling (or tied) level, b_star the highest balanced level below it (None: none yet).
    """

    counts: dict[float, list[int]]
    labels: dict[float, str]
    n: int
    lo_lim: float
    hi_lim: float
    max_trials: int
    stop_w: float
    top_levels: list[float]
    bal_below: list[float]

    @classmethod
    def of(cls, observations: Sequence[tuple[float, bool]], lo_lim: float, hi_lim: float,
           tolerance_g: float, max_trials: int) -> _LineState:
        lv = _levels(observations)
        labels = {x: _label(c) for x, c in lv.items()}
        top_levels = sorted(x for x, l in labels.items() if l in ("T", "?"))
        t_star = top_levels[0] if top_levels else None
        bal_below = sorted(x for x, l in labels.items() if l == "B" and (t_star is None or x < t_star))
        return cls(lv, labels, len(observations), lo_lim, hi_lim, max_trials, 1.5 * tolerance_g,
                   top_levels, bal_below)

    @property
    def t_star(self) -> float | None:
        return self.top_levels[0] if self.top_levels else None

    @property
    def b_star(self) -> float | None:
        return self.bal_below[-1] if self.bal_below else None

    @property
    def lo(self) -> float:
        return self.b_star if self.b_star is not None else self.lo_lim

    @property
    def hi(self) -> float:
        return self.t_star if self.t_star is not None else self.hi_lim

    def estimate(self) -> float | None:
        """The current boundary estimate (g): the bracket's midpoint, or a tied lowest level."""
        t_star, b_star = self.t_star, self.b_star
        if t_star is None:
            return None
        if self.labels[t_star] == "?" and (b_star is None or t_star - b_star <= self.stop_w):
            return t_star
        return 0.5 * (self.lo + self.hi)

    def out(self, pga: float | None, reason: str) -> Suggestion:
        """Suggest pga (clipped to the range), or stop when the trial budget is used."""
        bracket = (self.b_star, self.t_star)
        if pga is not None and self.n >= self.max_trials:
            return Suggestion(None, True, self.estimate(), bracket,
                              f"trial budget ({self.max_trials}) used; {reason} was next", self.n)
        if pga is not None:
            pga = float(min(self.hi_lim, max(self.lo_lim, pga)))
        return Suggestion(pga, pga is None, self.estimate(), bracket, reason, self.n)


def _widest_gap(pts: Sequence[float]) -> tuple[float, float, float] | None:
    """(width, a, b) of the widest interval between consecutive points, None for fewer than 2."""
    gaps = [(b - a, a, b) for a, b in zip(pts[:-1], pts[1:])]
    return max(gaps) if gaps else None


def _before_toppling(st: _LineState, prior_g: float | None, spread: float) -> Suggestion:
    """Nothing toppled yet: start at the prior (or mid-range), gallop or bisect upwards, and when
    the top balances probe the widest untested gap for an island."""
    lo_lim, hi_lim, lo = st.lo_lim, st.hi_lim, st.lo
    if st.n == 0:
        first = prior_g if prior_g is not None else 0.5 * (lo_lim + hi_lim)
        return st.out(first, "fit is most uncertain here" if prior_g is not None
                      else "bisect the allowed range")
    if hi_lim not in st.labels:
        if prior_g is not None:
            k = len(st.bal_below)
            return st.out(min(hi_lim, lo + spread * 2 ** (k - 1)), "gallop up from the prior")
        return st.out(0.5 * (lo + hi_lim) if hi_lim - lo > st.stop_w else hi_lim, "bisect upwards")
    # the top of the range balances: an island may cover it; probe the widest untested gap
    gap = _widest_gap([lo_lim] + sorted(st.labels) + ([] if hi_lim in st.labels else [hi_lim]))
    assert gap is not None  # the levels hold hi_lim, above lo_lim
    width, a, b = gap
    if width > 4 * st.stop_w:
        return st.out(0.5 * (a + b), "nothing toppled at the top: probe below for an island")
    return Suggestion(None, True, None, (st.b_star, None), f"nothing toppled up to {hi_lim:.4g} g", st.n)


def _below_first_topple(st: _LineState, t_star: float, prior_g: float | None, spread: float) -> Suggestion:
    """Toppled at t_star (g) but nothing balanced below it yet: gallop or bisect downwards."""
    lo_lim = st.lo_lim
    if t_star - lo_lim <= st.stop_w:
        if lo_lim not in st.labels:
            return st.out(lo_lim, "check the bottom of the range")
        return Suggestion(None, True, None, (None, t_star),
                          f"topples already at the bottom of the range ({lo_lim:.4g} g)", st.n)
    if prior_g is not None:
        k = len(st.top_levels)
        return st.out(max(lo_lim, t_star - spread * 2 ** (k - 1)), "gallop down from the prior")
    return st.out(0.5 * (lo_lim + t_star), "bisect downwards")


def _converged(st: _LineState, t_star: float, b_star: float, retest: bool,
               island_gap_g: float | None) -> Suggestion:
    """The bracket (b_star, t_star) is within tolerance: re-test its ends, look for a hidden
    toppling region below it, then stop."""
    # re-test both ends before trusting the bracket, until each end's outcome leads by two votes
    # (noise-free: one repeat; a noisy 2-1 end gets tested again)
    if retest:
        for x in (t_star, b_star):
            if abs(st.counts[x][0] - st.counts[x][1]) < 2:
                return st.out(x, f"re-test the bracket end {x:.4g} g before trusting it")
    # budget permitting, look for a toppling region hidden below the bracket (an island)
    if island_gap_g is not None and st.n < st.max_trials:
        gap = _widest_gap([st.lo_lim] + st.bal_below)
        if gap is not None:
            width, a, b = gap
            if width > max(island_gap_g, st.stop_w):
                return st.out(0.5 * (a + b), "probe below the bracket for a hidden toppling region")
    return Suggestion(None, True, st.estimate(), (b_star, t_star), "bracket within tolerance", st.n)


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
    st = _LineState.of(observations, lo_lim, hi_lim, tolerance_g, max_trials)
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
        return _before_toppling(st, prior_g, spread)
    if b_star is None:                       # 3. toppled somewhere but nothing balanced below it
        return _below_first_topple(st, t_star, prior_g, spread)
    if st.hi - st.lo > st.stop_w:            # 4. a bracket: bisect it, or probe it where the fit says
        mid = 0.5 * (st.lo + st.hi)
        x = guided_probe(st.lo, st.hi, st.stop_w, prior_g, prior_spread_g) if guided else mid
        return st.out(x, "bisect the bracket" if x == mid else "probe the bracket where the fit expects it")
    return _converged(st, t_star, b_star, retest, island_gap_g)  # 5./6. converged


@dataclass
class LineResult:
    line: SearchLine
    observations: list[tuple[float, bool]] = field(default_factory=list)
    suggestion: Suggestion | None = None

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
