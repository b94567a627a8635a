"""What the rig can resolve: the identified plant driven by the actual step staircase (pure).

The compensated drive makes the bed follow the target in the band, but the steps are discrete:
every step rings the table's resonance a little (about step x (2 pi f_n)^2 of acceleration per
step when steps come slowly), and a motion of a few steps has no shape at all. So the planner
predicts the bed motion the identified model gives for the exact staircase (step times of the
schedule, quantisation included) and compares it with the target like for like (PGA through the
same zero-phase low-pass, PGV and PGD raw). Beyond the tolerance the motion is refused, naming the
limit and the predicted figures (the prediction may use half of each tolerance, FidelityLimits);
too few steps of peak displacement is named as such.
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
    """Largest |achieved / target - 1| a trial may have (PGA like for like). The prediction may use
    only `share` of each (the rest is the model's own error: on the simulator's truth a prediction
    is off by up to ~2 % for the fastest pulses on a lightly damped table)."""

    pga: float = 0.03
    pgv: float = 0.02
    pgd: float = 0.02
    share: float = 0.5


@dataclass(frozen=True)
class Achievability:
    """Predicted errors (achieved / target - 1) and the reasons a motion is refused (empty: ok)."""

    pga_error: float
    pgv_error: float
    pgd_error: float
    predicted_pga_mps2: float
    target_pga_mps2: float
    reasons: tuple[str, ...] = field(default_factory=tuple)
    warnings: tuple[str, ...] = field(default_factory=tuple)   # played, but said (bandwidth)

    @property
    def ok(self) -> bool:
        return not self.reasons

    def as_dict(self) -> dict[str, object]:
        return {"pga_error": self.pga_error, "pgv_error": self.pgv_error, "pgd_error": self.pgd_error,
                "predicted_pga_mps2": self.predicted_pga_mps2, "target_pga_mps2": self.target_pga_mps2,
                "lowpass_hz": COMPARE_LOWPASS_HZ, "ok": self.ok, "reasons": list(self.reasons),
                "warnings": list(self.warnings)}


def through_backlash(dirs: np.ndarray, step_m: float, backlash_m: float) -> np.ndarray:
    """Bed-side increments (m) of each motor step through a belt dead band of backlash_m (total):
    the bed moves only once the motor has taken up the gap (a play operator, from a gap taken up
    in the first step's direction)."""
    du = np.asarray(dirs, dtype=float) * step_m
    h = 0.5 * backlash_m
    if h <= 0 or du.size == 0:
        return du
    out = np.empty_like(du)
    m = 0.0
    r = -np.sign(du[0]) * h          # the gap taken up in the first direction: r = m - h sign
    for k, d in enumerate(du.tolist()):
        m += d
        nr = min(max(r, m - h), m + h)
        out[k] = nr - r
        r = nr
    return out


def staircase_response(schedule: StepSchedule, model: PlantModel, *, gamma: float, duration_s: float,
                       tail_s: float = 0.5, dt: float = PREDICT_DT, t_start: float = 0.0
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(t, x, v, a) the model predicts (delay aside) for the schedule's staircase (bed units:
    step_m / gamma per step, through the model's backlash), on a dt grid from t_start (s, the
    schedule's clock). Each grid interval holds the staircase's mean over it, so step timing finer
    than the grid still counts."""
    n = int(math.ceil((duration_s + tail_s) / dt)) + 1
    t = t_start + np.arange(n) * dt
    st = np.asarray(schedule.times_s, dtype=float) - t_start
    du = through_backlash(schedule.dirs, schedule.step_m / gamma, model.backlash_m)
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


def min_peak_steps(limits: FidelityLimits) -> float:
    """Steps of peak displacement needed for PGD within limits.pgd (the peak is resolved to half a
    step, so 0.5 / tolerance: 25 steps for 2 %)."""
    return 0.5 / limits.pgd


def check_achievable(target: Trajectory, schedule: StepSchedule, model: PlantModel, *, gamma: float,
                     lead_s: float, duration_s: float, limits: FidelityLimits | None = None) -> Achievability:
    """Predicted fidelity of `schedule` (the drive's steps; the target starts lead_s after them)."""
    lim = limits or FidelityLimits()
    t, x, v, a = staircase_response(schedule, model, gamma=gamma, duration_s=duration_s)
    rel = t - lead_s
    fs = 1.0 / PREDICT_DT
    want = float(np.max(np.abs(zero_phase_lowpass(target_acceleration_on(rel, target), fs, COMPARE_LOWPASS_HZ))))
    got = float(np.max(np.abs(zero_phase_lowpass(a, fs, COMPARE_LOWPASS_HZ))))
    e_a = got / want - 1.0 if want > 0 else math.inf
    e_v = float(np.max(np.abs(v))) / target.peak_velocity_mps - 1.0 if target.peak_velocity_mps > 0 else math.inf
    e_d = float(np.max(np.abs(x))) / target.peak_displacement_m - 1.0 if target.peak_displacement_m > 0 else math.inf
    step_bed = schedule.step_m / gamma
    reasons = []
    steps = target.peak_displacement_m / step_bed
    need = min_peak_steps(lim)
    if steps < need:
        reasons.append(f"resolution: the peak displacement {target.peak_displacement_m * 1e6:.0f} um is only "
                       f"{steps:.1f} steps of {step_bed * 1e6:.1f} um (at least {need:.0f} are needed for "
                       f"PGD within {lim.pgd:.0%}: a peak is resolved to half a step)")
    bad = [f"{name} {err:+.1%} (allowed +/-{tol * lim.share:.1%} of the +/-{tol:.0%} tolerance)" for name, err, tol in
           (("PGA", e_a, lim.pga), ("PGV", e_v, lim.pgv), ("PGD", e_d, lim.pgd)) if not abs(err) <= tol * lim.share]
    if bad:
        reasons.append(f"fidelity: the identified table ({model.natural_freq_hz:.1f} Hz, damping "
                       f"{model.damping_ratio:.3f}) is predicted to miss the target through its "
                       f"{step_bed * 1e6:.1f} um steps: " + ", ".join(bad) + "; each step rings the table: a larger PGA hides it better")
    return Achievability(e_a, e_v, e_d, got, want, tuple(reasons), bandwidth_warnings(target, model))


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
