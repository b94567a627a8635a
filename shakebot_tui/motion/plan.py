"""The one planner: MotionRequest + rig + calibration -> Plan (desired, commanded, start, verdict).

Every caller plans through `plan_motion`: the engine's preflight (engine.trial.plan_trial), the
console's previews (ui.preview), record playback, `shakebot plan` and the profile runner. A preview
is therefore the engine's verdict computed early.

- desired: the ground motion the trial is about (a cosine pulse, or a record processed to a
  rest-to-rest trajectory at the request's scale; `fit` resolved as below);
- drive: what is stepped before gamma: the desired motion through the inverse of the identified
  plant (motion.dynamics.compensate; it starts drive.meta["lead_s"] before the desired motion), or
  the desired motion itself when no plant model is given;
- commanded: gamma x drive, what the steps realise (gamma: the velocity factor from calibration);
  the envelope is checked on it, from the start it is played from;
- fit: scale = FIT_MARGIN x the largest scale at which the commanded record passes (the drive is
  linear in the scale, so the fit is resolved on the compensated command);
- max_scale: the largest factor on the desired amplitude at which the commanded still passes
  (start re-centred when the planner chooses it), so max_pga_g is the largest desired PGA that fits;
- achievability: with an identified plant and a schedule, what the bed is predicted to do through
  the exact staircase (motion.achievable). A prediction beyond the tolerance is a *miss*: the plan
  is still ok (the rig can make the motion) but `needs_acceptance`, and the engine plays it only
  when the operator accepted it; `strict` (a lab's rig setting or --strict) refuses it instead.
  Refusals are for what the rig physically cannot do (motion.envelope).

Pure: no threads; the only I/O is reading the record file.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

from drivers.pulses import min_step_interval_s
from drivers.rigconfig import G, Mechanics, RigConfig
from shakebot_tui.motion.achievable import Achievability, FidelityLimits, check_achievable, miss_text
from shakebot_tui.motion.backlash import backlash_corrected, first_direction
from shakebot_tui.motion.dynamics import Compensation, PlantModel, compensate, lead_s, uncompensated
from shakebot_tui.motion.envelope import (
    EnvelopeResult, Violation, check_envelope, fit_scale, scale_limits, start_position_for,
)
from shakebot_tui.motion.request import EXCITATION_KINDS, MotionRequest
from shakebot_tui.motion.shaping import TORQUE_SHARE, shaped_steps
from shakebot_tui.motion.stepgen import MERGE_S, StepLimitError, StepSchedule, generate_steps
from shakebot_tui.motion.trajectory import Trajectory

FIT_MARGIN = 0.999  # a fitted record plays at this fraction of the largest scale that passes


class PlanError(ValueError):
    """No plan can be made (record missing or unreadable, the motion maths refuses the request, a
    record that cannot be fitted). `plan`: the Plan when the request was planned but refused."""

    def __init__(self, message: str, plan: "Plan | None" = None) -> None:
        super().__init__(message)
        self.plan = plan


@dataclass(frozen=True, eq=False)
class Plan:
    """Everything decided before anything moves (SI; bed coordinate x = 0 at the left switch).

    scale: the amplitude scale used (records, fit resolved; 1 for pulses). envelope: the check of
    `commanded` from `start_m` with `mechanics` (caps applied). max_scale: see the module doc
    (inf when no limit binds). schedule: the step times of gamma x desired (when step_m was given;
    None if the motion needs more steps than step generation allows, then steps_estimate counts
    them). info: amplitude_m, frequency_hz (pulses), record (file name), duration_s.
    """

    request: Any
    desired: Trajectory
    commanded: Trajectory
    gamma: float
    scale: float
    start_m: float
    mass_kg: float
    mechanics: Mechanics
    envelope: EnvelopeResult
    max_scale: float
    info: dict[str, Any] = field(default_factory=dict)
    schedule: StepSchedule | None = None
    steps_estimate: float | None = None
    drive: Trajectory | None = None
    dynamics: PlantModel | None = None
    achievability: Achievability | None = None   # compensated plans with a schedule: predicted fidelity
    strict: bool = False                           # a predicted miss is refused, not offered
    shaped: bool = False                           # the schedule is shaped against the plant (motion.shaping)

    @property
    def stepped(self) -> Trajectory:
        """The relative motion the steps follow before gamma (the drive, else the desired)."""
        return self.drive if self.drive is not None else self.desired

    @property
    def lead_s(self) -> float:
        """How long the drive starts before the desired motion's t = 0, s."""
        return lead_s(self.drive) if self.drive is not None else 0.0

    @property
    def compensated(self) -> bool:
        return self.dynamics is not None

    @property
    def take_up_m(self) -> float:
        """Signed approach the engine makes into the start (m): the belt's dead band taken up in
        the motion's first direction, which the backlash correction assumes (0: none needed)."""
        if self.dynamics is None or not self.dynamics.backlash_m > 0:
            return 0.0
        return first_direction(self.stepped, self.dynamics.backlash_m) * max(5e-4, 5.0 * self.dynamics.backlash_m)

    @property
    def within(self) -> bool:
        """The predicted fidelity is within the tolerance (or nothing is predicted: no plant)."""
        return self.achievability is None or self.achievability.within

    @property
    def ok(self) -> bool:
        """The rig can play it: the envelope passes (and, strict, nothing is predicted to miss)."""
        return bool(self.envelope.ok) and (self.within or not self.strict)

    @property
    def needs_acceptance(self) -> bool:
        """Playable, but predicted to miss the tolerance: the operator must accept it first."""
        return self.ok and not self.within

    @property
    def miss(self) -> str | None:
        """The predicted miss in words (None: within the tolerance or nothing predicted)."""
        a, m = self.achievability, self.dynamics
        if a is None or a.within or m is None or self.schedule is None:
            return None
        return miss_text(a, m, self.schedule.step_m / self.gamma)

    @property
    def violations(self) -> tuple[Violation, ...]:
        return tuple(self.envelope.violations)

    @property
    def desired_pga_g(self) -> float:
        return self.desired.peak_acceleration_mps2 / G

    @property
    def max_pga_g(self) -> float | None:
        """The largest desired PGA (g) whose commanded motion fits (None: nothing binds)."""
        return self.desired_pga_g * self.max_scale if math.isfinite(self.max_scale) else None

    @property
    def max_request_scale(self) -> float | None:
        """The largest amplitude scale of the request (records: x the source) that fits."""
        return self.scale * self.max_scale if math.isfinite(self.max_scale) else None

    @property
    def span_m(self) -> tuple[float, float]:
        """Bed coordinates the table moves through, [lo, hi] m (the commanded motion)."""
        return self.start_m + self.commanded.x_min, self.start_m + self.commanded.x_max

    @property
    def refusal(self) -> str | None:
        """Why the engine refuses this plan, in its words (None when the envelope passes)."""
        if self.ok:
            return None
        m = self.mechanics
        if self.mass_kg > m.max_specimen_mass_kg:
            return (f"specimen mass {self.mass_kg:g} kg exceeds this rig's maximum "
                    f"{m.max_specimen_mass_kg:g} kg")
        if self.envelope.ok:
            return f"strict fidelity: the motion is {self.miss}"
        why = "; ".join(v.message for v in self.violations)
        k = self.max_request_scale
        if all(v.limit == "resolution" for v in self.violations):
            lo = self.scale * self.envelope.min_scale
            hint = f" (smallest scale that fits: {lo:.3g})" if math.isfinite(lo) and (k is None or lo <= k) else ""
        else:
            hint = f" (largest scale that fits: {k:.3g})" if k is not None else ""
        return f"the motion does not fit the rig: {why}{hint}"


def merge_window_s(cfg: RigConfig) -> float:
    """Opposite steps closer than this (s) are cancelled by step generation: the step drivers need
    pulse width + DIR setup (+2 us rounding) around a reversal, so a reversal grazing a half-step
    boundary that closely would be refused mid-motion. Cancelling the pair costs under a nanometre."""
    return float(cfg.stepper.pulse_width_s + cfg.mechanics.dir_setup_s + 3e-6)


def _mechanics(rig: RigConfig | Mechanics, caps: Any) -> Mechanics:
    """The limits to plan against: a rig config's step-rate limit is the step output's real
    minimum interval (pulse width + 2 us) when that is longer than mechanics.min_step_interval_s."""
    if isinstance(rig, RigConfig):
        real = min_step_interval_s(rig.stepper.pulse_width_s)
        mech = rig.mechanics
        if real > mech.min_step_interval_s:
            mech = dataclasses.replace(mech, min_step_interval_s=real)
    else:
        mech = rig
    return mech if caps is None else cast(Mechanics, caps.apply(mech))


def _read(req: MotionRequest) -> Any:
    from shakebot_tui.motion.records import read_record

    path = Path(str(req.record_path))
    if not path.is_file():
        raise PlanError(f"record file not found: {path}")
    try:
        return read_record(path, units=req.units, dt=req.dt)
    except (ValueError, OSError) as exc:
        raise PlanError(f"cannot read record {path.name}: {exc}") from None


def _fidelity_of(rig: Any, fidelity: FidelityLimits | None, strict: bool) -> tuple[FidelityLimits | None, bool]:
    """The tolerance and strictness to plan with: the rig config's [fidelity], unless given."""
    if isinstance(rig, RigConfig):
        f = rig.fidelity
        return fidelity or FidelityLimits(f.pga, f.pgv, f.pgd), strict or f.strict
    return fidelity, strict


def drive_for(desired: Trajectory, dynamics: PlantModel | None, step_m: float | None = None,
              compensation: Compensation | None = None) -> Trajectory:
    """The drive of `desired`: compensated through `dynamics`, or the desired motion itself."""
    if dynamics is None:
        return uncompensated(desired)
    return compensate(desired, dynamics, compensation, step_m=step_m)


def _fit(base: Trajectory, mech: Mechanics, gamma: float, start_m: float | None, mass_kg: float,
         dynamics: PlantModel | None = None) -> float:
    """FIT_MARGIN x the largest scale at which gamma x drive(base) passes; 1.0 when a limit allows
    no scale at all (the verdict then names it). PlanError for a record that does not move."""
    commanded = drive_for(base, dynamics, mech.step_m).scaled(gamma)
    bed = base if dynamics is not None else None
    k = min(scale_limits(commanded, mech, start_m=start_m, specimen_mass_kg=mass_kg, bed=bed).values())
    if not math.isfinite(k):
        raise PlanError("the record cannot be fitted to this rig: the trajectory does not move")
    if k <= 0.0:
        return 1.0
    return fit_scale(commanded, mech, start_m=start_m, specimen_mass_kg=mass_kg, bed=bed) * FIT_MARGIN


def desired_motion(req: MotionRequest, mech: Mechanics, *, gamma: float, mass_kg: float = 0.0,
                   start_m: float | None = None, lowpass_hz: float | None = None,
                   highpass_hz: float | None = None,
                   dynamics: PlantModel | None = None) -> tuple[Trajectory, float, dict[str, Any]]:
    """(desired trajectory, amplitude scale used, info) for `req`; a fit is resolved for
    gamma x the record on `mech` from start_m (re-centred when None). Raises PlanError / ValueError."""
    if req.kind in EXCITATION_KINDS:
        from shakebot_tui.motion.envelope import usable_travel
        from shakebot_tui.motion.excitation import excitation_motion

        lo, hi = usable_travel(mech)
        assert req.pga_g is not None and req.freq_hz is not None and req.duration_s is not None
        traj = excitation_motion(req.kind, req.pga_g * G, req.freq_hz, req.freq_end_hz, req.duration_s,
                                 v_max_mps=0.9 * mech.max_velocity_mps / gamma, x_max_m=0.45 * (hi - lo) / gamma,
                                 seed=req.seed)
        return traj, 1.0, {"frequency_hz": req.freq_hz, "duration_s": traj.duration_s}
    if req.kind == "pulse":
        from shakebot_tui.motion.pulses import cosine_pulse

        assert req.pga_g is not None and req.pgv_pga_s is not None  # a pulse request has both
        traj = cosine_pulse(req.pga_g, req.pgv_pga_s)
        return traj, 1.0, {"amplitude_m": traj.meta["amplitude_m"], "frequency_hz": traj.meta["frequency_hz"]}
    from shakebot_tui.motion.processing import record_trajectory

    acc = _read(req)
    kw = {k: v for k, v in (("lowpass_hz", lowpass_hz), ("highpass_hz", highpass_hz)) if v is not None}
    base = record_trajectory(acc, scale=1.0, time_scale=req.time_scale, **kw)
    info = {"record": Path(str(req.record_path)).name}
    if req.fit:
        scale = _fit(base, mech, gamma, start_m, mass_kg, dynamics)
        return base.scaled(scale, fitted=True), scale, info
    scale = float(req.scale)
    return (base if scale == 1.0 else base.scaled(scale)), scale, info


def _schedule(drive: Trajectory, step_m: float, gamma: float, merge_s: float | None,
              ok: bool) -> tuple[StepSchedule | None, float | None]:
    try:
        return generate_steps(drive, step_m, gamma=gamma, merge_s=MERGE_S if merge_s is None else merge_s), None
    except StepLimitError as exc:
        if ok:
            raise PlanError(f"the motion needs too many steps: {exc}") from None
        return None, float(exc.count)  # far outside the envelope: no (huge) schedule


def plan_motion(request: MotionRequest, rig: Any, *, gamma: float, mass_kg: float = 0.0,
                start_m: float | None = None, step_m: float | None = None, merge_s: float | None = None,
                caps: Any = None, lowpass_hz: float | None = None,
                highpass_hz: float | None = None, dynamics: PlantModel | None = None,
                compensation: Compensation | None = None, fidelity: FidelityLimits | None = None,
                drive: Trajectory | None = None, strict: bool = False, shaping: bool | None = None) -> Plan:
    """Plan `request` on `rig` (a drivers.rigconfig.RigConfig or its Mechanics) for a calibration
    with velocity factor `gamma` and a specimen of `mass_kg` kg.

    start_m: where the motion starts (None: centred). step_m (m): also compute the step schedule
    the engine streams (merge_s: its reversal window, default stepgen.MERGE_S; the engine's is
    merge_window_s(rig config)). caps: stricter limits (.apply(mechanics), e.g. EnvelopeCaps).
    lowpass_hz / highpass_hz: record processing corners (None: the defaults the engine uses).
    dynamics: the identified plant (None: uncompensated); compensation: how far its inverse
    reaches. With dynamics and step_m the fidelity is predicted too (motion.achievable; fidelity:
    the tolerance, default the rig's [fidelity]); a predicted miss needs acceptance (strict or
    the rig's [fidelity] strict: refused). drive: a corrected drive (motion.iteration) to step
    instead (predicted, never a miss: it was corrected by measurement, not by the model).
    shaping: steps shaped against the plant (motion.shaping; None: the rig's [fidelity] shaping).

    Returns the Plan whether or not the envelope passes (plan.ok, plan.refusal). Raises PlanError
    when nothing can be planned."""
    mech = _mechanics(rig, caps)
    fidelity, strict = _fidelity_of(rig, fidelity, strict)
    if shaping is None:
        shaping = rig.fidelity.shaping if isinstance(rig, RigConfig) else True
    g = float(gamma)
    if not (math.isfinite(g) and g > 0):
        raise PlanError(f"gamma = {gamma!r}: must be a finite velocity factor > 0")
    try:
        desired, scale, info = desired_motion(request, mech, gamma=g, mass_kg=mass_kg, start_m=start_m,
                                              lowpass_hz=lowpass_hz, highpass_hz=highpass_hz,
                                              dynamics=dynamics)
    except PlanError:
        raise
    except ValueError as exc:  # the motion maths refused the request (absurd scale, too many samples...)
        raise PlanError(f"cannot plan {request.describe()}: {exc}") from None
    try:
        if drive is None:
            drive = drive_for(desired, dynamics, mech.step_m, compensation)
    except ValueError as exc:
        raise PlanError(f"cannot compensate {request.describe()}: {exc}") from None
    commanded = drive.scaled(g) if g != 1.0 else drive
    start = start_position_for(commanded, mech) if start_m is None else float(start_m)
    bed = desired if dynamics is not None else None   # a compensated drive: the bed follows the desired motion
    env = check_envelope(commanded, mech, start_m=start, specimen_mass_kg=mass_kg, bed=bed)
    max_scale = env.max_scale
    if start_m is None:  # the start is the planner's to choose: the largest scale is the re-centred one
        max_scale = min(scale_limits(commanded, mech, start_m=None, specimen_mass_kg=mass_kg, bed=bed).values())
    info["duration_s"] = desired.duration_s
    info["lead_s"] = lead_s(drive)
    torque = g * TORQUE_SHARE * mech.torque_acceleration_for(mass_kg)   # commanded (gamma) units
    sched, estimate, ach = (None, None, None) if step_m is None else _stepping(
        desired, drive, dynamics, step_m, g, merge_s, env.ok, fidelity, shaping, torque)
    shaped = bool(shaping and dynamics is not None and env.ok and sched is not None)
    return Plan(request, desired, commanded, g, scale, start, float(mass_kg), mech, env, max_scale,
                info, sched, estimate, drive, dynamics, ach, bool(strict), shaped)


def _stepping(desired: Trajectory, drive: Trajectory, dynamics: PlantModel | None, step_m: float, g: float,
              merge_s: float | None, ok: bool, fidelity: FidelityLimits | None, shaping: bool,
              accel_limit_mps2: float = math.inf) -> tuple[StepSchedule | None, float | None, Achievability | None]:
    """(schedule, step estimate when none was made, predicted fidelity) of the drive: shaped against
    the identified plant (motion.shaping) when there is one, the motion fits and shaping is on;
    else rounded to the nearest step, the dead band switched at every turning point."""
    if dynamics is None:
        return (*_schedule(drive, step_m, g, merge_s, ok), None)
    first = first_direction(drive, dynamics.backlash_m) or 1
    if ok and shaping:
        sched: StepSchedule | None = shaped_steps(drive, step_m, dynamics, gamma=g, first_dir=first,
                                                  accel_limit_mps2=accel_limit_mps2)
        estimate = None
    else:
        sched, estimate = _schedule(backlash_corrected(drive, dynamics.backlash_m), step_m, g, merge_s, ok)
    if sched is None or not ok:
        return sched, estimate, None
    ach = check_achievable(desired, sched, dynamics, gamma=g, lead_s=lead_s(drive), duration_s=drive.duration_s,
                           limits=fidelity, first_dir=first)
    if drive.meta.get("iterated"):   # corrected by measurement: the model's forecast no longer binds
        ach = dataclasses.replace(ach, misses=())
    return sched, estimate, ach
