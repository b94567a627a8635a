"""Trial planning and bookkeeping: MotionRequest -> Trajectory, the preflight, the trial row and the
achieved-motion report. Pure functions of their inputs (no threads, no waiting)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np

from drivers.rigconfig import G, RigConfig
from shakebot_tui.engine.requests import MotionRequest, SpecimenInfo


class PreflightError(ValueError):
    """The trial may not run; the message says why and what to do. Nothing has moved."""


@dataclass(frozen=True)
class TrialPlan:
    """Everything decided before anything moves."""

    request: MotionRequest
    specimen: SpecimenInfo
    desired: Any                 # the desired Trajectory (relative displacement from 0)
    commanded: Any               # desired scaled by gamma (what the steps realise), for the envelope
    start_m: float               # bed x the motion starts from
    scale: float                 # amplitude scale actually used (fit resolved)
    info: dict = field(default_factory=dict)  # amplitude_m, frequency_hz, ... for the row


def build_trajectory(req: MotionRequest, rig_cfg: RigConfig, specimen: SpecimenInfo,
                     gamma: float = 1.0) -> tuple[Any, float, dict]:
    """The desired trajectory for `req`, the amplitude scale used and descriptive info."""
    from shakebot_tui.motion.envelope import fit_scale

    info: dict[str, Any] = {}
    if req.kind == "pulse":
        from shakebot_tui.motion.pulses import cosine_parameters, cosine_pulse

        p = cosine_parameters(req.pga_g, req.pgv_pga_s)
        info.update(amplitude_m=p["amplitude_m"], frequency_hz=p["frequency_hz"])
        return cosine_pulse(req.pga_g, req.pgv_pga_s), 1.0, info
    from shakebot_tui.motion.processing import record_trajectory
    from shakebot_tui.motion.records import read_record

    path = Path(str(req.record_path))
    if not path.is_file():
        raise PreflightError(f"record file not found: {path}")
    try:
        acc = read_record(path, units=req.units, dt=req.dt)
    except (ValueError, OSError) as exc:
        raise PreflightError(f"cannot read record {path.name}: {exc}") from None
    info["record"] = path.name
    base = record_trajectory(acc, scale=1.0, time_scale=req.time_scale)
    scale = req.scale
    if req.fit:
        try:
            k = fit_scale(base.scaled(gamma), rig_cfg.mechanics, specimen_mass_kg=specimen.mass_kg)
        except ValueError as exc:
            raise PreflightError(f"the record cannot be fitted to this rig: {exc}") from None
        scale = k * 0.999
    traj = base if scale == 1.0 else base.scaled(scale)
    return traj, scale, info


def plan_trial(req: MotionRequest, specimen: SpecimenInfo, rig_cfg: RigConfig, *, gamma: float) -> TrialPlan:
    """Build the motion and check the envelope from the start position it will be played from.
    Raises PreflightError naming every violated limit (and the largest scale that fits)."""
    from shakebot_tui.motion.envelope import check_envelope, start_position_for

    mech = rig_cfg.mechanics
    if specimen.mass_kg > mech.max_specimen_mass_kg:
        raise PreflightError(f"specimen mass {specimen.mass_kg:g} kg exceeds this rig's maximum "
                             f"{mech.max_specimen_mass_kg:g} kg")
    try:
        desired, scale, info = build_trajectory(req, rig_cfg, specimen, gamma)
    except PreflightError:
        raise
    except ValueError as exc:  # the motion maths refused the request (absurd scale, too many steps...)
        raise PreflightError(f"cannot plan {req.describe()}: {exc}") from None
    commanded = desired.scaled(gamma) if gamma != 1.0 else desired
    start = start_position_for(commanded, mech)
    env = check_envelope(commanded, mech, start_m=start, specimen_mass_kg=specimen.mass_kg)
    if not env.ok:
        why = "; ".join(v.message for v in env.violations)
        hint = f" (largest scale that fits: {env.max_scale * scale:.3g})" if math.isfinite(env.max_scale) else ""
        raise PreflightError(f"the motion does not fit the rig: {why}{hint}")
    info["duration_s"] = desired.duration_s
    return TrialPlan(req, specimen, desired, commanded, start, scale, info)


def base_row(trial: int, plan_or_req: TrialPlan | MotionRequest, specimen: SpecimenInfo,
             calibration: Any, started_at: datetime | None = None) -> dict[str, Any]:
    """The trial row before the outcome is known (storage.session.TRIAL_COLUMNS names)."""
    plan = plan_or_req if isinstance(plan_or_req, TrialPlan) else None
    req = plan.request if plan else plan_or_req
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
        "start_m": plan.start_m if plan else None,
        "response": "unknown",
        "calibration_id": getattr(calibration, "id", None),
        "nominal_calibration": bool(getattr(calibration, "nominal", True)),
    }
    if plan is not None:
        d = plan.desired
        row.update(desired_pga_g=d.peak_acceleration_mps2 / G, desired_pgv_mps=d.peak_velocity_mps,
                   desired_pgd_m=d.peak_displacement_m)
    return row


def achieved_peaks(t_acc: np.ndarray, a_acc: np.ndarray, t_pos: np.ndarray, x_pos: np.ndarray,
                   x0: float) -> dict[str, float | None]:
    """Peaks of the achieved motion: PGA from the (gravity/bias-removed) accelerometer axis, PGD from
    the measured position relative to the start x0, PGV from differentiating the measured position
    (smoothed) when it exists, else from integrating the acceleration with a linear baseline
    correction (the bed is at rest at both ends). None where the sensor is missing."""
    out: dict[str, float | None] = {"achieved_pga_g": None, "achieved_pgv_mps": None, "achieved_pgd_m": None}
    if t_acc.size >= 3:
        out["achieved_pga_g"] = float(np.max(np.abs(a_acc)) / G)
    if t_pos.size >= 5:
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
            k = max(1, int(round(0.01 / dt)))
            if dg.size > 2 * k + 2:
                ker = np.ones(2 * k + 1) / (2 * k + 1)
                v = np.gradient(np.convolve(dg, ker, mode="valid"), dt)
                out["achieved_pgv_mps"] = float(np.max(np.abs(v)))
    elif t_acc.size >= 3:
        v = np.concatenate([[0.0], np.cumsum(0.5 * (a_acc[1:] + a_acc[:-1]) * np.diff(t_acc))])
        v = v - np.linspace(0.0, v[-1], v.size)  # rest at both ends
        out["achieved_pgv_mps"] = float(np.max(np.abs(v)))
    return out
