"""One PGV/PGA line of the adaptive boundary search (analysis.adaptive): the line's range, its
pooled outcomes and bracket (LineState), and what to try next in each situation (before anything
topples, below the first topple, a converged bracket). Pure functions of the observations."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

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
class LineState:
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
           tolerance_g: float, max_trials: int) -> LineState:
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


def widest_gap(pts: Sequence[float]) -> tuple[float, float, float] | None:
    """(width, a, b) of the widest interval between consecutive points, None for fewer than 2."""
    gaps = [(b - a, a, b) for a, b in zip(pts[:-1], pts[1:])]
    return max(gaps) if gaps else None


def before_toppling(st: LineState, prior_g: float | None, spread: float) -> Suggestion:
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
    gap = widest_gap([lo_lim] + sorted(st.labels) + ([] if hi_lim in st.labels else [hi_lim]))
    assert gap is not None  # the levels hold hi_lim, above lo_lim
    width, a, b = gap
    if width > 4 * st.stop_w:
        return st.out(0.5 * (a + b), "nothing toppled at the top: probe below for an island")
    return Suggestion(None, True, None, (st.b_star, None), f"nothing toppled up to {hi_lim:.4g} g", st.n)


def below_first_topple(st: LineState, t_star: float, prior_g: float | None, spread: float) -> Suggestion:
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


def converged(st: LineState, t_star: float, b_star: float, retest: bool,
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
        gap = widest_gap([st.lo_lim] + st.bal_below)
        if gap is not None:
            width, a, b = gap
            if width > max(island_gap_g, st.stop_w):
                return st.out(0.5 * (a + b), "probe below the bracket for a hidden toppling region")
    return Suggestion(None, True, st.estimate(), (b_star, t_star), "bracket within tolerance", st.n)
