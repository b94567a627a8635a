"""Rocking theory for one trial, from the motion that was played (pure).

The Housner block (drivers.physics.rocking, the physics the simulated specimen runs) is integrated
under the bed acceleration a trial measured, not under the ideal pulse that was asked for, so a
table that overshot, rang or lagged is judged by what it did. For each trial: the predicted
outcome, and the smallest factor on the measured acceleration that topples the block (a scan of
factors 0.25-3, the stretch below the first toppling factor rescanned finer for narrow windows,
then bisection to `tol`; None when nothing up to x3 topples). `max_evals` bounds the work: a scan
that would integrate the block more often raises TheoryBudgetError (the engine runs this after
every trial, on its worker).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drivers.physics.rocking import rocking_response

SCALES = tuple(np.round(np.arange(0.25, 3.01, 0.125), 6).tolist())
MAX_EVALS = 120   # integrations of the block per trial (a typical scan needs 30-50)


class TheoryBudgetError(ValueError):
    """The scan needed more than max_evals integrations of the block."""


@dataclass(frozen=True)
class TrialTheory:
    """Theory under one trial's measured motion: toppled, and the minimum toppling scale (x the
    measured acceleration; < 1: it toppled with room to spare, > 1: it needed more)."""

    toppled: bool
    min_scale: float | None


def topples(t: np.ndarray, a: np.ndarray, b: float, h: float, e: float | None, scale: float = 1.0) -> bool:
    """True when the block (b, h m, e) topples under scale x the acceleration a (m/s^2) at t (s)."""
    return rocking_response(t, scale * a, b, h, e, record=False).toppled


def _first_toppling(f, scales: tuple[float, ...], fine_div: int = 8) -> tuple[float, float] | None:
    """(last standing, first toppling) scale: the coarse scan, then the two steps below its first
    toppling scale rescanned every step / fine_div, again below every earlier toppling scale that
    finds (narrow toppling windows sit just below the boundary); None when nothing topples."""
    first = next((i for i, s in enumerate(scales) if f(s)), None)
    if first is None:
        return None
    hi = scales[first]
    lo = scales[first - 1] if first > 0 else 0.0
    step = (scales[1] - scales[0]) / fine_div if len(scales) > 1 else hi / fine_div
    while True:
        fine = np.arange(max(hi - 2 * fine_div * step, step), hi - 1e-12, step).tolist()
        earlier = next((x for x in fine if f(x)), None)
        if earlier is None:
            return max(lo, hi - step), hi
        hi, lo = earlier, 0.0


def trial_theory(t, a, b: float, h: float, e: float | None = None, *, tol: float = 0.005,
                 scales: tuple[float, ...] = SCALES, max_evals: int = MAX_EVALS) -> TrialTheory:
    """Predicted outcome and minimum toppling scale under the measured acceleration (see module)."""
    tt = np.asarray(t, dtype=float)
    aa = np.asarray(a, dtype=float)
    evals = [0]

    def f(s: float) -> bool:
        evals[0] += 1
        if evals[0] > max_evals:
            raise TheoryBudgetError(f"the scan needed more than {max_evals} integrations of the block")
        return topples(tt, aa, b, h, e, s)

    bracket = _first_toppling(f, scales)
    if bracket is None:
        return TrialTheory(f(1.0), None)
    lo, hi = bracket
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        if f(mid):
            hi = mid
        else:
            lo = mid
    return TrialTheory(f(1.0), 0.5 * (lo + hi))
