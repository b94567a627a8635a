"""How to make a motion the rig is predicted to miss better, with numbers (pure, SI units).

- a finer microstep setting: the driver's pulses per revolution (the CL86T's DIP switches give
  MICROSTEP_SETTINGS; more pulses, smaller steps, less ringing and resolution per step) re-planned
  through the same identified plant, the smallest setting that brings the prediction within the
  tolerance whose step rate the driver and the step output can still give;
- a larger PGA on the same PGV/PGA (a step's ringing is a smaller share of a larger motion);
- drive iteration (the measured error corrected pass by pass; a glued or dummy specimen).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from drivers.pulses import min_step_interval_s
from drivers.rigconfig import RigConfig
from shakebot_tui.motion.plan import Plan, PlanError, merge_window_s, plan_motion

# the CL86T's pulses-per-revolution settings (SW5-SW8), ascending
MICROSTEP_SETTINGS = (400, 800, 1000, 1600, 2000, 3200, 4000, 5000, 6400, 8000, 10000, 12800, 20000, 25600,
                      40000, 51200)
DRIVER_MAX_RATE_HZ = 200_000.0   # the CL86T's input pulse rate limit
SHAPING_RATE_HZ = 20_000.0       # shaped steps may add up to 2 steps a tick (motion.shaping) at 10 kHz


@dataclass(frozen=True)
class Microstep:
    """A pulses-per-revolution setting and what the planner predicts with it."""

    pulses_per_rev: int
    step_m: float
    figures: str            # the predicted errors ('PGA +0.4 %, ...')
    peak_rate_hz: float     # the step rate the motion needs at that setting

    def text(self, current: int) -> str:
        return (f"set the driver to {self.pulses_per_rev} pulses/rev (now {current}; rig file "
                f"mechanics.pulses_per_rev, then run `shakebot calibrate steps`): predicted {self.figures}, "
                f"{self.step_m * 1e6:.1f} um steps, up to {self.peak_rate_hz:,.0f} steps/s")

    def short(self) -> str:
        return f"{self.pulses_per_rev} pulses/rev on the driver (then calibrate steps): predicted {self.figures}"


def max_step_rate_hz(cfg: RigConfig) -> float:
    """The fastest step rate the driver and the step output can both give, steps/s."""
    out = 1.0 / max(cfg.mechanics.min_step_interval_s, min_step_interval_s(cfg.stepper.pulse_width_s))
    return min(DRIVER_MAX_RATE_HZ, out)


def finer_microstep(plan: Plan, cfg: RigConfig, *, step_m: float) -> Microstep | None:
    """The smallest finer setting that brings `plan` (a compensated plan with its prediction) within
    the tolerance, or None (none does, or none the step rate allows). step_m: the calibrated step
    at the rig's present setting (it scales as 1 / pulses per revolution)."""
    if plan.dynamics is None or plan.achievability is None:
        return None
    now = cfg.mechanics.pulses_per_rev
    v_peak = plan.gamma * plan.stepped.peak_velocity_mps
    limit = max_step_rate_hz(cfg)
    for ppr in (p for p in MICROSTEP_SETTINGS if p > now):
        step = step_m * now / ppr
        rate = v_peak / step + (SHAPING_RATE_HZ if plan.shaped else 0.0)
        if rate > limit:
            break
        c = dataclasses.replace(cfg, mechanics=dataclasses.replace(cfg.mechanics, pulses_per_rev=ppr))
        try:
            p = plan_motion(plan.request, c, gamma=plan.gamma, mass_kg=plan.mass_kg, step_m=step,
                            merge_s=merge_window_s(c), dynamics=plan.dynamics, shaping=plan.shaped)
        except PlanError:
            continue
        if p.ok and p.achievability is not None and p.achievability.within:
            return Microstep(ppr, step, p.achievability.figures(), rate)
    return None


def larger_pga(plan: Plan, cfg: RigConfig, *, step_m: float, factors: tuple[float, ...] = (1.25, 1.5, 2.0, 3.0)
               ) -> tuple[float, str] | None:
    """(the smallest larger PGA, g, on the same PGV/PGA predicted within, its figures) or None;
    pulses only, inside what the envelope allows."""
    req = plan.request
    if getattr(req, "kind", None) != "pulse" or plan.dynamics is None:
        return None
    for k in factors:
        pga = float(req.pga_g) * k
        if plan.max_pga_g is not None and pga > plan.max_pga_g:
            break
        try:
            p = plan_motion(dataclasses.replace(req, pga_g=pga), cfg, gamma=plan.gamma, mass_kg=plan.mass_kg,
                            step_m=step_m, merge_s=merge_window_s(cfg), dynamics=plan.dynamics, shaping=plan.shaped)
        except PlanError:
            continue
        if p.ok and p.achievability is not None and p.achievability.within:
            return pga, p.achievability.figures()
    return None


def remedies(plan: Plan, cfg: RigConfig, *, step_m: float, short: bool = False) -> list[str]:
    """What would make a predicted miss better, best first, each with its numbers (short: one
    line each, for a dialog at 80x24)."""
    out: list[str] = []
    fine = finer_microstep(plan, cfg, step_m=step_m)
    if fine is not None:
        out.append(fine.short() if short else fine.text(cfg.mechanics.pulses_per_rev))
    bigger = larger_pga(plan, cfg, step_m=step_m)
    if bigger is not None:
        out.append(f"{bigger[0]:.3g} g: predicted {bigger[1]}" if short else
                   f"a larger PGA: {bigger[0]:.3g} g at this PGV/PGA is predicted {bigger[1]}")
    out.append("drive iteration (a glued or dummy specimen)" if short else
               "drive iteration: passes with a glued or dummy specimen correct what the model misses "
               "(run-motion --iterate 2, a profile's iterate = 2, ctrl+t on the record screen)")
    return out


def remedy_text(plan: Plan, cfg: Any, *, step_m: float) -> str:
    """The remedies as one line for a message ('' when there is no miss)."""
    if plan.miss is None or not isinstance(cfg, RigConfig):
        return ""
    return "; to do better: " + "; or ".join(remedies(plan, cfg, step_m=step_m))
