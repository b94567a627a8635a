"""Perception scale sigma: random still bed positions, each measured by the step count
(d = steps x step_m) and by the tags (raw tag displacement r at the nominal tag size).

Convention (shared with perception.displacement.DisplacementEstimator): true displacement =
sigma x raw tag displacement, i.e. D = sigma d with D the true (step) displacement and d the tag
one. The overdetermined system r_i = k d_i + c (c absorbs the tag reference's own error) is solved
by least squares (Moore-Penrose) with MAD outlier rejection; sigma = 1 / k. Every position is
approached from the left (moving +x) so the belt's backlash is the same at all of them.
Residuals are reported in true metres: sigma r_i - d_i - sigma c.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np

from drivers.rigconfig import Mechanics
from drivers.rigtypes import Rig
from shakebot_tui.calibration.errors import CalibrationError
from shakebot_tui.calibration.fit import fit_scale
from shakebot_tui.calibration.homing import home
from shakebot_tui.calibration.moves import move_to, settle
from shakebot_tui.calibration.record import SIGMA_TOLERANCE_M, Fit, IntrinsicsFit
from shakebot_tui.calibration.tagview import TagReading, TagView
from shakebot_tui.perception.intrinsics import CameraIntrinsics
from shakebot_tui.perception.sharpness import Focus

Progress = Callable[[float, str], None]

MIN_SAMPLES = 6
APPROACH_M = 0.003       # every position is reached by a final +x move of this length
STILL_SPREAD_M = 5e-5    # a still bed's frames agree within this (std of the raw tag displacement)
RETAKES = 3              # readings retaken at one position while its frames disagree
RETAKE_WAIT_S = 0.15     # settle this much longer before a retake


@dataclass(frozen=True, eq=False)
class SigmaResult:
    sigma: float
    step_m: float                       # step size the step displacements used
    steps_disp_m: np.ndarray = field(repr=False)   # d_i (true, from the steps), m
    tag_disp_m: np.ndarray = field(repr=False)     # r_i (raw tags), m (NaN: no tag seen)
    residuals_m: np.ndarray = field(repr=False)    # sigma r_i - d_i - sigma c, m (every sample)
    kept: np.ndarray = field(repr=False)
    offset_m: float                     # fitted tag offset c (reference error), m
    positions_m: np.ndarray = field(repr=False)    # bed positions visited, m
    tolerance_m: float = SIGMA_TOLERANCE_M
    times_s: np.ndarray | None = field(default=None, repr=False)  # clock time of each reading
    ref_time_s: float | None = None     # clock time of the reference reading
    retakes: int = 0                    # readings retaken because their frames disagreed
    tags: tuple[int, ...] = ()          # the tags the readings used (the reference's)
    focus: Focus | None = None          # the tags' edge blur at the reference

    @property
    def samples(self) -> int:
        return int(np.count_nonzero(self.kept))

    @property
    def rejected(self) -> int:
        return int(np.count_nonzero(np.isfinite(self.tag_disp_m))) - self.samples

    @property
    def rms_m(self) -> float:
        r = self.residuals_m[self.kept]
        return float(np.sqrt(np.mean(r * r)))

    def fit(self) -> Fit:
        return Fit(value=self.sigma, residuals=tuple(float(r) for r in self.residuals_m[self.kept]),
                   samples=self.samples, tolerance_m=self.tolerance_m, rejected=self.rejected,
                   inputs={"step_m": self.step_m, "positions_m": [float(p) for p in self.positions_m],
                           "retakes": self.retakes, "tags_used": list(self.tags),
                           **({} if self.focus is None else {"blur_px": self.focus.blur_px,
                                                             "tag_side_px": self.focus.side_px}),
                           "method": "D = sigma d, least squares with offset, MAD outlier rejection"})


def sigma_from_measurements(steps_disp_m: np.ndarray, tag_disp_m: np.ndarray, *, step_m: float,
                            positions_m: np.ndarray | None = None, min_samples: int = MIN_SAMPLES,
                            tolerance_m: float = SIGMA_TOLERANCE_M, noise_floor_m: float = 2e-5) -> SigmaResult:
    """The fit alone (pure): sigma from step and raw tag displacements of the same positions."""
    d = np.asarray(steps_disp_m, float)
    r = np.asarray(tag_disp_m, float)
    f = fit_scale(d, r, min_samples=min_samples, intercept=True, noise_floor=noise_floor_m, what="sigma")
    if f.value <= 0:
        raise CalibrationError(f"sigma: the tags move opposite to the bed (slope {f.value:.4f}): the camera "
                               f"or the tags are mounted reversed")
    sigma = 1.0 / f.value
    res = SigmaResult(sigma=sigma, step_m=step_m, steps_disp_m=d, tag_disp_m=r, residuals_m=sigma * f.residuals,
                      kept=f.kept, offset_m=f.offset, tolerance_m=tolerance_m,
                      positions_m=np.asarray(positions_m if positions_m is not None else d, float))
    return res


def steady_reading(read: Callable[[], TagReading | None], wait: Callable[[], None], *,
                   spread_m: float = STILL_SPREAD_M, retakes: int = RETAKES) -> tuple[TagReading | None, int]:
    """A reading of a still bed: read() again (after wait()) while its frames disagree by more than
    spread_m (the bed still rings or creeps: a busy host can leave the settle short), at most
    `retakes` times. Returns (the reading, how many retakes it took); the last one when none
    agreed (the outlier rejection then judges it), None when no tag was seen."""
    reading = read()
    tries = 0
    while reading is not None and reading.spread > spread_m and tries < retakes:
        wait()
        tries += 1
        reading = read()
    return reading, tries


def random_positions(n: int, lo_m: float, hi_m: float, rng: np.random.Generator) -> np.ndarray:
    """n positions spread over [lo, hi]: one uniform draw in each of n equal bins, shuffled
    (random, yet covering the whole travel so the fit is well conditioned)."""
    edges = np.linspace(lo_m, hi_m, n + 1)
    p = rng.uniform(edges[:-1], edges[1:])
    rng.shuffle(p)
    return p


def _usable_travel(mech: Mechanics, margin_m: float | None) -> tuple[float, float]:
    """The travel (lo, hi), m, the positions may use: inside the margin from each switch (default
    the rig's travel margin), leaving the approach move below the lowest."""
    margin = mech.travel_margin_m if margin_m is None else margin_m
    lo = margin + APPROACH_M
    hi = mech.travel_between_switches_m - margin
    if hi - lo < 0.02:
        raise CalibrationError(f"sigma: usable travel {lo:.3f}..{hi:.3f} m is too short")
    return lo, hi


def _approach(rig: Rig, x: float, step_m: float, settle_s: float, stop_event: threading.Event | None) -> int:
    """Go to x (m) with a final +x move of APPROACH_M (same backlash everywhere), let the bed
    settle; returns the step position reached."""
    move_to(rig, x - APPROACH_M, step_m, stop_event=stop_event, what="sigma")
    n = move_to(rig, x, step_m, stop_event=stop_event, what="sigma")
    settle(rig, settle_s, stop_event)
    return n


def _check_sigma(res: SigmaResult, intrinsics_given: bool) -> None:
    """CalibrationError when the fit is out of range or too noisy (hinting at the intrinsics when
    they are nominal)."""
    try:
        res.fit().check("sigma", (0.5, 2.0))
    except CalibrationError as exc:
        raise _hinted(exc, intrinsics_given) from None


def _hinted(exc: CalibrationError, intrinsics_given: bool) -> CalibrationError:
    """The error, with the hint that nominal intrinsics (distortion unmodelled) are the likely cause."""
    if intrinsics_given:
        return exc
    return CalibrationError(f"{exc} (the camera intrinsics are nominal: calibrate them first)")


def calibrate_sigma(rig: Rig, *, step_m: float, samples: int = 10,
                    intrinsics: CameraIntrinsics | IntrinsicsFit | None = None, seed: int | None = None,
                    home_first: bool = True, settle_s: float = 0.25, frames: int = 4,
                    min_samples: int = MIN_SAMPLES, tolerance_m: float = SIGMA_TOLERANCE_M,
                    margin_m: float | None = None, refine: str = "edges", progress: Progress | None = None,
                    stop_event: threading.Event | None = None) -> SigmaResult:
    """Measure sigma on the rig. step_m: the calibrated step size (m); samples: bed positions
    (besides the reference); home_first: home before starting (else the rig must be homed);
    refine: the tag corner refinement, which must match the one perception uses in trials (the
    refinement's sub-pixel bias is part of the scale that sigma calibrates)."""
    if samples < min_samples:
        raise CalibrationError(f"sigma: {samples} samples requested, at least {min_samples} are needed")
    progress = progress or (lambda f, m: None)
    lo, hi = _usable_travel(rig.config.mechanics, margin_m)
    view = TagView(rig, intrinsics, frames=frames, stop_event=stop_event, refine=refine)
    try:
        if home_first:
            home(rig, step_m=step_m, progress=lambda f, m: progress(0.1 * f, m), stop_event=stop_event)
        rng = np.random.default_rng(seed)
        targets = random_positions(samples, lo + APPROACH_M, hi, rng)
        progress(0.1, "sigma: reference position")
        n_ref = _approach(rig, lo, step_m, settle_s, stop_event)
        t_ref = rig.clock.now()
        view.set_reference()
        d, r, ts = [], [], []
        retakes = 0
        for i, x in enumerate(targets):
            n = _approach(rig, float(x), step_m, settle_s, stop_event)
            starts: list[float] = []            # when each reading began (the kept one is the last)

            def read() -> TagReading | None:
                starts.append(rig.clock.now())
                return view.read()
            reading, tries = steady_reading(read, lambda: settle(rig, RETAKE_WAIT_S, stop_event))
            ts.append(starts[-1])
            retakes += tries
            d.append((n - n_ref) * step_m)
            r.append(np.nan if reading is None else reading.value)
            progress(0.1 + 0.85 * (i + 1) / samples,
                     f"sigma: position {i + 1}/{samples} at {x * 1e3:.1f} mm"
                     + ("" if reading is not None else " (no tag seen)")
                     + (f" (retaken {tries}x: the frames disagreed, the bed was not yet still)" if tries else ""))
        rig.steps.stop()
    except BaseException:
        rig.steps.stop()
        raise
    if not np.isfinite(r).any():
        raise CalibrationError("sigma: the camera saw no tag at any position; nothing saved")
    try:
        res = sigma_from_measurements(np.array(d), np.array(r), step_m=step_m, positions_m=targets,
                                      min_samples=min_samples, tolerance_m=tolerance_m)
    except CalibrationError as exc:
        raise _hinted(exc, intrinsics is not None) from None
    res = replace(res, times_s=np.array(ts), ref_time_s=t_ref, retakes=retakes, tags=view.tags_used,
                  focus=view.focus)
    _check_sigma(res, intrinsics is not None)
    progress(1.0, f"sigma = {res.sigma:.5f} (RMS {res.rms_m * 1e6:.1f} um over {res.samples} positions)")
    return res
