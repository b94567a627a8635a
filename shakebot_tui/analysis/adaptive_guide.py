"""Where in a line's bracket to test next, using the current fit's uncertainty (pure).

Plain bisection needs ceil(log2(width / stop)) more trials to shrink a bracket to `stop` g. The
fit of the finished lines says where this line's boundary probably is (centre_g, with a normal
spread_g: how far off the fit has been on those lines). Any probe x that leaves both halves
within stop * 2^(n-1) costs, in the worst case, exactly what bisection costs, so the probe is
chosen among those: the one that minimises the expected number of bisection trials left,

    E(x) = F(x) n(x - lo) + (1 - F(x)) n(hi - x),   F(x) = P(boundary < x) = Phi((x - centre) / spread)

(ties: the one nearest the middle). A line therefore never needs more trials than bisection to
reach its tolerance, and fewer when the fit is right.

Before a bracket exists the search gallops away from the fit's guess in steps d, 2d, 4d, ...;
gallop_step picks d for the same belief: the expected trials to bracket the boundary and then
bisect the bracket, E[k + n(d 2^(k-1))] over the guess's error |N(0, spread)|.
"""

from __future__ import annotations

import math
from statistics import NormalDist

import numpy as np

CANDIDATES = 65
GALLOP_STEPS = (0.5, 0.7, 0.98, 1.4, 2.0, 2.8, 4.0, 5.6, 8.0)   # candidate d / stop
_QUANTILES = [NormalDist().inv_cdf(0.5 + 0.5 * (i + 0.5) / 64) for i in range(64)]   # |N(0, 1)|


def bisection_trials(width_g: float, stop_g: float) -> int:
    """Trials plain bisection needs to shrink a bracket of width_g to at most stop_g (g)."""
    if width_g <= stop_g:
        return 0
    return max(1, math.ceil(math.log2(width_g / stop_g) - 1e-12))


def _p_below(x: np.ndarray, centre_g: float, spread_g: float) -> np.ndarray:
    """P(boundary < x) under a normal belief (centre_g, spread_g), g."""
    z = (x - centre_g) / (spread_g * math.sqrt(2.0))
    return np.array([0.5 * (1.0 + math.erf(v)) for v in z])


def guided_probe(lo_g: float, hi_g: float, stop_g: float, centre_g: float | None,
                 spread_g: float | None) -> float:
    """The next PGA (g) inside the bracket (lo_g, hi_g) (see the module); the midpoint without a
    belief or when the bracket leaves no choice."""
    mid = 0.5 * (lo_g + hi_g)
    n = bisection_trials(hi_g - lo_g, stop_g)
    if centre_g is None or not spread_g or spread_g <= 0 or n == 0:
        return mid
    reach = stop_g * 2.0 ** (n - 1)            # each half must fit within this
    a, b = max(lo_g, hi_g - reach), min(hi_g, lo_g + reach)
    if b - a <= 1e-9 * max(1.0, hi_g):
        return mid
    xs = np.linspace(a, b, CANDIDATES)
    f = _p_below(xs, centre_g, spread_g)
    left = np.array([bisection_trials(x - lo_g, stop_g) for x in xs])
    right = np.array([bisection_trials(hi_g - x, stop_g) for x in xs])
    cost = f * left + (1.0 - f) * right
    best = cost.min()
    near = np.flatnonzero(cost <= best + 1e-9)
    return float(xs[near[np.argmin(np.abs(xs[near] - mid))]])


def gallop_step(stop_g: float, spread_g: float) -> float:
    """The first gallop step d (g) from a guess with normal error spread_g (see the module)."""
    def expected(d: float) -> float:
        total = 0.0
        for q in _QUANTILES:
            k = max(1, math.ceil(math.log2(q * spread_g / d + 1.0) - 1e-12))
            total += k + bisection_trials(d * 2.0 ** (k - 1), stop_g)
        return total / len(_QUANTILES)

    return min((stop_g * f for f in GALLOP_STEPS), key=expected)
