"""Refit the identified plant to motions the table has played (pure): the drive iteration's
model update.

Each played pass is evidence of the plant: the exact staircase its steps made (input) and the
accelerometer's bed-axis acceleration (output), on one clock. The model's resonance, damping,
lag, delay and gain are fitted to all passes at once (each pass weighs the same), starting from
the current model; the belt's dead band is kept (the identification sweep's small strokes
measure it far better than a pulse does). The next pass is the target compensated through the
refitted model, so the drive stays a clean inverse of the target: an error-driven correction of
the drive itself would integrate the accelerometer's noise and bias into millimetres of
displacement, move steps into the quiet ends of the motion, and make each of them ring the table.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy import optimize

from shakebot_tui.calibration.errors import CalibrationError
from shakebot_tui.calibration.plant_fit import MAX_RESIDUAL
from shakebot_tui.motion.achievable import staircase_response
from shakebot_tui.motion.dynamics import PlantModel
from shakebot_tui.motion.stepgen import StepSchedule

LOWER = (5.0, 0.005, 0.0, -0.02, 0.2)      # resonance Hz, damping, lag s, delay s, gain
UPPER = (150.0, 2.0, 0.05, 0.05, 5.0)
SCALE = (1.0, 0.01, 0.001, 0.001, 0.01)


@dataclass(frozen=True)
class PassRecord:
    """One played motion: its steps (times_s on the measurement's clock, dirs +-1, bed_step_m =
    the bed's travel per step) and the bed-axis acceleration a_mps2 at t_s (same clock)."""

    times_s: np.ndarray
    dirs: np.ndarray
    bed_step_m: float
    t_s: np.ndarray
    a_mps2: np.ndarray

    def usable(self) -> "PassRecord":
        """The record without samples that are not finite; ValueError when fewer than 16 remain."""
        keep = np.isfinite(self.a_mps2) & np.isfinite(self.t_s)
        if keep.sum() < 16 or len(self.times_s) == 0:
            raise ValueError("a pass needs steps and at least 16 accelerometer samples")
        return PassRecord(np.asarray(self.times_s, dtype=float), np.asarray(self.dirs, dtype=np.int8),
                          float(self.bed_step_m), np.asarray(self.t_s, dtype=float)[keep],
                          np.asarray(self.a_mps2, dtype=float)[keep])


def _predicted(p: np.ndarray, rec: PassRecord, backlash_m: float) -> np.ndarray:
    """The model p's bed acceleration at rec.t_s (mean removed) for rec's staircase."""
    m = PlantModel(float(p[0]), float(p[1]), float(p[2]), float(p[3]), float(p[4]), backlash_m=backlash_m)
    t0 = float(rec.t_s[0])
    sched = StepSchedule(rec.times_s - t0, rec.dirs, rec.bed_step_m)
    span = float(rec.t_s[-1] - t0)
    tg, _, _, a = staircase_response(sched, m, gamma=1.0, duration_s=span + 0.05, tail_s=0.0)
    out: np.ndarray = m.gain * np.interp(rec.t_s - t0 - m.delay_s, tg, a)
    return out - float(np.mean(out))


def refit_plant(model: PlantModel, passes: Sequence[PassRecord], *, max_residual: float = MAX_RESIDUAL
                ) -> PlantModel:
    """`model` with resonance, damping, lag, delay and gain refitted to the passes (module doc);
    its residual is the joint relative RMS misfit. CalibrationError when that exceeds
    max_residual (the table does not behave like the model: nothing to correct the drive by)."""
    recs = [r.usable() for r in passes]
    if not recs:
        raise ValueError("refit_plant needs at least one pass")
    ys = [r.a_mps2 - float(np.mean(r.a_mps2)) for r in recs]
    norms = [max(float(np.sqrt(np.mean(y * y))), 1e-12) * np.sqrt(y.size) for y in ys]
    b = model.backlash_m

    def misfit(p: np.ndarray) -> np.ndarray:
        return np.concatenate([(_predicted(p, r, b) - y) / n for r, y, n in zip(recs, ys, norms)])

    lo, hi = np.array(LOWER), np.array(UPPER)
    p0 = np.clip([model.natural_freq_hz, model.damping_ratio, model.lag_s, model.delay_s, model.gain],
                 lo + 1e-9, hi - 1e-9)
    sol = optimize.least_squares(misfit, p0, bounds=(lo, hi), x_scale=SCALE, diff_step=[1e-3] * 5, max_nfev=200)
    resid = float(np.sqrt(np.sum(sol.fun ** 2) / len(recs)))
    if not resid <= max_residual:
        raise CalibrationError(f"drive iteration: the table's answer to the passes misses the identified model by "
                               f"{resid:.0%} RMS (at most {max_residual:.0%}): re-identify the plant "
                               f"(`shakebot calibrate identify`) before iterating")
    p = sol.x
    return PlantModel(float(p[0]), float(p[1]), float(p[2]), float(p[3]), float(p[4]), backlash_m=b,
                      band_hz=model.band_hz, coherence=model.coherence, coherence_min=model.coherence_min,
                      residual=resid, samples=model.samples,
                      method=f"refitted to {len(recs)} played pass(es)", extra=dict(model.extra))
