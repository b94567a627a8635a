"""The trial sequence of a profile: its fixed motions in order, then its adaptive search lines.

A pure state machine (no I/O, no engine): `next_motion()` says what to play, `observe()` takes the
response. The headless runner and the console both drive the same object. With a `check` (the
engine's verdict, experiments.verdict) it never proposes a motion the engine would refuse: a
refused fixed motion is dropped and noted, a refused adaptive one cuts its line's range (the
search goes on below or above it) - one refusal never ends the run.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import TYPE_CHECKING

from drivers.rigconfig import Mechanics
from shakebot_tui.analysis.adaptive import AdaptiveSearch, SearchLine
from shakebot_tui.experiments.profile import Profile
from shakebot_tui.motion.dynamics import PlantModel
from shakebot_tui.motion.plan import plan_motion
from shakebot_tui.motion.request import MotionRequest

if TYPE_CHECKING:
    from shakebot_tui.experiments.verdict import Check

MAX_UNANSWERED = 3  # adaptive trials in a row without a toppled/balanced answer before giving up
PGA_CAP_MARGIN = 0.999  # adaptive lines stop this far below the planner's largest PGA
# With the block's b and h known, nothing below its uplift PGA g tan(alpha) = b/h g can topple it;
# adaptive lines start at this fraction of it (requested PGA: room for a table that overshoots by
# up to a third, as an uncompensated, nominally calibrated one does by ~25 %)
UPLIFT_START = 0.75


def uplift_start_g(profile: Profile) -> float | None:
    """Where adaptive lines may start for the profile's block (g), or None without b and h."""
    b, h = profile.specimen.half_width_m, profile.specimen.half_height_m
    return UPLIFT_START * b / h if b and h else None


def largest_pulse_pga_g(mechanics: Mechanics, pgv_pga_s: float, *, gamma: float,
                        mass_kg: float = 0.0, dynamics: PlantModel | None = None) -> float:
    """The largest cosine-pulse PGA (g) at this PGV/PGA that the engine plays (motion.plan: gamma x
    the pulse within every limit, start re-centred); 0 when no pulse fits (a too heavy specimen)."""
    plan = plan_motion(MotionRequest("pulse", pga_g=1.0, pgv_pga_s=pgv_pga_s), mechanics,
                       gamma=gamma, mass_kg=mass_kg, dynamics=dynamics)
    return plan.max_pga_g or 0.0


@dataclass(frozen=True)
class LineSummary:
    pgv_pga_s: float
    boundary_g: float | None
    bracket: tuple[float | None, float | None]
    trials: int
    reason: str


class ProfilePlan:
    """What to play next for `profile` on a rig with `mechanics` (its classroom caps are applied here)
    for a calibration with velocity factor `gamma` (the engine's: commanded = gamma x desired).

    Adaptive lines are capped just below the largest PGA the planner allows on each PGV/PGA line,
    so the search never proposes a motion the engine would refuse, and start at UPLIFT_START x
    the block's uplift PGA when the profile gives its b and h (no trials where toppling is
    impossible).
    """

    def __init__(self, profile: Profile, mechanics: Mechanics, *, gamma: float = 1.0,
                 dynamics: PlantModel | None = None, check: "Check | None" = None) -> None:
        self.profile = profile
        self.check = check
        self.refusals: list[tuple[MotionRequest, str]] = []   # motions the engine refuses, with why
        self._checked: tuple[MotionRequest, object] | None = None
        self.mechanics = profile.classroom.apply(mechanics) if profile.classroom else mechanics
        self._fixed: deque[MotionRequest] = deque(profile.planned_trials())
        self._search: AdaptiveSearch | None = None
        self._unanswered = 0
        if profile.adaptive:
            lines = []
            for a in profile.adaptive:
                best = largest_pulse_pga_g(self.mechanics, a.pgv_pga_s, gamma=gamma,
                                           mass_kg=profile.specimen.mass_kg, dynamics=dynamics)
                hi = min(a.pga_max_g, best * PGA_CAP_MARGIN) if best > 0 else a.pga_max_g
                lo = min(a.pga_min_g, hi * 0.5)
                start = uplift_start_g(profile)
                if start is not None and lo < start < hi:  # no trial where toppling is impossible
                    lo = start
                lines.append(SearchLine(a.pgv_pga_s, lo, hi, a.tolerance_g, a.max_trials))
            self._search = AdaptiveSearch(lines)
        self.played = 0

    @property
    def planned(self) -> int:
        """Trials known in advance (adaptive ones add up to their max_trials)."""
        return len(self._fixed) + self.played + sum(a.max_trials for a in self.profile.adaptive)

    @property
    def fixed_pending(self) -> int:
        """Fixed (listed) motions not played yet."""
        return len(self._fixed)

    def next_motion(self) -> MotionRequest | None:
        """The next motion the engine will play (refused ones are dropped on the way, see refuse)."""
        while (m := self._candidate()) is not None:
            v = self.verdict(m)
            if v is None or v.refusal is None:
                return m
            self.refuse(m, v.refusal, above=v.above)
        return None

    def verdict(self, motion: MotionRequest):  # -> experiments.verdict.Verdict | None
        """The check's verdict on `motion` (None without a check), kept for the last motion."""
        if self.check is None:
            return None
        if self._checked is None or self._checked[0] != motion:
            self._checked = (motion, self.check(motion))
        return self._checked[1]

    def refuse(self, motion: MotionRequest, reason: str, *, above: bool = True) -> None:
        """The engine refuses `motion` (the check said so, or the engine did anyway): noted, and the
        plan moves on: a fixed motion is dropped, an adaptive line's range is cut at it."""
        self.refusals.append((motion, reason))
        if self._fixed and self._fixed[0] == motion:
            self._fixed.popleft()
        elif self._search is not None and motion.pga_g is not None and motion.pgv_pga_s is not None:
            self._search.refuse(motion.pgv_pga_s, motion.pga_g, reason, above=above)

    def _candidate(self) -> MotionRequest | None:
        if self._fixed:
            return self._fixed[0]
        if self._search is None or self._unanswered >= MAX_UNANSWERED:
            return None
        nxt = self._search.next_motion()
        if nxt is None:
            return None
        k, pga = nxt
        return MotionRequest(kind="pulse", pga_g=round(pga, 6), pgv_pga_s=k)

    def observe(self, motion: MotionRequest, response: str, *, completed: bool = True) -> None:
        """Record the outcome of `motion` (the one next_motion() returned)."""
        self.played += 1
        if self._fixed and self._fixed[0] == motion:
            self._fixed.popleft()
            return
        if self._search is None:
            raise ValueError(f"{motion.describe()} is not the plan's next motion")
        if not completed or response not in ("toppled", "balanced"):
            self._unanswered += 1
            return
        self._unanswered = 0
        if motion.pgv_pga_s is None or motion.pga_g is None:  # the search's motions have both
            raise ValueError(f"{motion.describe()} is not the plan's next motion")
        self._search.observe(motion.pgv_pga_s, motion.pga_g, response == "toppled")

    def skip(self) -> None:
        """Drop the next fixed motion (a resumed session has no row of it: the rig refused it)."""
        if self._fixed:
            self._fixed.popleft()

    def lines(self) -> list[LineSummary]:
        if self._search is None:
            return []
        out = []
        for lr in self._search.results():
            s = lr.suggestion
            out.append(LineSummary(lr.line.pgv_pga_s, s.estimate_g if s else None,
                                   s.bracket if s else (None, None), len(lr.observations),
                                   s.reason if s else ""))
        return out

