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

from shakebot_tui.motion.iteration import CORRECTION_GAIN, corrected_drive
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


def _score(row: dict[str, Any]) -> float:
    """max(|PGA ratio - 1| / PGA_TOLERANCE, RMS error / RMS_TOLERANCE): <= 1 is within."""
    a, e = row.get("run_pga_ratio"), row.get("run_rms_error")
    if not (isinstance(a, float) and isinstance(e, float)):
        return float("inf")
    return max(abs(a - 1.0) / PGA_TOLERANCE, e / RMS_TOLERANCE)


def iterate(run_pass: Callable[[Trajectory | None], dict[str, Any] | None], motion: MotionRequest, rig_cfg: Any,
            calibration: Any, session_dir: Path, *, passes: int, mass_kg: float = 0.0,
            log: Callable[[str], None] = lambda s: None) -> IterationResult:
    """Up to `passes` trials of `motion` (run_pass(drive) runs one and returns its row, or None when
    the drive was refused), the drive corrected after each by the measured error of the best pass
    so far. A pass worse than the best (or refused) halves the correction gain and corrects the
    best drive again, so the iteration cannot run away. Stops when a pass is within PGA_TOLERANCE
    and RMS_TOLERANCE, when a pass is not completed, or after `passes`. result.rows[-1] is then
    the best pass (its drive is what to play)."""
    dyn = getattr(calibration, "dynamics", None)
    if dyn is None:
        raise IterationError("drive iteration needs the identified plant: run `shakebot calibrate identify` first")
    if not 1 <= passes <= 20:
        raise IterationError(f"--iterate {passes}: must be a count in [1, 20]")
    out = IterationResult()
    step = float(calibration.step_m)
    drive: Trajectory | None = None
    best: tuple[float, dict[str, Any], Any] | None = None     # (score, row, plan of its drive)
    gain = CORRECTION_GAIN
    for k in range(passes):
        p = plan_motion(motion, rig_cfg, gamma=float(calibration.gamma), mass_kg=mass_kg, dynamics=dyn,
                        step_m=step, merge_s=merge_window_s(rig_cfg), drive=drive)
        row = run_pass(drive)
        if row is not None:
            out.rows.append(row)
            log(f"pass {k + 1}: PGA ratio {row.get('run_pga_ratio')}, RMS error {row.get('run_rms_error')}")
            if row.get("outcome") != "completed":
                out.reason = f"pass {k + 1} was {row.get('outcome')}: {row.get('reason')}"
                return out
            if within(row):
                out.converged, out.reason = True, f"within tolerance after {k + 1} pass(es)"
                return out
        else:
            log(f"pass {k + 1}: the corrected drive was refused")
        if row is not None and (best is None or _score(row) < best[0]):
            best = (_score(row), row, p)
        else:
            gain *= 0.5
        if best is None:
            out.reason = "the first pass was refused"
            return out
        t, a = _measured(session_dir, best[1], best[2].lead_s, best[2].desired.duration_s)
        drive = corrected_drive(best[2].desired, best[2].stepped, dyn, t, a, gain=gain, step_m=step)
    if best is not None and out.rows and out.rows[-1] is not best[1]:
        out.rows.append(best[1])       # the best pass last: its drive is the one to play
    out.reason = f"not within tolerance after {passes} pass(es)"
    return out
