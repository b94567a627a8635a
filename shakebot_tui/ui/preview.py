"""What the trial form and record playback show while the operator types: the planner's verdict
(motion.plan, the engine's own) computed early.

No textual here: the form calls these on every keystroke and renders the result.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from drivers.validate import in_range
from shakebot_tui.motion.plan import Plan, plan_motion
from shakebot_tui.motion.request import MotionRequest


@dataclass(frozen=True)
class Preview:
    """A planned motion and its envelope verdict (SI; pga in g as typed).

    ok: the rig can play gamma x the motion (a predicted miss still needs the operator's
    acceptance: `miss`). errors: input problems (nothing planned).
    violations: envelope messages. max_pga_g: the largest desired PGA whose commanded motion fits;
    max_scale: the factor on this motion's amplitude that gets there. span_m: the bed's excursion
    (commanded). plan: the planner's Plan (None with errors).
    """

    ok: bool
    errors: tuple[str, ...] = ()
    violations: tuple[str, ...] = ()
    amplitude_m: float | None = None
    frequency_hz: float | None = None
    pgv_mps: float | None = None
    pga_mps2: float | None = None
    peak_disp_m: float | None = None
    duration_s: float | None = None
    start_m: float | None = None
    span_m: tuple[float, float] | None = None   # bed coordinate excursion [lo, hi]
    max_pga_g: float | None = None
    max_scale: float | None = None
    trajectory: object = field(default=None, repr=False, compare=False)
    plan: Plan | None = field(default=None, repr=False, compare=False)
    remedies: tuple[str, ...] = ()      # what would do better than a predicted miss (motion.remedies)

    @property
    def miss(self) -> str | None:
        """The predicted miss the operator is asked to accept (None: within, or not predicted)."""
        return self.plan.miss if self.plan is not None and self.plan.needs_acceptance else None

    @property
    def predicted(self) -> str | None:
        """'predicted PGA +0.4 %, PGV ...' through the identified plant (None: no plant)."""
        a = self.plan.achievability if self.plan is not None else None
        return None if a is None else "predicted " + a.figures()

    def summary_lines(self) -> list[str]:
        if self.errors:
            return list(self.errors)
        out = []
        if self.amplitude_m is not None and self.frequency_hz is not None:
            out.append(f"A {self.amplitude_m * 1000:.2f} mm  f {self.frequency_hz:.3f} Hz  "
                       f"T {self.duration_s:.3f} s")
        if self.pgv_mps is not None:
            out.append(f"PGV {self.pgv_mps:.3f} m/s  peak disp {(self.peak_disp_m or 0) * 1000:.1f} mm")
        return out


def parse_number(text: str, name: str, unit: str, *, lo: float = 0.0, lo_open: bool = True,
                 hi: float = math.inf) -> tuple[float | None, str | None]:
    """(value, None) or (None, message) - the message names the field and what is allowed."""
    s = text.strip().replace(",", ".")
    if not s:
        return None, f"{name}: enter a number in {unit}"
    try:
        v = float(s)
    except ValueError:
        return None, f"{name}: {text.strip()!r} is not a number ({unit})"
    if not in_range(v, lo, hi, lo_open=lo_open):
        rng = f"> {lo:g}" if lo_open else f">= {lo:g}"
        if math.isfinite(hi):
            rng += f" and <= {hi:g}"
        return None, f"{name} must be {rng} {unit}"
    return v, None


def motion_preview(request: MotionRequest, rig: Any, *, gamma: float, mass_kg: float = 0.0,
                   dynamics: Any = None, step_m: float | None = None, predict: bool = True) -> Preview:
    """The planner's verdict on `request` (motion.plan.plan_motion, as the engine will plan it):
    rig is the RigConfig or its Mechanics, gamma the calibration's velocity factor, dynamics its
    identified plant (None: uncompensated), step_m its step size (with a RigConfig and predict the
    schedule is made as the engine makes it and its fidelity predicted; predict=False: the
    envelope's verdict only, in a few ms)."""
    from drivers.rigconfig import RigConfig
    from shakebot_tui.motion.plan import merge_window_s

    sched_kw: dict[str, Any] = {}
    if predict and dynamics is not None and isinstance(rig, RigConfig):
        sched_kw = {"step_m": step_m or rig.mechanics.step_m, "merge_s": merge_window_s(rig)}
    try:
        plan = plan_motion(request, rig, gamma=gamma, mass_kg=mass_kg, dynamics=dynamics, **sched_kw)
    except ValueError as exc:  # PlanError: nothing could be planned
        return Preview(ok=False, errors=(str(exc),))
    d = plan.desired
    pulse = d.meta if d.kind == "pulse" else {}  # a pulse's closed-form numbers, as typed
    strict = (plan.refusal,) if plan.envelope.ok and not plan.ok and plan.refusal else ()
    return Preview(ok=plan.ok, violations=tuple(v.message for v in plan.violations) + strict,
                   amplitude_m=pulse.get("amplitude_m"), frequency_hz=pulse.get("frequency_hz"),
                   pgv_mps=pulse.get("pgv_mps", d.peak_velocity_mps),
                   pga_mps2=pulse.get("pga_mps2", d.peak_acceleration_mps2),
                   peak_disp_m=float(d.peak_displacement_m), duration_s=d.duration_s,
                   start_m=plan.start_m, span_m=plan.span_m, max_pga_g=plan.max_pga_g,
                   max_scale=plan.max_scale, trajectory=d, plan=plan, remedies=_remedies(plan, rig, step_m))


def _remedies(plan: Plan, rig: Any, step_m: float | None) -> tuple[str, ...]:
    from drivers.rigconfig import RigConfig
    from shakebot_tui.motion.remedies import remedies

    if not (plan.needs_acceptance and isinstance(rig, RigConfig)):
        return ()
    return tuple(remedies(plan, rig, step_m=step_m or rig.mechanics.step_m, short=True))


def pulse_preview(pga_text: str, kappa_text: str, rig: Any, *, gamma: float, mass_kg: float = 0.0,
                  dynamics: Any = None, step_m: float | None = None, predict: bool = True) -> Preview:
    """Validate the typed PGA (g) and PGV/PGA (s), then the planner's verdict on the cosine pulse
    for a calibration with velocity factor gamma (commanded = gamma x desired)."""
    errors = []
    pga, e1 = parse_number(pga_text, "PGA", "g", hi=5.0)
    kappa, e2 = parse_number(kappa_text, "PGV/PGA", "s", hi=5.0)
    errors += [e for e in (e1, e2) if e]
    if errors:
        return Preview(ok=False, errors=tuple(errors))
    try:
        req = MotionRequest("pulse", pga_g=pga, pgv_pga_s=kappa)
    except ValueError as exc:
        return Preview(ok=False, errors=(str(exc),))
    return motion_preview(req, rig, gamma=gamma, mass_kg=mass_kg, dynamics=dynamics, step_m=step_m, predict=predict)
