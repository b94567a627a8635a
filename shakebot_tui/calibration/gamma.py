"""Velocity factor gamma: random half-cosine moves (amplitudes and durations a setting), desired vs
tag-measured displacement.

Each move i commands the desired displacement D_i (motion.pulses.half_cosine, stepped by
motion.stepgen with the command factor g0, default 1); the tags measure the achieved displacement
D'_i = sigma x (raw tag reading after - before), with the bed at rest both times. The gain k of
D' = k D follows by least squares (Moore-Penrose) with MAD outlier rejection, and the planner's
command factor is gamma = g0 / k (stepgen's ``gamma``: commanded = gamma x desired), so that the
achieved displacement equals the desired one. Before every move a short take-up move in the same
direction removes the belt's backlash from the measurement.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np

from drivers.rigconfig import Mechanics
from drivers.rigtypes import Rig
from shakebot_tui.calibration.errors import CalibrationError
from shakebot_tui.calibration.fit import fit_scale
from shakebot_tui.calibration.homing import home
from shakebot_tui.calibration.moves import move_to, run_trajectory, settle
from shakebot_tui.calibration.record import GAMMA_TOLERANCE_M, Fit, IntrinsicsFit
from shakebot_tui.calibration.tagview import TagView
from shakebot_tui.motion.pulses import half_cosine
from shakebot_tui.perception.intrinsics import CameraIntrinsics

Progress = Callable[[float, str], None]

MIN_SAMPLES = 5
TAKE_UP_M = 0.002
SPEED_FRACTION = 0.8      # moves stay below this fraction of the rig's velocity/acceleration limits


@dataclass(frozen=True, eq=False)
class GammaResult:
    gamma: float                                   # planner command factor
    gain: float                                    # k: achieved / desired at command factor g0
    command_gamma: float                           # g0 used during the moves
    desired_m: np.ndarray = field(repr=False)      # D_i (quantised to whole steps), m
    achieved_m: np.ndarray = field(repr=False)     # D'_i from the tags (sigma applied), m
    residuals_m: np.ndarray = field(repr=False)    # D'_i - k D_i, m
    kept: np.ndarray = field(repr=False)
    durations_s: np.ndarray = field(repr=False)
    step_m: float
    sigma: float
    tolerance_m: float = GAMMA_TOLERANCE_M
    tags: tuple[int, ...] = ()                     # the tags the readings used (the reference's)

    @property
    def samples(self) -> int:
        return int(np.count_nonzero(self.kept))

    @property
    def rejected(self) -> int:
        return int(np.count_nonzero(np.isfinite(self.achieved_m))) - self.samples

    @property
    def rms_m(self) -> float:
        r = self.residuals_m[self.kept]
        return float(np.sqrt(np.mean(r * r)))

    def fit(self) -> Fit:
        return Fit(value=self.gamma, residuals=tuple(float(r) for r in self.residuals_m[self.kept]),
                   samples=self.samples, tolerance_m=self.tolerance_m, rejected=self.rejected,
                   inputs={"step_m": self.step_m, "sigma": self.sigma, "gain_k": self.gain,
                           "command_gamma": self.command_gamma, "tags_used": list(self.tags),
                           "desired_m": [float(v) for v in self.desired_m],
                           "durations_s": [float(v) for v in self.durations_s],
                           "method": "D' = k D least squares (half-cosine moves), gamma = command_gamma / k"})


def gamma_from_measurements(desired_m: np.ndarray, achieved_m: np.ndarray, *, step_m: float, sigma: float,
                            command_gamma: float = 1.0, durations_s: np.ndarray | None = None,
                            min_samples: int = MIN_SAMPLES, tolerance_m: float = GAMMA_TOLERANCE_M,
                            noise_floor_m: float = 2e-5) -> GammaResult:
    """The fit alone (pure)."""
    D = np.asarray(desired_m, float)
    Dp = np.asarray(achieved_m, float)
    f = fit_scale(D, Dp, min_samples=min_samples, noise_floor=noise_floor_m, what="gamma")
    if f.value <= 0:
        raise CalibrationError(f"gamma: the bed moved opposite to the command (gain {f.value:.4f}): "
                               f"check the direction wiring (stepper.invert_dir)")
    return GammaResult(gamma=command_gamma / f.value, gain=f.value, command_gamma=command_gamma, desired_m=D,
                       achieved_m=Dp, residuals_m=f.residuals, kept=f.kept,
                       durations_s=np.asarray(durations_s if durations_s is not None else np.full(D.size, np.nan)),
                       step_m=step_m, sigma=sigma, tolerance_m=tolerance_m)


def min_duration_s(amplitude_m: float, v_max: float, a_max: float) -> float:
    """Shortest half-cosine duration for amplitude A within v_max (pi A / 2T) and a_max (pi^2 A / 2T^2)."""
    A = abs(amplitude_m)
    return max(math.pi * A / (2.0 * v_max), math.sqrt(math.pi ** 2 * A / (2.0 * a_max)))


def _move_travel(mech: Mechanics, amplitudes_m: tuple[float, float], durations_s: tuple[float, float]
                 ) -> tuple[float, float]:
    """The travel (lo, hi), m, the moves may use (inside the switches' margins); ValueError when
    the amplitude (m) or duration (s) ranges do not fit."""
    a_lo, a_hi = amplitudes_m
    t_lo, t_hi = durations_s
    lo = mech.travel_margin_m
    hi = mech.travel_between_switches_m - mech.travel_margin_m
    if not (0.001 <= a_lo <= a_hi <= hi - lo - 2 * TAKE_UP_M):
        raise ValueError(f"amplitudes_m = {amplitudes_m}: need 0.001 <= lo <= hi <= {hi - lo - 2 * TAKE_UP_M:.3f} m")
    if not (0.05 <= t_lo <= t_hi <= 20.0):
        raise ValueError(f"durations_s = {durations_s}: need 0.05 <= lo <= hi <= 20 s")
    return lo, hi


@dataclass(frozen=True)
class _Move:
    """One random half-cosine move: from start_m (m, the bed's position) by sign x amplitude_m."""

    start_m: float
    sign: int
    amplitude_m: float
    duration_s: float


def _next_move(rig: Rig, rng: np.random.Generator, step_m: float, travel: tuple[float, float],
               amplitudes_m: tuple[float, float], durations_s: tuple[float, float],
               stop_event: threading.Event | None) -> _Move:
    """A random move that fits the travel from where the bed is (after going back to the centre
    when it fits in neither direction), no faster than SPEED_FRACTION of the rig's limits."""
    lo, hi = travel
    mech = rig.config.mechanics
    A = float(rng.uniform(*amplitudes_m))
    x = rig.steps.position_steps() * step_m
    dirs = [s for s in (+1, -1) if lo <= x + s * (TAKE_UP_M + A) <= hi]
    if not dirs:
        move_to(rig, 0.5 * (lo + hi), step_m, stop_event=stop_event, what="gamma")
        x = rig.steps.position_steps() * step_m
        dirs = [s for s in (+1, -1) if lo <= x + s * (TAKE_UP_M + A) <= hi]
    sgn = int(rng.choice(dirs))
    v_max = SPEED_FRACTION * mech.max_velocity_mps
    a_max = SPEED_FRACTION * mech.max_acceleration_for(0.0)
    T = max(float(rng.uniform(*durations_s)), min_duration_s(A, v_max, a_max))
    return _Move(x, sgn, A, T)


def _measure_move(rig: Rig, view: TagView, move: _Move, *, step_m: float, sigma: float,
                  command_gamma: float, settle_s: float, stop_event: threading.Event | None
                  ) -> tuple[float, float]:
    """Take up the backlash, run the move and read the tags at rest before and after it.
    Returns (desired D, achieved D' = sigma x tag change, NaN when a tag read failed), m."""
    sgn, A = move.sign, move.amplitude_m
    move_to(rig, move.start_m + sgn * TAKE_UP_M, step_m, stop_event=stop_event, what="gamma take-up")
    settle(rig, settle_s, stop_event)
    before = view.read()
    n = run_trajectory(rig, half_cosine(sgn * A, move.duration_s), step_m, gamma=command_gamma,
                       stop_event=stop_event, what="gamma move")
    settle(rig, settle_s, stop_event)
    after = view.read()
    achieved = np.nan if before is None or after is None else sigma * (after.value - before.value)
    return n * step_m / command_gamma, achieved


def calibrate_gamma(rig: Rig, *, step_m: float, sigma: float | None = None, samples: int = 8,
                    amplitudes_m: tuple[float, float] = (0.03, 0.15), durations_s: tuple[float, float] = (0.4, 1.2),
                    intrinsics: CameraIntrinsics | IntrinsicsFit | None = None, seed: int | None = None,
                    command_gamma: float = 1.0, home_first: bool = True, settle_s: float = 0.3, frames: int = 4,
                    min_samples: int = MIN_SAMPLES, tolerance_m: float = GAMMA_TOLERANCE_M,
                    refine: str = "edges", progress: Progress | None = None,
                    stop_event: threading.Event | None = None) -> GammaResult:
    """Measure gamma on the rig with the calibrated step_m (m) and sigma (both required: gamma is
    the ratio of tag-measured to commanded displacement, so it needs the tag scale)."""
    if sigma is None:
        raise CalibrationError("gamma: needs the calibrated perception scale sigma (run the sigma "
                               "calibration first, or pass the current record's sigma)")
    if samples < min_samples:
        raise CalibrationError(f"gamma: {samples} moves requested, at least {min_samples} are needed")
    lo, hi = _move_travel(rig.config.mechanics, amplitudes_m, durations_s)
    progress = progress or (lambda f, m: None)
    view = TagView(rig, intrinsics, frames=frames, stop_event=stop_event, refine=refine)
    rng = np.random.default_rng(seed)
    desired, achieved, durs = [], [], []
    try:
        if home_first:
            home(rig, step_m=step_m, progress=lambda f, m: progress(0.1 * f, m), stop_event=stop_event)
        move_to(rig, 0.5 * (lo + hi), step_m, stop_event=stop_event, what="gamma")
        settle(rig, settle_s, stop_event)
        view.set_reference()
        for i in range(samples):
            mv = _next_move(rig, rng, step_m, (lo, hi), amplitudes_m, durations_s, stop_event)
            d, d_achieved = _measure_move(rig, view, mv, step_m=step_m, sigma=sigma, command_gamma=command_gamma,
                                          settle_s=settle_s, stop_event=stop_event)
            desired.append(d)
            achieved.append(d_achieved)
            durs.append(mv.duration_s)
            progress(0.1 + 0.85 * (i + 1) / samples, f"gamma: move {i + 1}/{samples}: "
                     f"{mv.sign * mv.amplitude_m * 1e3:+.1f} mm in {mv.duration_s:.2f} s")
    except BaseException:
        rig.steps.stop()
        raise
    if not np.isfinite(achieved).any():
        raise CalibrationError("gamma: the camera saw no tag before/after any move; nothing saved")
    res = gamma_from_measurements(np.array(desired), np.array(achieved), step_m=step_m, sigma=sigma,
                                  command_gamma=command_gamma, durations_s=np.array(durs),
                                  min_samples=min_samples, tolerance_m=tolerance_m)
    res = replace(res, tags=view.tags_used)
    res.fit().check("gamma", (0.5, 2.0))
    progress(1.0, f"gamma = {res.gamma:.5f} (gain {res.gain:.5f}, RMS {res.rms_m * 1e6:.1f} um over "
                  f"{res.samples} moves)")
    return res
