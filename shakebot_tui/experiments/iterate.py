"""Drive iteration on the rig: play, measure, refit the identified model to what the table did
(calibration.plant_refit: every pass so far, jointly), compensate the target through the refitted
model for the next pass, repeat until the run quality is within tolerance or the passes run out.
Every pass is a trial row of the session; an iterated drive is kept in the session as
drive-NNNN.csv (engine.trial_run) so it can be replayed as played.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from shakebot_tui.calibration.errors import CalibrationError
from shakebot_tui.calibration.plant_refit import PassRecord, refit_plant
from shakebot_tui.motion.dynamics import PlantModel
from shakebot_tui.motion.plan import Plan, merge_window_s, plan_motion
from shakebot_tui.motion.request import MotionRequest
from shakebot_tui.motion.trajectory import Trajectory
from shakebot_tui.storage.session import read_timeseries

PGA_TOLERANCE = 0.02     # |achieved / target PGA - 1| (run quality, like for like)
RMS_TOLERANCE = 0.10     # RMS acceleration error / target RMS
PRE_S = 0.1              # the evidence of a pass: from this long before its first step ...
SETTLE_S = 0.4           # ... to this long after the target ends (the table rings out), s


ITERATION_SPECIMEN = "dummy (iteration)"   # the specimen of a drive iteration's passes (glued or dummy)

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


@dataclass(frozen=True)
class IterationTolerance:
    """When a pass is good enough: |achieved / target PGA - 1| <= pga and RMS error <= rms."""

    pga: float = PGA_TOLERANCE
    rms: float = RMS_TOLERANCE

    def score(self, row: dict[str, Any]) -> float:
        """max(|PGA ratio - 1| / pga, RMS error / rms): <= 1 is within; inf without figures."""
        a, e = row.get("run_pga_ratio"), row.get("run_rms_error")
        if not (isinstance(a, float) and isinstance(e, float)):
            return float("inf")
        return max(abs(a - 1.0) / self.pga, e / self.rms)

    def within(self, row: dict[str, Any]) -> bool:
        return self.score(row) <= 1.0


def within(row: dict[str, Any]) -> bool:
    return IterationTolerance().within(row)


def _score(row: dict[str, Any]) -> float:
    return IterationTolerance().score(row)


def evidence(session_dir: Path, row: dict[str, Any], played: Plan, gamma: float) -> PassRecord:
    """The pass as evidence of the plant: the steps `played` stepped and the row's accelerometer,
    both on the target's time base (the row's time series), cut to the motion and its ring-out."""
    name = row.get("timeseries")
    sched = played.schedule
    if not name or sched is None:
        raise IterationError(f"trial {row.get('trial')}: no time series or no step schedule; cannot refit")
    ts = read_timeseries(Path(session_dir) / str(name))
    t = np.asarray(ts["t_s"], dtype=float)
    a = np.asarray(ts["accel_mps2"], dtype=float)
    times = np.asarray(sched.times_s, dtype=float) - played.lead_s
    keep = (t >= float(times[0]) - PRE_S) & (t <= played.desired.duration_s + SETTLE_S) & np.isfinite(a)
    if keep.sum() < 16:
        raise IterationError(f"trial {row.get('trial')}: no accelerometer data during the motion")
    return PassRecord(times, np.asarray(sched.dirs), float(sched.step_m) / gamma, t[keep], a[keep])


def next_drive(motion: MotionRequest, rig_cfg: Any, calibration: Any, model: PlantModel, k: int, *,
               mass_kg: float) -> Trajectory | None:
    """The target compensated through `model`, marked as pass k's iterated drive (None when the
    planner cannot make one: the envelope refuses the motion itself)."""
    p = plan_motion(motion, rig_cfg, gamma=float(calibration.gamma), mass_kg=mass_kg, dynamics=model,
                    step_m=float(calibration.step_m), merge_s=merge_window_s(rig_cfg))
    if p.drive is None:
        return None
    meta = dict(p.drive.meta)
    meta.update(iterated=k, refit=model.describe())
    return dataclasses.replace(p.drive, meta=meta)


class Iteration:
    """The drive iteration as a stepper (what iterate() loops over; the console drives it from
    engine events): drive = it.next_drive() is what the next pass plays (None: the identified
    compensation); it.record(row) takes that pass's row (None: the drive was refused) and says
    whether another pass should run; it.finish() is the result, its best pass last.
    IterationError (before any pass) without an identified plant or with passes outside [1, 20]."""

    def __init__(self, motion: MotionRequest, rig_cfg: Any, calibration: Any, session_dir: Path, *,
                 passes: int, mass_kg: float = 0.0, log: Callable[[str], None] = lambda s: None,
                 tolerance: IterationTolerance = IterationTolerance()) -> None:
        dyn = getattr(calibration, "dynamics", None)
        if dyn is None:
            raise IterationError("drive iteration needs the identified plant: run `shakebot calibrate identify` first")
        if not 1 <= passes <= 20:
            raise IterationError(f"--iterate {passes}: must be a count in [1, 20]")
        self.motion, self.rig_cfg, self.calibration = motion, rig_cfg, calibration
        self.session_dir, self.passes, self.mass_kg = Path(session_dir), passes, mass_kg
        self.log, self.tolerance = log, tolerance
        self.identified: PlantModel = dyn
        self.model: PlantModel = dyn
        self.result = IterationResult()
        self.done = False
        self.k = 0                                   # passes played
        self._drive: Trajectory | None = None
        self._played: Plan | None = None
        self._seen: list[PassRecord] = []
        self._best: tuple[float, dict[str, Any]] | None = None

    def next_drive(self) -> Trajectory | None:
        """The drive of the next pass (None: the identified compensation, pass 1)."""
        self._played = plan_motion(self.motion, self.rig_cfg, gamma=float(self.calibration.gamma),
                                   mass_kg=self.mass_kg, dynamics=self.identified,
                                   step_m=float(self.calibration.step_m), merge_s=merge_window_s(self.rig_cfg),
                                   drive=self._drive)
        return self._drive

    def record(self, row: dict[str, Any] | None) -> bool:
        """Take the row of the pass next_drive() planned; True when another pass should run."""
        self.k += 1
        k, out = self.k, self.result
        if row is None:
            return self._stop(f"pass {k}: the drive was refused")
        out.rows.append(row)
        self.log(f"pass {k}: PGA ratio {row.get('run_pga_ratio')}, RMS error {row.get('run_rms_error')}")
        if row.get("outcome") != "completed":
            self.done, out.reason = True, f"pass {k} was {row.get('outcome')}: {row.get('reason')}"
            return False                             # nothing to keep: a stopped pass is the end
        if self._best is None or self.tolerance.score(row) < self._best[0]:
            self._best = (self.tolerance.score(row), row)
        if self.tolerance.within(row):
            out.converged = True
            return self._stop(f"within tolerance after {k} pass(es)")
        if k >= self.passes:
            return self._stop(f"not within tolerance after {self.passes} pass(es)")
        assert self._played is not None, "record() before next_drive()"
        try:
            self._seen.append(evidence(self.session_dir, row, self._played, float(self.calibration.gamma)))
            self.model = refit_plant(self.model, self._seen)
        except (CalibrationError, IterationError) as exc:   # no accelerometer data, or it does not fit
            return self._stop(str(exc))
        m = self.model
        self.log(f"pass {k}: refitted {m.natural_freq_hz:.2f} Hz, damping {m.damping_ratio:.3f}, "
                 f"lag {m.lag_s * 1e3:.2f} ms, delay {m.delay_s * 1e3:.2f} ms, gain {m.gain:.3f}")
        self._drive = next_drive(self.motion, self.rig_cfg, self.calibration, m, k, mass_kg=self.mass_kg)
        if self._drive is None:
            return self._stop(f"pass {k + 1}: the planner cannot compensate the motion through the refitted model")
        return True

    def _stop(self, reason: str) -> bool:
        self.done = True
        self.result.reason = reason
        best = self._best
        if best is not None and self.result.rows and self.result.rows[-1] is not best[1]:
            self.result.rows.append(best[1])   # the best pass last: its drive is the one to play
        return False

    def finish(self) -> IterationResult:
        return self.result


def iterate(run_pass: Callable[[Trajectory | None], dict[str, Any] | None], motion: MotionRequest, rig_cfg: Any,
            calibration: Any, session_dir: Path, *, passes: int, mass_kg: float = 0.0,
            log: Callable[[str], None] = lambda s: None,
            tolerance: IterationTolerance = IterationTolerance()) -> IterationResult:
    """Up to `passes` trials of `motion` (run_pass(drive) runs one and returns its row, or None when
    the drive was refused; see Iteration). Pass 1 plays the identified compensation; after each
    pass the model is refitted to every completed pass so far and the next drive is the target
    compensated through it. Stops when a pass is within `tolerance`, when a pass is not
    completed, when the passes no longer fit the model, or after `passes`. result.rows[-1] is the
    best pass (its drive is what to play)."""
    it = Iteration(motion, rig_cfg, calibration, session_dir, passes=passes, mass_kg=mass_kg, log=log,
                   tolerance=tolerance)
    while it.record(run_pass(it.next_drive())):
        pass
    return it.finish()
