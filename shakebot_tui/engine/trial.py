"""Trial planning and bookkeeping: the preflight's plan (motion.plan), the trial row and the
achieved-motion report. Pure functions of their inputs (no threads, no waiting)."""

from __future__ import annotations

from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from drivers.rigconfig import G, RigConfig
from shakebot_tui.motion.dynamics import PlantModel
from shakebot_tui.motion.plan import Plan, PlanError, plan_motion
from shakebot_tui.motion.request import MotionRequest, SpecimenInfo
from shakebot_tui.motion.trajectory import Trajectory

if TYPE_CHECKING:
    from shakebot_tui.calibration.record import CalibrationRecord


class PreflightError(PlanError):
    """The trial may not run; the message says why and what to do. Nothing has moved.
    `plan`: the planner's Plan when the motion was planned but does not fit."""


@dataclass(frozen=True)
class TrialPlan:
    """Everything decided before anything moves."""

    request: MotionRequest
    specimen: SpecimenInfo
    desired: Trajectory          # the desired motion (relative displacement from 0)
    commanded: Trajectory        # desired scaled by gamma (what the steps realise), for the envelope
    start_m: float               # bed x the motion starts from
    scale: float                 # amplitude scale actually used (fit resolved)
    info: dict[str, Any] = field(default_factory=dict)  # amplitude_m, frequency_hz, record, ... for the row
    plan: Plan | None = None     # the planner's full answer (verdict, max scale, drive)

    @property
    def drive(self) -> Trajectory:
        """What is stepped (before gamma): the compensated drive, else the desired motion."""
        return self.plan.stepped if self.plan is not None else self.desired

    @property
    def lead_s(self) -> float:
        """The drive starts this long before the desired motion's t = 0, s."""
        return self.plan.lead_s if self.plan is not None else 0.0

    @property
    def compensated(self) -> bool:
        return self.plan is not None and self.plan.compensated

    @property
    def take_up_m(self) -> float:
        """Signed last stretch of the approach to the start, m (0: approach from anywhere)."""
        return self.plan.take_up_m if self.plan is not None else 0.0


ACCEPT_HOW = ("confirm it in the console, or pass --accept-miss (run-motion, run) or set accept_miss = true "
              "(profile); a rig with [fidelity] strict = true refuses such motions")


def plan_trial(req: MotionRequest, specimen: SpecimenInfo, rig_cfg: RigConfig, *, gamma: float,
               dynamics: PlantModel | None = None, step_m: float | None = None,
               merge_s: float | None = None, drive: Trajectory | None = None,
               accept_miss: bool = False, strict: bool = False) -> TrialPlan:
    """The planner's verdict for `req` from the start it will be played from (motion.plan), with
    the calibration's identified plant compensated (dynamics None: uncompensated).
    step_m (m, the calibrated step): also the schedule the engine streams (and, compensated, its
    predicted fidelity). Raises PreflightError naming every violated limit (and the largest scale
    that fits), or a predicted miss the caller did not accept (accept_miss; strict: refused even
    then)."""
    try:
        p = plan_motion(req, rig_cfg, gamma=gamma, mass_kg=specimen.mass_kg, dynamics=dynamics,
                        step_m=step_m, merge_s=merge_s, drive=drive, strict=strict)
    except PlanError as exc:
        raise PreflightError(str(exc)) from None
    if not p.ok:
        raise PreflightError(p.refusal or "the motion does not fit the rig", plan=p)
    if p.needs_acceptance and not accept_miss:
        from shakebot_tui.motion.remedies import remedy_text

        better = remedy_text(p, rig_cfg, step_m=step_m) if step_m is not None else ""
        raise PreflightError(f"not accepted: the motion is {p.miss}; to play it anyway, {ACCEPT_HOW}{better}", plan=p)
    return TrialPlan(req, specimen, p.desired, p.commanded, p.start_m, p.scale, dict(p.info), p)


def base_row(trial: int, plan_or_req: TrialPlan | MotionRequest, specimen: SpecimenInfo,
             calibration: CalibrationRecord | None, started_at: datetime | None = None) -> dict[str, Any]:
    """The trial row before the outcome is known (storage.session.TRIAL_COLUMNS names; values of
    several types, hence Any)."""
    plan: TrialPlan | None
    if isinstance(plan_or_req, TrialPlan):
        plan, req = plan_or_req, plan_or_req.request
    else:
        plan, req = None, plan_or_req
    info = plan.info if plan else {}
    row: dict[str, Any] = {
        "trial": trial,
        "started_at": (started_at or datetime.now()).astimezone().replace(microsecond=0).isoformat(),
        "motion_kind": req.kind,
        "pga_g": req.pga_g,
        "pgv_pga_s": req.pgv_pga_s,
        "amplitude_m": info.get("amplitude_m"),
        "frequency_hz": info.get("frequency_hz"),
        "record": info.get("record", Path(str(req.record_path)).name if req.record_path else None),
        "scale": plan.scale if plan else req.scale,
        "time_scale": req.time_scale,
        "duration_s": info.get("duration_s"),
        "specimen": specimen.name,
        "specimen_mass_kg": specimen.mass_kg,
        "yaw_deg": specimen.yaw_deg,
        "half_width_m": specimen.half_width_m,
        "half_height_m": specimen.half_height_m,
        "restitution": specimen.restitution,
        "start_m": plan.start_m if plan else None,
        "response": "unknown",
        "calibration_id": getattr(calibration, "id", None),
        "nominal_calibration": bool(getattr(calibration, "nominal", True)),
        "compensation": _compensation(plan, calibration),
    }
    if plan is not None:
        d = plan.desired
        row.update(desired_pga_g=d.peak_acceleration_mps2 / G, desired_pgv_mps=d.peak_velocity_mps,
                   desired_pgd_m=d.peak_displacement_m)
        if plan.plan is not None and plan.plan.schedule is not None:
            row["stepping"] = "shaped" if plan.plan.shaped else "rounded"
        ach = plan.plan.achievability if plan.plan is not None else None
        if ach is not None:   # what the identified table was predicted to do, before the shake
            row.update(ach.as_row(), predicted_fidelity="within" if ach.within else
                       "miss accepted: " + ", ".join(ach.misses))
    return row


def _compensation(plan: TrialPlan | None, calibration: CalibrationRecord | None) -> str:
    """The row's `compensation`: 'identified' (the drive inverts the calibration's plant model) or
    'none (plant not identified)'."""
    if plan is not None and plan.compensated:
        passes = int(plan.drive.meta.get("iterated", 0)) if plan.plan is not None else 0
        return f"identified, iterated x{passes}" if passes else "identified"
    if calibration is not None and getattr(calibration, "dynamics", None) is not None:
        return "none"
    return "none (plant not identified)"


def achieved_peaks(t_acc: np.ndarray, a_acc: np.ndarray, t_pos: np.ndarray, x_pos: np.ndarray,
                   x0: float, motion: tuple[float, float] | None = None,
                   frame_interval_s: float | None = None) -> dict[str, float | None]:
    """Peaks of the achieved motion: PGA from the (gravity/bias-removed) accelerometer axis, PGD from
    the measured position relative to the start x0, PGV from differentiating the measured position
    (smoothed) when it covers the motion, else from integrating the acceleration with a linear
    baseline correction (the bed is at rest at both ends). None where the sensor is missing.
    motion: its (start, end) on the rig clock; frames with a longer gap in it than
    perception.report.max_camera_gap_s allows (a camera that dropped frames) measure neither PGD
    nor PGV (frame_interval_s: the reader's tracked interval when it skipped frames, s)."""
    from shakebot_tui.perception.report import camera_gap_s, max_camera_gap_s

    out: dict[str, float | None] = {"achieved_pga_g": None, "achieved_pgv_mps": None, "achieved_pgd_m": None}
    if t_acc.size >= 3:
        out["achieved_pga_g"] = float(np.max(np.abs(a_acc)) / G)
    covered = motion is None or camera_gap_s(t_pos, *motion) <= max_camera_gap_s(t_pos, *motion, frame_interval_s)
    if t_pos.size >= 5 and covered:
        d = x_pos - x0
        out["achieved_pgd_m"] = float(np.max(np.abs(d)))
        # frames may arrive out of order or a fraction of a millisecond apart (a reader thread, USB
        # timestamps): differentiate on a uniform grid at the median frame interval, never across
        # two raw timestamps (0.1 mm of tag noise over 0.1 ms would read as 1 m/s)
        order = np.argsort(t_pos, kind="stable")
        tp, first = np.unique(t_pos[order], return_index=True)
        dp = d[order][first]
        dt = float(np.median(np.diff(tp))) if tp.size > 1 else 0.0
        if dt > 0:
            grid = np.arange(tp[0], tp[-1] + 0.5 * dt, dt)
            dg = np.interp(grid, tp, dp)
            # +/- 10 ms of smoothing at 100 fps; none from 33 fps down (a reader short of CPU tracks
            # every n-th frame: three 50 ms frames averaged would cut a 1.6 Hz pulse's PGV by 12 %)
            k = int(round(0.01 / dt))
            if dg.size > 2 * k + 2:
                ker = np.ones(2 * k + 1) / (2 * k + 1)
                v = np.gradient(np.convolve(dg, ker, mode="valid"), dt)
                out["achieved_pgv_mps"] = float(np.max(np.abs(v)))
    elif t_acc.size >= 3:
        v = np.concatenate([[0.0], np.cumsum(0.5 * (a_acc[1:] + a_acc[:-1]) * np.diff(t_acc))])
        v = v - np.linspace(0.0, v[-1], v.size)  # rest at both ends
        out["achieved_pgv_mps"] = float(np.max(np.abs(v)))
    return out
