"""Drive iteration on the rig: play, measure, correct the drive by the measured error through the
identified model (motion.iteration), repeat until the run quality is within tolerance or the
passes run out. Every pass is a trial row of the session; an iterated drive is kept in the session
as drive-NNNN.csv (engine.trial_run) so it can be replayed as played.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from shakebot_tui.motion.iteration import corrected_drive
from shakebot_tui.motion.plan import merge_window_s, plan_motion
from shakebot_tui.motion.request import MotionRequest
from shakebot_tui.motion.trajectory import Trajectory
from shakebot_tui.storage.session import read_timeseries

PGA_TOLERANCE = 0.02     # |achieved / target PGA - 1| (run quality, like for like)
RMS_TOLERANCE = 0.10     # RMS acceleration error / target RMS
SETTLE_S = 0.3


class IterationError(RuntimeError):
    """Iteration cannot start or go on (no identified plant, a pass without measurement)."""


@dataclass
class IterationResult:
    rows: list[dict[str, Any]] = field(default_factory=list)
    converged: bool = False
    reason: str = ""

    def summary(self) -> list[dict[str, Any]]:
        return [{"trial": r.get("trial"), "run_pga_ratio": r.get("run_pga_ratio"),
                 "run_rms_error": r.get("run_rms_error"), "run_quality": r.get("run_quality"),
                 "drive": r.get("drive")} for r in self.rows]


def within(row: dict[str, Any]) -> bool:
    a, e = row.get("run_pga_ratio"), row.get("run_rms_error")
    return (isinstance(a, float) and isinstance(e, float)
            and abs(a - 1.0) <= PGA_TOLERANCE and e <= RMS_TOLERANCE)


def _measured(session_dir: Path, row: dict[str, Any], lead_s: float, duration_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(t, a) of the pass's accelerometer on the target's time base, lag removed, cut to the motion."""
    name = row.get("timeseries")
    if not name:
        raise IterationError(f"trial {row.get('trial')}: no time series was saved; cannot correct the drive")
    ts = read_timeseries(Path(session_dir) / str(name))
    t = np.asarray(ts["t_s"], dtype=float) - float(row.get("run_lag_s") or 0.0)
    a = np.asarray(ts["accel_mps2"], dtype=float)
    keep = (t >= -lead_s - 0.05) & (t <= duration_s + SETTLE_S)
    if keep.sum() < 16 or not np.isfinite(a[keep]).any():
        raise IterationError(f"trial {row.get('trial')}: no accelerometer data during the motion")
    return t[keep], a[keep]


def iterate(run_pass: Callable[[Trajectory | None], dict[str, Any]], motion: MotionRequest, rig_cfg: Any,
            calibration: Any, session_dir: Path, *, passes: int, mass_kg: float = 0.0,
            log: Callable[[str], None] = lambda s: None) -> IterationResult:
    """Up to `passes` trials of `motion` (run_pass(drive) runs one and returns its row), the drive
    corrected after each by the measured error. Stops when a pass is within PGA_TOLERANCE and
    RMS_TOLERANCE, when a pass is not completed, or after `passes`."""
    dyn = getattr(calibration, "dynamics", None)
    if dyn is None:
        raise IterationError("drive iteration needs the identified plant: run `shakebot calibrate identify` first")
    if not 1 <= passes <= 20:
        raise IterationError(f"--iterate {passes}: must be a count in [1, 20]")
    out = IterationResult()
    drive: Trajectory | None = None
    for k in range(passes):
        row = run_pass(drive)
        out.rows.append(row)
        log(f"pass {k + 1}: PGA ratio {row.get('run_pga_ratio')}, RMS error {row.get('run_rms_error')}")
        if row.get("outcome") != "completed":
            out.reason = f"pass {k + 1} was {row.get('outcome')}: {row.get('reason')}"
            return out
        if within(row):
            out.converged, out.reason = True, f"within tolerance after {k + 1} pass(es)"
            return out
        p = plan_motion(motion, rig_cfg, gamma=float(calibration.gamma), mass_kg=mass_kg, dynamics=dyn,
                        step_m=float(calibration.step_m), merge_s=merge_window_s(rig_cfg), drive=drive)
        t, a = _measured(session_dir, row, p.lead_s, p.desired.duration_s)
        drive = corrected_drive(p.desired, p.stepped, dyn, t, a, step_m=float(calibration.step_m))
    out.reason = f"not within tolerance after {passes} pass(es)"
    return out
