"""The classroom's arithmetic (pure, no textual): the class's vote tally, what rocking theory says of
the pulse that is played, and the end-of-lesson summary the classroom screen and projector show."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

from drivers.physics.rocking import block_geometry, cosine_pulse_overturn_boundary, topples_cosine

MAX_VOTES = 1000   # a lecture hall, not a typo's worth


@dataclass(frozen=True)
class Votes:
    """How many in the class predict each outcome."""

    toppled: int
    balanced: int

    @property
    def total(self) -> int:
        return self.toppled + self.balanced

    @property
    def majority(self) -> str | None:
        """"toppled" / "balanced", or None on a tie."""
        if self.toppled == self.balanced:
            return None
        return "toppled" if self.toppled > self.balanced else "balanced"

    def text(self) -> str:
        return f"{self.toppled} toppled / {self.balanced} balanced"

    def right(self, observed: str) -> int:
        """How many votes named what the block did."""
        return self.toppled if observed == "toppled" else self.balanced if observed == "balanced" else 0


def _count(field: str, text: str) -> int:
    s = text.strip()
    if not s:
        return 0
    if not s.isdigit() or int(s) > MAX_VOTES:
        raise ValueError(f"{field} votes: {s!r} is not a whole number from 0 to {MAX_VOTES}")
    return int(s)


def parse_votes(toppled: str, balanced: str) -> Votes:
    """The tally from the two typed fields (empty = 0); ValueError names the wrong field."""
    v = Votes(_count("toppled", toppled), _count("balanced", balanced))
    if v.total == 0:
        raise ValueError("no votes yet: type how many predict toppled and how many balanced")
    return v


@dataclass(frozen=True)
class PulseTheory:
    """Housner's rocking block under one cosine pulse (pga_g g, pgv_pga_s s).

    uplift_g: the PGA below which a corner cannot lift (g b / h); boundary_g: the lowest toppling
    PGA on this PGV/PGA line (None = nothing topples up to the scan's top); topples: what the
    integrated block does under exactly this pulse."""

    pga_g: float
    pgv_pga_s: float
    uplift_g: float
    boundary_g: float | None
    topples: bool

    @property
    def outcome(self) -> str:
        return "toppled" if self.topples else "balanced"

    def sentence(self) -> str:
        a, k = self.pga_g, self.pgv_pga_s
        if a < self.uplift_g:
            return (f"Theory: {a:.2f} g is below the {self.uplift_g:.2f} g it takes to lift a corner "
                    "(g·b/h): the block cannot even rock, so it stays up.")
        if self.topples:
            return (f"Theory: at PGV/PGA {k:.3f} s this block topples from about "
                    f"{self.boundary_g or a:.2f} g; this pulse had {a:.2f} g, so theory says: toppled.")
        need = (f"needs about {self.boundary_g:.2f} g to topple it" if self.boundary_g is not None
                else "cannot topple it at any PGA the table plays")
        return (f"Theory: {a:.2f} g rocks the block (above {self.uplift_g:.2f} g), but a pulse of "
                f"PGV/PGA {k:.3f} s {need}, so theory says: balanced.")


def pulse_theory(motion: Any, half_width_m: float | None, half_height_m: float | None,
                 restitution: float | None = None, *, pga_g: float | None = None) -> PulseTheory | None:
    """Theory for a cosine-pulse motion (None for records and when the block's b, h are unknown).
    pga_g overrides the motion's (e.g. the PGA the bed achieved)."""
    if getattr(motion, "kind", None) != "pulse" or not half_width_m or not half_height_m:
        return None
    a = float(pga_g if pga_g is not None and math.isfinite(pga_g) else motion.pga_g)
    k = float(motion.pgv_pga_s)
    geo = block_geometry(half_width_m, half_height_m, restitution)
    e = geo.restitution
    top = max(2.0, 2.0 * a)
    boundary = cosine_pulse_overturn_boundary(half_width_m, half_height_m, [k], e, pga_max_g=top)[0].pga_g
    return PulseTheory(a, k, geo.uplift_g, boundary, topples_cosine(a, k, half_width_m, half_height_m, e))


def theory_text(specimen: Any) -> str:
    """The rocking block's quasi-static threshold (Housner): a corner lifts above PGA = g b / h."""
    b, h = specimen.half_width_m, specimen.half_height_m
    if not b or not h:
        return ""
    alpha = math.degrees(math.atan2(b, h))
    return (f"This block (b = {b * 100:.1f} cm, h = {h * 100:.1f} cm, slenderness α = {alpha:.1f}°) "
            f"starts to rock above PGA = g·b/h = {b / h:.2f} g.")


@dataclass(frozen=True)
class StepResult:
    """One shaken step: the class's votes (None = no prediction asked), what the block did."""

    title: str
    votes: Votes | None
    observed: str
    theory: PulseTheory | None = None


def _bound_sentence(r: StepResult) -> str:
    th = r.theory
    if th is None or r.observed not in ("toppled", "balanced"):
        return ""
    where = f"at PGV/PGA {th.pgv_pga_s:.3f} s"
    if r.observed == "toppled":
        found = f"toppled at {th.pga_g:.2f} g, so the boundary {where} is at or below {th.pga_g:.2f} g"
    else:
        found = f"stayed up at {th.pga_g:.2f} g, so the boundary {where} is above {th.pga_g:.2f} g"
    theory = (f"theory puts it at {th.boundary_g:.2f} g" if th.boundary_g is not None
              else "theory finds no toppling there")
    agree = "agrees" if th.outcome == r.observed else "disagrees"
    return f"- {r.title}: the block {found}; {theory} ({agree})."


def lesson_summary(results: Sequence[StepResult]) -> str:
    """Markdown for the end of the lesson: predictions right, theory right, the boundary found."""
    voted = [r for r in results if r.votes is not None and r.observed in ("toppled", "balanced")]
    lines = ["# Well done", ""]
    if voted:
        right = sum(r.votes.majority == r.observed for r in voted if r.votes is not None)
        votes_right = sum(r.votes.right(r.observed) for r in voted if r.votes is not None)
        votes = sum(r.votes.total for r in voted if r.votes is not None)
        lines.append(f"Predictions right: **{right} of {len(voted)}** (the class's majority); "
                     f"{votes_right} of {votes} votes named what the block did.")
    judged = [r for r in results if r.theory is not None and r.observed in ("toppled", "balanced")]
    if judged:
        ok = sum(r.theory.outcome == r.observed for r in judged if r.theory is not None)
        lines.append(f"Theory right: **{ok} of {len(judged)}**.")
    lines += ["", "| step | votes | class said | block | theory |", "|---|---|---|---|---|"]
    for r in results:
        said = (r.votes.majority or "tie") if r.votes else "-"
        lines.append(f"| {r.title} | {r.votes.text() if r.votes else '-'} | {said} | {r.observed} | "
                     f"{r.theory.outcome if r.theory else '-'} |")
    bounds = [s for s in (_bound_sentence(r) for r in results) if s]
    if bounds:
        lines += ["", "**The boundary the class found, against theory:**", "", *bounds]
    return "\n".join(lines)


__all__ = ["MAX_VOTES", "PulseTheory", "StepResult", "Votes", "lesson_summary", "parse_votes",
           "pulse_theory", "theory_text"]
