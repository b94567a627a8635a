"""What the rig will deliver: the identified plant driven by the actual step staircase (pure).

The compensated drive makes the bed follow the target in the band, but the steps are discrete:
every step rings the table's resonance a little (about step x (2 pi f_n)^2 of acceleration per
step when steps come slowly), and a motion of a few steps has little shape. So the planner
predicts the bed motion the identified model gives for the exact staircase (step times of the
schedule, quantisation included) and compares it with the target like for like (PGA and the RMS
error through the same zero-phase 25 Hz low-pass the run-quality report uses, PGV and PGD raw).

A prediction beyond the tolerance (FidelityLimits) is a *miss*: it is shown, recorded, and the
operator decides (motion.plan: the engine plays it once accepted). Nothing here refuses: what the
rig physically cannot do is the envelope's (motion.envelope).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import signal

from shakebot_tui.motion.dynamics import (
    COMPARE_LOWPASS_HZ, PlantModel, discrete_filter, target_acceleration_on, zero_phase_lowpass,
)
from shakebot_tui.motion.stepgen import StepSchedule
from shakebot_tui.motion.trajectory import Trajectory

PREDICT_DT = 2.5e-4      # s


@dataclass(frozen=True)
class FidelityLimits:
    """The tolerance a trial is judged by: largest |achieved / target - 1| of PGA (like for like,
    25 Hz), PGV and PGD. A prediction beyond it is a miss the operator must accept."""

    pga: float = 0.03
    pgv: float = 0.02
    pgd: float = 0.02


@dataclass(frozen=True)
class Achievability:
    """Predicted errors (achieved / target - 1; rms_error: RMS of the acceleration error over the
    target's RMS, both through the 25 Hz low-pass), the tolerance they were judged by, and what
    was found: misses (predicted beyond the tolerance, one line per figure) and warnings (said,
    never a reason to stop: content beyond the compensated band)."""

    pga_error: float
    pgv_error: float
    pgd_error: float
    rms_error: float
    predicted_pga_mps2: float
    target_pga_mps2: float
    limits: FidelityLimits = field(default_factory=FidelityLimits)
    misses: tuple[str, ...] = field(default_factory=tuple)
    warnings: tuple[str, ...] = field(default_factory=tuple)
    peak_steps: float = math.inf      # the target's peak displacement in bed-side steps

    @property
    def within(self) -> bool:
        """Every predicted figure within the tolerance."""
        return not self.misses

    def figures(self) -> str:
        """'PGA +0.4 %, PGV +0.1 %, PGD -0.0 %, RMS 3.1 %' (the predicted errors)."""
        return (f"PGA {self.pga_error:+.1%}, PGV {self.pgv_error:+.1%}, PGD {self.pgd_error:+.1%}, "
                f"RMS {self.rms_error:.1%}")

    def as_row(self) -> dict[str, float]:
        """The trial row's predicted_* cells."""
        return {"predicted_pga_error": self.pga_error, "predicted_pgv_error": self.pgv_error,
                "predicted_pgd_error": self.pgd_error, "predicted_rms_error": self.rms_error}

    def as_dict(self) -> dict[str, object]:
        return {"pga_error": self.pga_error, "pgv_error": self.pgv_error, "pgd_error": self.pgd_error,
                "rms_error": self.rms_error,
                "predicted_pga_mps2": self.predicted_pga_mps2, "target_pga_mps2": self.target_pga_mps2,
                "lowpass_hz": COMPARE_LOWPASS_HZ, "within": self.within,
                "tolerance": {"pga": self.limits.pga, "pgv": self.limits.pgv, "pgd": self.limits.pgd},
                "misses": list(self.misses), "warnings": list(self.warnings)}


def through_backlash(dirs: np.ndarray, step_m: float, backlash_m: float, first_dir: int = 0) -> np.ndarray:
    """Bed-side increments (m) of each motor step through a belt dead band of backlash_m (total):
    the bed moves only once the motor has taken up the gap (a play operator, from a gap taken up
    in first_dir, +1 / -1: the engine's approach to the start; 0: the first step's direction)."""
    du = np.asarray(dirs, dtype=float) * step_m
    h = 0.5 * backlash_m
    if h <= 0 or du.size == 0:
        return du
    out = np.empty_like(du)
    m = 0.0
    r = -(first_dir or np.sign(du[0])) * h   # the gap taken up in that direction: r = m - h sign
    for k, d in enumerate(du.tolist()):
        m += d
        nr = min(max(r, m - h), m + h)
        out[k] = nr - r
        r = nr
    return out


def staircase_response(schedule: StepSchedule, model: PlantModel, *, gamma: float, duration_s: float,
                       tail_s: float = 0.5, dt: float = PREDICT_DT, t_start: float = 0.0, first_dir: int = 0
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(t, x, v, a) the model predicts (delay aside) for the schedule's staircase (bed units:
    step_m / gamma per step, through the model's backlash with the gap taken up in first_dir), on
    a dt grid from t_start (s, the schedule's clock). Each grid interval holds the staircase's
    mean over it, so step timing finer than the grid still counts."""
    n = int(math.ceil((duration_s + tail_s) / dt)) + 1
    t = t_start + np.arange(n) * dt
    st = np.asarray(schedule.times_s, dtype=float) - t_start
    du = through_backlash(schedule.dirs, schedule.step_m / gamma, model.backlash_m, first_dir)
    rel = np.clip(st / dt, 0.0, n - 1.0)
    j = np.minimum(np.floor(rel).astype(np.int64), n - 1)
    frac = np.clip((j + 1) - rel, 0.0, 1.0)
    inc = np.bincount(j, weights=du * frac, minlength=n)
    full = np.bincount(j, weights=du, minlength=n)
    u = np.concatenate([[0.0], np.cumsum(full)[:-1]]) + inc
    b, a = discrete_filter(model, dt)
    x = signal.lfilter(b, a, u)
    v = np.gradient(x, dt)
    return t, x, v, np.gradient(v, dt)


def check_achievable(target: Trajectory, schedule: StepSchedule, model: PlantModel, *, gamma: float,
                     lead_s: float, duration_s: float, limits: FidelityLimits | None = None,
                     first_dir: int = 0) -> Achievability:
    """Predicted fidelity of `schedule` (the drive's steps; the target starts lead_s after them;
    first_dir: the direction the belt's gap was taken up in before it, 0: its first step's)."""
    lim = limits or FidelityLimits()
    t, x, v, a = staircase_response(schedule, model, gamma=gamma, duration_s=duration_s, first_dir=first_dir)
    rel = t - lead_s
    fs = 1.0 / PREDICT_DT
    want_a = zero_phase_lowpass(target_acceleration_on(rel, target), fs, COMPARE_LOWPASS_HZ)
    got_a = zero_phase_lowpass(a, fs, COMPARE_LOWPASS_HZ)
    want, got = float(np.max(np.abs(want_a))), float(np.max(np.abs(got_a)))
    e_a = got / want - 1.0 if want > 0 else math.inf
    e_v = float(np.max(np.abs(v))) / target.peak_velocity_mps - 1.0 if target.peak_velocity_mps > 0 else math.inf
    e_d = float(np.max(np.abs(x))) / target.peak_displacement_m - 1.0 if target.peak_displacement_m > 0 else math.inf
    during = (rel >= 0.0) & (rel <= target.duration_s)
    ref = float(np.sqrt(np.mean(want_a[during] ** 2))) if during.any() else 0.0
    e_rms = float(np.sqrt(np.mean((got_a[during] - want_a[during]) ** 2))) / ref if ref > 0 else math.inf
    step_bed = schedule.step_m / gamma
    steps = target.peak_displacement_m / step_bed
    misses = tuple(f"{name} {err:+.1%} (tolerance +/-{tol:.0%})" for name, err, tol in
                   (("PGA", e_a, lim.pga), ("PGV", e_v, lim.pgv), ("PGD", e_d, lim.pgd)) if not abs(err) <= tol)
    return Achievability(e_a, e_v, e_d, e_rms, got, want, lim, misses, bandwidth_warnings(target, model), steps)


def miss_text(ach: Achievability, model: PlantModel, step_bed_m: float) -> str:
    """The predicted miss in words: which figures, through which table and steps, and why."""
    cause = (f"its peak displacement is only {ach.peak_steps:.1f} steps of {step_bed_m * 1e6:.1f} um"
             if ach.peak_steps < 25 else f"each of its {step_bed_m * 1e6:.1f} um steps rings the table")
    return (f"predicted to miss: {', '.join(ach.misses)} through the identified table "
            f"({model.natural_freq_hz:.1f} Hz, damping {model.damping_ratio:.3f}): {cause}")


def bandwidth_warnings(target: Trajectory, model: PlantModel, *, pass_hz: float = 30.0,
                       share: float = 0.05) -> tuple[str, ...]:
    """A warning when more than `share` of the target's acceleration energy lies beyond what is
    compensated (pass_hz, or the identified band if narrower): e.g. a record time-scaled so far
    that its content moved up there (processing `--lowpass` raised above the default 20 Hz)."""
    a = np.asarray(target.a, dtype=float)
    if a.size < 8 or not np.any(a):
        return ()
    spec = np.abs(np.fft.rfft(a)) ** 2
    f = np.fft.rfftfreq(a.size, target.dt)
    edge = min(pass_hz, model.band_hz[1])
    high = float(spec[f > edge].sum() / spec.sum())
    if high <= share:
        return ()
    advice = ("lower the record's --lowpass or use a larger time scale" if target.kind == "record"
              else "a longer PGV/PGA keeps the motion inside it")
    return (f"bandwidth: {high:.0%} of the motion's acceleration energy lies above {edge:.0f} Hz, beyond "
            f"the compensated band; the bed will not follow that part ({advice})",)
