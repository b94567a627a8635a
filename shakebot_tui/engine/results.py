"""After a trial: its achieved peaks and perception report, its time series on a uniform grid, and
the rig / calibration sections of session.toml. Pure functions of what the trial recorded."""

from __future__ import annotations

import traceback
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from drivers.streamer import StreamStats
from drivers.units import G
from shakebot_tui.engine.sensors import Recorder
from shakebot_tui.engine.trial import TrialPlan, achieved_peaks

if TYPE_CHECKING:
    from drivers.rigtypes import Rig
    from shakebot_tui.calibration.record import CalibrationRecord
    from shakebot_tui.motion.stepgen import StepSchedule
    from shakebot_tui.perception.report import AchievedReport
    from shakebot_tui.storage.session import Session

TIMESERIES_DT = 0.005      # trial-NNNN.csv grid, s
PEAK_KEYS = ("pga_g", "pgv_mps", "pgd_m")


def perception_report(plan: TrialPlan, rec: Recorder, t0: float, *, gamma: float,
                      settle_s: float) -> AchievedReport:
    """perception.report.achieved_report on the trial's tags + accelerometer (commanded = gamma x
    desired). Raises ValueError / LinAlgError when the data cannot support a report."""
    from shakebot_tui.perception.report import achieved_report

    d = plan.desired
    acc = np.column_stack([rec.acc_x, rec.acc_y, rec.acc_z])
    return achieved_report(d.t, gamma * d.x, gamma * d.v, gamma * d.a,
                           camera=(np.asarray(rec.cam_t), np.asarray(rec.cam_x)),
                           accel=(np.asarray(rec.acc_t), acc), t0=t0, kind=d.kind, settle_s=settle_s,
                           frame_interval_s=rec.cam_interval_s)


def achieved_into_row(row: dict[str, Any], rec: Recorder, plan: TrialPlan, t0: float | None, *, complete: bool,
                      gamma: float, settle_s: float) -> tuple[AchievedReport | None, str | None]:
    """Achieved peaks (and, for a complete trial with enough data, the perception report's) into
    `row`. Returns (report or None, why the report is missing or None)."""
    if t0 is None:
        return None, None
    ta, ax, tc, xc = rec.arrays()
    # PGD from where the camera saw the bed rest before the motion (the step grid and the belt's
    # dead band put that up to a step or so from the planned start)
    still = tc < t0 - 0.02
    x_rest = float(np.median(xc[still])) if still.sum() >= 3 else plan.start_m
    motion = (t0, t0 + float(plan.desired.t[-1]))
    row.update(achieved_peaks(ta[ta >= t0], ax[ta >= t0], tc[tc >= t0], xc[tc >= t0], x_rest, motion,
                              rec.cam_interval_s))
    if complete and ta.size >= 16:
        from shakebot_tui.perception.quality import run_quality

        try:
            q = run_quality(plan.desired.t, plan.desired.a, t0, ta, ax, settle_s=settle_s)
            row.update(q.as_row())
            row["achieved_pga_g"] = q.achieved_pga_mps2 / G   # through the 25 Hz low-pass, like the target
        except ValueError as exc:
            row["run_quality"] = f"not computed: {exc}"
    _pgv_pga(row)
    if not (complete and tc.size >= 5 and ta.size >= 8):
        return None, None
    try:
        rep = perception_report(plan, rec, t0, gamma=gamma, settle_s=settle_s)
    except (ValueError, np.linalg.LinAlgError) as exc:   # the peaks above stand
        return None, f"achieved-motion report not computed: {exc}"
    d = rep.as_dict()
    row.update({f"achieved_{k}": d[f"achieved_{k}"] for k in PEAK_KEYS})
    _pgv_pga(row)
    return rep, None


def flag_step_output(row: dict[str, Any]) -> None:
    """A completed trial whose step output underran (the driver dropped steps it could no longer
    play on time) had its motion changed: its run quality says so, whatever the sensors saw."""
    n = row.get("underruns")
    if row.get("outcome") != "completed" or not isinstance(n, int) or n <= 0:
        return
    note = f"the step output underran {n} time(s), steps were dropped"
    q = row.get("run_quality")
    row["run_quality"] = f"flagged: {note}" if not q or q == "ok" else f"{q}; {note}"


def _pgv_pga(row: dict[str, Any]) -> None:
    """achieved_pgv_pga_s from the row's achieved PGV and PGA (None unless both are positive)."""
    a, v = row.get("achieved_pga_g"), row.get("achieved_pgv_mps")
    if isinstance(a, float) and isinstance(v, float) and a > 0 and v > 0:
        row["achieved_pgv_pga_s"] = v / (a * G)
    else:
        row["achieved_pgv_pga_s"] = None


def trial_report(row: dict[str, Any], perception: AchievedReport | None, stats: StreamStats | None,
                 specimen_response: str | None) -> dict[str, Any]:
    """The TrialCompleted report (see api.TrialCompleted; sections of several types)."""
    return {"desired": {k: row.get(f"desired_{k}") for k in PEAK_KEYS},
            "achieved": {k: row.get(f"achieved_{k}") for k in PEAK_KEYS},
            "specimen_response": specimen_response,
            "perception": perception,
            "stream": asdict(stats) if stats else None}


def timeseries(rec: Recorder, plan: TrialPlan, sched: StepSchedule | None, t0: float | None,
               stats: StreamStats | None, *,
               gamma: float, t_end: float) -> dict[str, np.ndarray]:
    """The trial's columns on a TIMESERIES_DT grid from the recording's start to t_end (clock s):
    t relative to the desired motion's t = 0, desired, commanded (gamma x the drive, which starts
    plan.lead_s earlier when compensated), stepped (the schedule, on the same time base, up to where
    the output stopped), camera-measured x and accelerometer x."""
    from shakebot_tui.motion.stepgen import stepped_position
    from shakebot_tui.perception.resample import samples_at

    ref = t0 if t0 is not None else rec.t_begin
    grid = np.arange(rec.t_begin, t_end + 1e-12, TIMESERIES_DT)
    rel = grid - ref
    x = plan.desired.position(np.maximum(rel, 0.0))
    desired = np.where(rel >= 0, plan.start_m + x, plan.start_m)
    lead = plan.lead_s
    xd = plan.drive.position(np.clip(rel + lead, 0.0, plan.drive.duration_s))
    commanded = np.where(rel + lead >= 0, plan.start_m + gamma * xd, plan.start_m)
    if sched is not None and t0 is not None:
        t_stop = stats.t_stop if stats is not None and stats.t_stop is not None else np.inf
        stepped = plan.start_m + stepped_position(sched, np.minimum(rel, t_stop - ref))
    else:
        stepped = np.full(grid.size, plan.start_m)
    ta, ax, tc, xc = rec.arrays()
    return {"t_s": rel, "desired_m": desired, "commanded_m": commanded, "stepped_m": stepped,
            "measured_m": interp_or_nan(grid, tc, xc), "accel_mps2": samples_at(grid, ta, ax)}


def interp_or_nan(grid: np.ndarray, t: np.ndarray, y: np.ndarray) -> np.ndarray:
    """y(t) on grid (t in any order); NaN outside the samples or with fewer than two."""
    if t.size < 2:
        return np.full(grid.size, np.nan)
    order = np.argsort(t, kind="stable")
    t, y = t[order], y[order]
    out: np.ndarray = np.interp(grid, t, y)
    out[(grid < t[0]) | (grid > t[-1])] = np.nan
    return out


def exc_text(exc: BaseException) -> str:
    """'Type: message at file.py:line' for a fault detail."""
    tb = traceback.extract_tb(exc.__traceback__)
    where = f" at {Path(tb[-1].filename).name}:{tb[-1].lineno}" if tb else ""
    return f"{type(exc).__name__}: {exc}{where}"


def rig_section(rig: Rig) -> dict[str, Any]:
    """session.toml [rig] (TOML values of several types)."""
    cfg = rig.config
    return {"name": cfg.name, "kind": cfg.kind, "source": cfg.source, "mechanics": asdict(cfg.mechanics),
            "lookahead_s": cfg.stepper.lookahead_s}


def calibration_section(cal: CalibrationRecord) -> dict[str, Any]:
    """session.toml [calibration]: the whole record, or the nominal values it stands for."""
    if not cal.nominal:
        return cal.to_toml_dict()
    return {"id": cal.id, "nominal": True, "step_m": float(cal.step_m), "sigma": float(cal.sigma),
            "gamma": float(cal.gamma)}


def open_session(data_dir: Path, rig: Rig, cal: CalibrationRecord, name: str | None, folder: str | Path | None,
                 profile: dict[str, Any], *, new: bool) -> Session:
    """The session an engine serves: the folder given, else a new one (new=True) or the newest
    called `name` (created when there is none), with the rig, calibration and profile sections.
    (Any: session.toml values.)"""
    from shakebot_tui.storage.session import Session

    if folder is not None:
        return Session.open(folder)
    sections: dict[str, Any] = dict(rig=rig_section(rig), calibration=calibration_section(cal),
                                    profile=profile or None)
    if new:
        return Session.create(data_dir, name or "session", **sections)
    return Session.open_or_create(data_dir, name, **sections)
