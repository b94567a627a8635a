"""The engine's verdict on a motion, asked before it is proposed: a profile's grid, lesson or
adaptive search never offers (nor asks the operator to place a rock for) a motion the engine
would refuse, and knows which way a refusal binds (a too-large motion: every larger PGA on the
line is refused too; too small, or predicted to miss: a larger one may pass).

Pure: engine.trial.plan_trial, the same planner and arguments the engine's preflight uses, minus
the rig's state (homed, inputs, sensors), which only the engine can know when it comes to it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Callable

from drivers.rigconfig import RigConfig
from shakebot_tui.engine.api import EnvelopeCaps, MotionRequest, SpecimenInfo
from shakebot_tui.engine.trial import PreflightError, plan_trial
from shakebot_tui.motion.dynamics import PlantModel
from shakebot_tui.motion.plan import merge_window_s

LOWER_LIMITS = frozenset({"resolution"})   # envelope limits a larger motion can pass


@dataclass(frozen=True)
class Verdict:
    """refusal: the engine's reason (None: it plays it); above: a refusal that a larger PGA on the
    same line gets too. miss: the predicted miss (accepted or not); predicted: the predicted
    figures ('PGA +0.4 %, ...'; None without an identified plant)."""

    refusal: str | None = None
    above: bool = False
    miss: str | None = None
    predicted: str | None = None

    @property
    def ok(self) -> bool:
        return self.refusal is None


Check = Callable[[MotionRequest], Verdict]


def _verdict_of(plan: object, refusal: str | None) -> Verdict:
    ach = getattr(plan, "achievability", None)
    env = getattr(plan, "envelope", None)
    above = refusal is not None and (
        env is None or (not env.ok and any(v.limit not in LOWER_LIMITS for v in env.violations)))
    return Verdict(refusal, above, getattr(plan, "miss", None),
                   None if ach is None else "predicted " + ach.figures())


def engine_check(cfg: RigConfig, *, gamma: float, dynamics: PlantModel | None, step_m: float,
                 specimen: SpecimenInfo, caps: EnvelopeCaps | None = None, accept_miss: bool = False,
                 strict: bool = False) -> Check:
    """check(motion) -> the Verdict the engine's preflight would give for `motion` with this
    calibration (gamma, identified plant, calibrated step m), specimen and caps."""
    rig = dataclasses.replace(cfg, mechanics=caps.apply(cfg.mechanics)) if caps is not None else cfg
    merge = merge_window_s(cfg)

    def check(motion: MotionRequest) -> Verdict:
        drive = None
        if motion.drive_path:
            from shakebot_tui.motion.iteration import load_drive

            try:
                drive = load_drive(motion.drive_path)
            except ValueError as exc:
                return Verdict(str(exc), True)
        try:
            tp = plan_trial(motion, specimen, rig, gamma=gamma, dynamics=dynamics, step_m=step_m,
                            merge_s=merge, drive=drive, accept_miss=accept_miss, strict=strict)
        except PreflightError as exc:
            return _verdict_of(exc.plan, str(exc))
        return _verdict_of(tp.plan, None)

    return check
