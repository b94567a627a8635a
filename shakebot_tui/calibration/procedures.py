"""The calibration sequence: intrinsics -> homing + steps -> sigma -> gamma -> identify (the
plant's dynamics), into one record.

``run_calibration(rig, "all" | "intrinsics" | "steps" | "sigma" | "gamma" | "identify", ...)`` runs
the asked procedures ("all" skips identify, with a message, on a rig without an accelerometer);
values it does not measure are carried over from the rig's latest record (or the nominal values).
The record is saved only when every procedure succeeded and it passes its tolerance checks (else
CalibrationError and nothing is written), with one exception: an identification that fails for
a measurement reason after other procedures ran does not throw their results away; the record is
saved with the plant marked unidentified and why (a warning says so).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable, Sequence

from drivers.rigtypes import Rig
from drivers.validate import ConfigError
from shakebot_tui.calibration.crosscheck import camera_travel
from shakebot_tui.calibration.errors import CalibrationError
from shakebot_tui.calibration.gamma import GammaResult, calibrate_gamma
from shakebot_tui.calibration.homing import measure_travel
from shakebot_tui.calibration.switch_trips import TravelResult
from shakebot_tui.calibration.identify import IdentifyResult, identify_plant
from shakebot_tui.calibration.intrinsics import BoardSpec, IntrinsicsResult, calibrate_intrinsics
from shakebot_tui.calibration.record import CalibrationRecord, IntrinsicsFit, load_or_nominal, save
from shakebot_tui.calibration.sigma import SigmaResult, calibrate_sigma

Progress = Callable[[float, str], None]

WHAT = ("intrinsics", "steps", "sigma", "gamma", "identify", "all")
_ORDER = ("intrinsics", "steps", "sigma", "gamma", "identify")
# share of the progress bar of each procedure when all run
_WEIGHT = {"intrinsics": 0.15, "steps": 0.25, "sigma": 0.25, "gamma": 0.2, "identify": 0.15}


@dataclass(frozen=True)
class CalibrationSettings:
    """Settings of the procedures (the CLI's flags and the console's form)."""

    samples: int = 10                         # sigma positions and gamma moves
    views: int = 12                           # simulated board views (intrinsics on the sim)
    images: str | Path | Sequence | None = None   # board images: folder or list (real rig)
    board: BoardSpec | None = None
    travel_m: float | None = None             # manual travel between the switches (default rig file)
    passes: int = 2                           # switch-to-switch passes
    homing_speed_mps: float = 0.05
    homing_slow_mps: float = 0.005
    amplitudes_m: tuple[float, float] = (0.03, 0.15)
    durations_s: tuple[float, float] = (0.4, 1.2)
    frames: int = 4                           # camera frames averaged per still reading
    seed: int | None = None
    allow_nominal: bool = False               # let sigma use a nominal step / gamma a nominal sigma


@dataclass(frozen=True)
class CalibrationRun:
    record: CalibrationRecord                 # saved (path set) unless save=False
    intrinsics: IntrinsicsResult | None = None
    travel: TravelResult | None = None
    sigma: SigmaResult | None = None
    gamma: GammaResult | None = None
    identify: IdentifyResult | None = None
    warnings: tuple[str, ...] = ()           # what the operator should check (the record is saved)


def steps_for(what: str) -> tuple[str, ...]:
    if what not in WHAT:
        raise ValueError(f"calibration {what!r}: must be one of {', '.join(WHAT)}")
    return _ORDER if what == "all" else (what,)


def board_images(rig: Rig, settings: CalibrationSettings) -> tuple[str | Path | Sequence, BoardSpec]:
    """Board views: the given images, else (sim rig) views rendered through the true camera."""
    board = settings.board
    if settings.images is not None:
        return settings.images, board or BoardSpec()
    if rig.simulated:
        v = rig.sim.board_views(settings.views, seed=0 if settings.seed is None else settings.seed)
        return v.images, BoardSpec(kind=v.kind, pattern_size=v.pattern_size, square_m=v.square_m,
                                   marker_m=v.marker_m)
    raise CalibrationError("intrinsics: give a folder of chessboard/ChArUco images (--images DIR) taken "
                           "with this camera")


def _base_record(rig: Rig, data_dir: str | Path | None, todo: tuple[str, ...]) -> CalibrationRecord:
    """The record the procedures start from: the rig's newest saved one, else the nominal one. A
    corrupt newest record is an error for a partial calibration (it would carry values over) and
    is replaced by a whole one."""
    base = CalibrationRecord.nominal_for(rig.config)
    if data_dir is None:
        return base
    try:
        return load_or_nominal(data_dir, rig.config)
    except ConfigError as exc:
        if set(todo) != set(_ORDER):  # a partial calibration carries the rest over
            raise ConfigError(exc.source, exc.key, exc.value,
                              f"{exc.allowed} (the newest calibration record; move it away or "
                              f"run the whole calibration, which replaces it)") from None
        # a whole calibration measures everything again: a corrupt last record is replaced
        return base


def _check_inputs(todo: tuple[str, ...], base: CalibrationRecord) -> None:
    """CalibrationError when sigma or gamma would run on a nominal input they need calibrated."""
    if "sigma" in todo and "steps" not in todo and base.step_fit is None:
        raise CalibrationError("sigma needs a calibrated step size: run the steps calibration first "
                               "(or all), or allow nominal inputs")
    if "gamma" in todo and "sigma" not in todo and base.sigma_fit is None:
        raise CalibrationError("gamma needs a calibrated sigma: run the sigma calibration first "
                               "(or all), or allow nominal inputs")


def _share(progress: Progress, todo: tuple[str, ...], name: str) -> Progress:
    """Progress of procedure `name` (0..1) mapped onto its share of the whole run's bar."""
    total = sum(_WEIGHT[t] for t in todo)
    lo = sum(_WEIGHT[t] for t in todo[:todo.index(name)]) / total
    w = _WEIGHT[name] / total
    return lambda f, m: progress(min(1.0, lo + w * max(0.0, min(1.0, f))), m)


def _intrinsics_for(rig: Rig, s: CalibrationSettings, progress: Progress,
                    stop_event: threading.Event | None) -> IntrinsicsResult:
    """The intrinsics calibration from the board views; CalibrationError when the images are not
    the rig camera's size."""
    imgs, board = board_images(rig, s)
    res = calibrate_intrinsics(imgs, board, progress=progress, stop_event=stop_event)
    cam = rig.config.camera
    if (res.fit.width, res.fit.height) != (cam.width, cam.height):
        raise CalibrationError(f"intrinsics: the images are {res.fit.width}x{res.fit.height} px but "
                               f"the rig's camera is {cam.width}x{cam.height} px")
    return res


def _tag_warnings(rig: Rig, used: tuple[tuple[str, tuple[int, ...] | None], ...]) -> list[str]:
    """A warning for each tag procedure that did not see every configured tag (the record keeps
    which it used: a fit on 3 of 4 tags is valid but is not the one the trials' 4 tags give)."""
    out = []
    ids = rig.config.camera.tag_ids
    for name, tags in used:
        if tags is None:
            continue
        missing = [i for i in ids if i not in tags]
        if missing:
            out.append(f"{name} used tags {list(tags)} of {list(ids)}: tag(s) {missing} not seen at the "
                       f"reference (covered, dirty or out of view?); clear them and recalibrate")
    return out


def _steps(rig: Rig, s: CalibrationSettings, base: CalibrationRecord, intrinsics: IntrinsicsFit | None,
           progress: Progress, stop_event: threading.Event | None, warnings: list[str]) -> TravelResult:
    """The switch-to-switch count (trip leads removed, the backlash from the identified dynamics when
    known), cross-checked by the camera when the intrinsics are calibrated (a warning beyond 0.2 %)."""
    backlash = base.dynamics.backlash_m if base.dynamics is not None else 0.0
    can_check = rig.camera is not None and intrinsics is not None
    count_bar = progress if not can_check else (lambda f, m: progress(0.8 * f, m))
    travel = measure_travel(rig, travel_m=s.travel_m, passes=s.passes, speed_mps=s.homing_speed_mps,
                            slow_mps=s.homing_slow_mps, backlash_m=backlash, progress=count_bar,
                            stop_event=stop_event)
    travel.fit().check("step_m", (1e-7, 1e-2))
    if not can_check:
        progress(1.0, "switch distance not cross-checked by the camera "
                      + ("(no camera)" if rig.camera is None else "(the camera intrinsics are not calibrated)"))
        return travel
    assert intrinsics is not None
    check = camera_travel(rig, travel, intrinsics, progress=lambda f, m: progress(0.8 + 0.2 * f, m),
                          stop_event=stop_event)
    if check.warning is not None:
        warnings.append(check.warning)
    return replace(travel, camera=check)


def _identify(rig: Rig, todo: tuple[str, ...], *, warnings: list[str], **kw: object) -> tuple[IdentifyResult | None, str | None]:
    """(the identification, None) or, when it failed for a measurement reason and other procedures
    ran before it, (None, why): the rest is kept and saved, the plant marked unidentified. Alone, or
    stopped (e-stop, alarm, operator, a stuck switch), the failure is raised as it is."""
    from shakebot_tui.calibration.errors import CalibrationStopped, HomingError, RigStopped

    try:
        return identify_plant(rig, **kw), None   # type: ignore[arg-type]
    except (CalibrationStopped, HomingError, RigStopped):
        raise
    except CalibrationError as exc:
        if todo == ("identify",):
            raise
        why = str(exc).removeprefix("identify: ").removesuffix("; nothing saved")
        warnings.append(f"the plant was not identified ({why}); the other results are saved and trials run "
                        f"uncompensated until `shakebot calibrate identify` succeeds")
        return None, why


def run_calibration(rig: Rig, what: str = "all", *, data_dir: str | Path | None,
                    settings: CalibrationSettings | None = None, base: CalibrationRecord | None = None,
                    save_record: bool = True, progress: Progress | None = None,
                    stop_event: threading.Event | None = None) -> CalibrationRun:
    """Run the asked procedures on the rig and save one record (see module docstring)."""
    s = settings or CalibrationSettings()
    todo = steps_for(what)
    bar: Progress = progress or (lambda f, m: None)
    if base is None:
        base = _base_record(rig, data_dir, todo)
    if not s.allow_nominal:
        _check_inputs(todo, base)
    intr_res = travel = sig = gam = None
    intrinsics = base.intrinsics
    step_m, sigma = base.step_m, base.sigma
    homed = False
    seed = s.seed
    if "intrinsics" in todo:
        intr_res = _intrinsics_for(rig, s, _share(bar, todo, "intrinsics"), stop_event)
        intrinsics = intr_res.fit
    warnings: list[str] = []
    if "steps" in todo:
        travel = _steps(rig, s, base, intrinsics, _share(bar, todo, "steps"), stop_event, warnings)
        step_m = travel.step_m
        homed = True
    if "sigma" in todo:
        sig = calibrate_sigma(rig, step_m=step_m, samples=s.samples, intrinsics=intrinsics,
                              seed=None if seed is None else seed + 1, home_first=not homed, frames=s.frames,
                              progress=_share(bar, todo, "sigma"), stop_event=stop_event)
        sigma = sig.sigma
        homed = True
    if "gamma" in todo:
        gam = calibrate_gamma(rig, step_m=step_m, sigma=sigma, samples=s.samples, intrinsics=intrinsics,
                              amplitudes_m=s.amplitudes_m, durations_s=s.durations_s,
                              seed=None if seed is None else seed + 2, home_first=not homed, frames=s.frames,
                              progress=_share(bar, todo, "gamma"), stop_event=stop_event)
        homed = True
    ident, unidentified = None, None
    if "identify" in todo:
        if rig.accel is None and what == "all":
            bar(1.0, "identify skipped: this rig has no accelerometer (trials run uncompensated)")
        else:
            ident, unidentified = _identify(rig, todo, step_m=step_m, gamma=gam.gamma if gam else base.gamma,
                                            home_first=not homed, progress=_share(bar, todo, "identify"),
                                            stop_event=stop_event, warnings=warnings)
    record = base.updated(step=travel.fit() if travel else None, sigma=sig.fit() if sig else None,
                          gamma=gam.fit() if gam else None, intrinsics=intr_res.fit if intr_res else None,
                          dynamics=ident.model if ident else None, unidentified=unidentified)
    record = replace(record, pulses_per_rev=rig.config.mechanics.pulses_per_rev)   # what step_m is per pulse of
    record.check()
    if save_record:
        if data_dir is None:
            raise ValueError("data_dir is required to save the record")
        record = save(record, data_dir)
    bar(1.0, f"calibration saved: {record.path}" if record.path else "calibration done")
    warnings += _tag_warnings(rig, (("sigma", sig.tags if sig else None), ("gamma", gam.tags if gam else None)))
    for w in warnings:
        bar(1.0, f"warning: {w}")
    return CalibrationRun(record=record, intrinsics=intr_res, travel=travel, sigma=sig, gamma=gam, identify=ident,
                          warnings=tuple(warnings))
