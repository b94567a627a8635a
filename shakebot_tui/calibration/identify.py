"""Plant identification on the rig: play an exponential sine sweep from the centre of the travel,
record the accelerometer through it and the settling after it, and fit motion.dynamics.PlantModel
(calibration.plant_fit). Needs the calibrated step size and gamma (the sweep is stepped with them).

The sweep stays inside a fraction of the rig's envelope (acceleration, velocity and travel), so it
is safe with a specimen on the bed, though a glued or dummy specimen is advised.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np

from drivers.rigconfig import Mechanics
from drivers.rigtypes import Rig
from shakebot_tui.calibration.errors import CalibrationError
from shakebot_tui.calibration.homing import home
from shakebot_tui.calibration.moves import move_to, run_schedule, settle
from shakebot_tui.calibration.plant_fit import (
    BAND_HZ, Response, bed_axis, fit_plant, measure_response, refine_in_time,
)
from shakebot_tui.motion.dynamics import PlantModel
from shakebot_tui.motion.excitation import sine_sweep
from shakebot_tui.motion.plan import merge_window_s
from shakebot_tui.motion.stepgen import StepSchedule, generate_steps
from shakebot_tui.motion.trajectory import Trajectory

Progress = Callable[[float, str], None]

SWEEP_S = 12.0
SWEEP_HZ = (2.0, 85.0)
ACCEL_FRACTION = 0.5     # of the rig's acceleration limit
SPEED_FRACTION = 0.8     # of its velocity limit
TRAVEL_FRACTION = 0.15   # sweep amplitude as a fraction of the usable travel
SETTLE_S = 3.0           # recorded after the sweep (a lightly damped resonance rings that long)


@dataclass(frozen=True, eq=False)
class IdentifyResult:
    model: PlantModel
    response: Response = field(repr=False)
    axis: np.ndarray = field(repr=False)       # sensor-frame unit vector of the bed axis
    schedule: StepSchedule = field(repr=False)


def excitation_for(mech: Mechanics, duration_s: float = SWEEP_S,
                   band_hz: tuple[float, float] = SWEEP_HZ) -> Trajectory:
    """The identification sweep for this rig's envelope."""
    usable = mech.travel_between_switches_m - 2.0 * mech.travel_margin_m
    return sine_sweep(band_hz[0], band_hz[1], duration_s,
                      accel_mps2=ACCEL_FRACTION * mech.max_acceleration_for(0.0),
                      v_max_mps=SPEED_FRACTION * mech.max_velocity_mps, x_max_m=TRAVEL_FRACTION * usable / 2.0)


def _read_accel(rig: Rig, into: list) -> None:
    if rig.accel is not None:
        into.extend(rig.accel.read())


def identify_from_samples(schedule: StepSchedule, t0: float, samples: list,
                          band_hz: tuple[float, float] = BAND_HZ) -> IdentifyResult:
    """Fit from a played schedule (started at t0 on the rig clock) and the accelerometer samples
    recorded through it (drivers.base.AccelSample)."""
    if len(samples) < 2:
        raise CalibrationError(f"identify: the accelerometer sent {len(samples)} samples during the sweep "
                               f"(is it plugged in and enabled in the rig file?); nothing saved")
    t = np.array([s.t for s in samples])
    acc = np.array([(s.ax, s.ay, s.az) for s in samples])
    order = np.argsort(t, kind="stable")
    t, acc = t[order], acc[order]
    axis = bed_axis(acc)
    y = acc @ axis
    r = measure_response(schedule.times_s + t0, schedule.dirs, schedule.step_m, t, y, band_hz)
    model = fit_plant(r, samples=t.size)
    model = refine_in_time(model, schedule.times_s + t0, schedule.dirs, schedule.step_m, t, y)
    if model.gain < 0:
        raise CalibrationError("identify: the bed axis came out reversed; nothing saved")
    # the accelerometer's bed axis as mounted (sensor frame, signed by the fit): live telemetry and
    # the trial's accelerations project on it instead of assuming the sensor's x
    model = replace(model, extra={**model.extra, "accel_axis": [float(v) for v in axis]})
    return IdentifyResult(model, r, axis, schedule)


def identify_plant(rig: Rig, *, step_m: float, gamma: float, home_first: bool = True,
                   duration_s: float = SWEEP_S, settle_s: float = SETTLE_S, progress: Progress | None = None,
                   stop_event: threading.Event | None = None) -> IdentifyResult:
    """Run the identification sweep on the rig and fit the plant (see the module doc)."""
    if rig.accel is None:
        raise CalibrationError("identify: this rig has no accelerometer enabled (rig file [accelerometer] "
                               "enabled = true); the plant cannot be identified, nothing saved")
    progress = progress or (lambda f, m: None)
    mech = rig.config.mechanics
    sweep = excitation_for(mech, duration_s)
    sched = generate_steps(sweep, step_m, gamma=gamma, merge_s=merge_window_s(rig.config))
    centre = 0.5 * mech.travel_between_switches_m
    samples: list = []
    t0: list[float] = []
    try:
        if home_first:
            home(rig, step_m=step_m, progress=lambda f, m: progress(0.1 * f, m), stop_event=stop_event)
        move_to(rig, centre, step_m, stop_event=stop_event, what="identify")
        settle(rig, 0.5, stop_event)
        _read_accel(rig, [])                            # drop what came before the sweep
        progress(0.1, f"identify: sweeping {SWEEP_HZ[0]:g}-{SWEEP_HZ[1]:g} Hz for {duration_s:g} s")

        def on_chunk(tick) -> None:
            if not t0:
                t0.append(tick.t0)
            _read_accel(rig, samples)
            progress(0.1 + 0.7 * min(1.0, tick.elapsed_s / duration_s), "identify: sweeping")

        run_schedule(rig, sched, stop_event=stop_event, what="identify sweep", on_chunk=on_chunk)
        end = rig.clock.now() + settle_s
        while rig.clock.now() < end:
            settle(rig, min(0.1, end - rig.clock.now()), stop_event)
            _read_accel(rig, samples)
        progress(0.85, f"identify: fitting {len(samples)} accelerometer samples")
    except BaseException:
        rig.steps.stop()
        raise
    if not t0:
        raise CalibrationError("identify: the sweep did not start; nothing saved")
    samples = [s for s in samples if s.t >= t0[0] - 0.2]
    res = identify_from_samples(sched, t0[0], samples)
    progress(1.0, f"identify: {res.model.describe()} (coherence {res.model.coherence:.3f}, "
                  f"residual {res.model.residual:.1%})")
    return res
