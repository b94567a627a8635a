"""Plant identification on the rig: play an exponential sine sweep from the centre of the travel,
record the accelerometer through it and the settling after it, and fit motion.dynamics.PlantModel
(calibration.plant_fit). Needs the calibrated step size and gamma (the sweep is stepped with them).

The sweep adapts to the table it finds (issue 23):
- a watchdog reads the accelerometer every 25 ms and stops the sweep when the bed's own
  acceleration passes WATCH_FRACTION of the rig's limit: a lightly damped belt amplifies a
  constant-acceleration sweep 6-14 times at its resonance (3.6 g on the shipped 30 Hz table, 8 g
  on a 12 Hz / 0.02 one), far past the design limit;
- a sweep that tripped the watchdog, or whose fit the accelerometer does not support, is played
  again, longer and shaped by what the first pass found: its amplitude lowered around the
  resonance so the bed stays near BED_FRACTION of the limit there (1 / |S(f)| of the first pass's
  model), or, without a model, lowered everywhere by what the watchdog measured;
- the fit is judged where the model is used (the compensation band, to COHERENCE_TOP_HZ) and by the
  model with its dead band against the measurement, not by the linear coherence of a belt whose
  dead band eats the sweep's small high-frequency strokes.
A glued or dummy specimen is still advised: the bed moves up to about half its limit.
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
from shakebot_tui.calibration.homing import home
from shakebot_tui.calibration.moves import move_to, run_schedule, settle
from shakebot_tui.calibration.plant_fit import (
    BAND_HZ, Response, bed_axis, fit_plant, judged, measure_response, refine_in_time,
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
WATCH_FRACTION = 0.7     # the sweep stops when the bed's sustained acceleration passes this x the limit
WATCH_S = 0.04           # ... measured at the sweep's frequency over WATCH_CYCLES cycles, at least this long
WATCH_CYCLES = 3
BED_FRACTION = 0.4       # a shaped second sweep aims the bed at this x the limit at the resonance
MAX_REST_NOISE_MPS2 = 2.0   # an accelerometer noisier than this at rest is not swept with (m/s^2)
SECOND_SWEEP_S = 18.0    # the second sweep is longer (more averaging where the first fell short)


@dataclass(frozen=True, eq=False)
class IdentifyResult:
    model: PlantModel
    response: Response = field(repr=False)
    axis: np.ndarray = field(repr=False)       # sensor-frame unit vector of the bed axis
    schedule: StepSchedule = field(repr=False)


def excitation_for(mech: Mechanics, duration_s: float = SWEEP_S, band_hz: tuple[float, float] = SWEEP_HZ,
                   gain: Callable[[np.ndarray], np.ndarray] | None = None) -> Trajectory:
    """The identification sweep for this rig's envelope (gain(f): a lower amplitude where < 1)."""
    usable = mech.travel_between_switches_m - 2.0 * mech.travel_margin_m
    return sine_sweep(band_hz[0], band_hz[1], duration_s,
                      accel_mps2=ACCEL_FRACTION * mech.max_acceleration_for(0.0),
                      v_max_mps=SPEED_FRACTION * mech.max_velocity_mps, x_max_m=TRAVEL_FRACTION * usable / 2.0,
                      gain=gain)


def shaped_gain(model: PlantModel | None, scale: float = 1.0) -> Callable[[np.ndarray], np.ndarray]:
    """The second sweep's amplitude profile: scale everywhere and, with the first pass's model,
    BED_FRACTION / ACCEL_FRACTION / |S(f)| where the table amplifies (the bed held near
    BED_FRACTION of the limit through the resonance)."""
    def gain(f: np.ndarray) -> np.ndarray:
        g = np.full(np.shape(f), float(scale))
        if model is not None:
            amp = np.abs(model.shape(np.asarray(f, dtype=float)))
            g = np.minimum(g, (BED_FRACTION / ACCEL_FRACTION) / np.maximum(amp, 1e-9))
        return np.minimum(g, 1.0)
    return gain


def _read_accel(rig: Rig, into: list) -> None:
    if rig.accel is not None:
        into.extend(rig.accel.read())


@dataclass
class _Pass:
    """One sweep as played: the steps the output emitted (the rest were stopped), when it began on
    the rig clock, the accelerometer samples through it and after, and what the watchdog saw."""

    schedule: StepSchedule
    t0: float
    samples: list
    tripped_hz: float | None      # the sweep's frequency where the watchdog stopped it (None: it did not)
    peak_mps2: float              # the bed's largest acceleration amplitude at the sweep's frequency
    sweep: Trajectory


def _still(samples: list) -> np.ndarray | None:
    """The still bed's reading (gravity and bias), from samples taken before the sweep."""
    if len(samples) < 5:
        return None
    return np.mean(np.array([(s.ax, s.ay, s.az) for s in samples]), axis=0)


def _response_amplitude(samples: list, g0: np.ndarray, t0: float, f0: float, k: float) -> float:
    """The bed's acceleration amplitude at the sweep's own frequency over its last WATCH_CYCLES
    cycles (at least WATCH_S): a lock-in on the sweep's known phase, so the single steps' ringing
    (at the table's resonance whatever the sweep's frequency) is not taken for the sweep's response."""
    t_end = samples[-1].t
    f_now = f0 * math.exp(k * max(0.0, t_end - t0))
    span = max(WATCH_S, WATCH_CYCLES / f_now)
    recent = [x for x in samples[-400:] if x.t >= t_end - span]
    if len(recent) < 4:
        return 0.0
    t = np.array([x.t for x in recent]) - t0
    a = np.array([(x.ax, x.ay, x.az) for x in recent]) - g0
    phase = 2.0 * math.pi * f0 * (np.exp(k * t) - 1.0) / k if k > 0 else 2.0 * math.pi * f0 * t
    z = (np.exp(-1j * phase)[:, None] * a).mean(axis=0)
    return 2.0 * float(np.sqrt(np.sum(np.abs(z) ** 2)))


def _sweep(rig: Rig, sweep: Trajectory, *, step_m: float, gamma: float, stop_event: threading.Event | None,
           progress: Progress, label: str, settle_s: float = SETTLE_S) -> _Pass:
    """Play `sweep` from the centre of the travel with the watchdog on (module doc)."""
    mech = rig.config.mechanics
    sched = generate_steps(sweep, step_m, gamma=gamma, merge_s=merge_window_s(rig.config))
    move_to(rig, 0.5 * mech.travel_between_switches_m, step_m, stop_event=stop_event, what="identify")
    before: list = []
    settle(rig, 1.0, stop_event)          # the move's ringing dies down (a lightly damped belt rings ~1 s)
    _read_accel(rig, [])
    settle(rig, 0.5, stop_event)
    _read_accel(rig, before)
    g0 = _still(before)
    if g0 is None:   # no watchdog without it, and nothing to fit: the sweep is not played
        raise CalibrationError(f"identify: the accelerometer sent {len(before)} samples in 0.5 s at rest (is it "
                               f"plugged in and sending?); the sweep was not played; nothing saved")
    noise = float(np.sqrt(np.mean(np.var(np.array([(x.ax, x.ay, x.az) for x in before]), axis=0))))
    if noise > MAX_REST_NOISE_MPS2:
        raise CalibrationError(f"identify: the accelerometer reads {noise:.2f} m/s^2 of noise at rest (at most "
                               f"{MAX_REST_NOISE_MPS2:g}): the sweep's response could not be told from it (its "
                               f"coherence would be too low); check its mounting and cable; the sweep was not "
                               f"played; nothing saved")
    limit = WATCH_FRACTION * mech.max_acceleration_mps2
    samples: list = []
    t0: list[float] = []
    peak = [0.0]
    tripped: list[float] = []
    emitted0 = rig.steps.steps_emitted()
    f0, f1 = float(sweep.meta["f0_hz"]), float(sweep.meta["f1_hz"])
    k = math.log(f1 / f0) / float(sweep.meta["duration_s"])

    def on_chunk(tick) -> bool:
        if not t0:
            t0.append(tick.t0)
        new: list = []
        _read_accel(rig, new)
        samples.extend(new)
        if samples:
            peak[0] = max(peak[0], _response_amplitude(samples, g0, t0[0], f0, k))
        progress(min(1.0, tick.elapsed_s / sweep.duration_s), f"identify: {label}")
        if peak[0] > limit:
            tripped.append(f0 * math.exp(k * max(0.0, tick.elapsed_s)))
            return True
        return False

    try:
        run_schedule(rig, sched, stop_event=stop_event, what="identify sweep", on_chunk=on_chunk)
        n = rig.steps.steps_emitted() - emitted0
        end = rig.clock.now() + settle_s
        while rig.clock.now() < end:
            settle(rig, min(0.1, end - rig.clock.now()), stop_event)
            _read_accel(rig, samples)
    except BaseException:
        rig.steps.stop()
        raise
    if not t0:
        raise CalibrationError("identify: the sweep did not start; nothing saved")
    played = StepSchedule(sched.times_s[:n], sched.dirs[:n], sched.step_m)
    return _Pass(played, t0[0], [s for s in samples if s.t >= t0[0] - 0.2], tripped[0] if tripped else None,
                 peak[0], sweep)


def identify_from_samples(schedule: StepSchedule, t0: float, samples: list,
                          band_hz: tuple[float, float] = BAND_HZ, *, judge: bool = True) -> IdentifyResult:
    """Fit from a played schedule (started at t0 on the rig clock) and the accelerometer samples
    recorded through it (drivers.base.AccelSample). judge=False: no coherence gate (a first pass
    whose model only shapes the second sweep)."""
    if len(samples) < 2:
        raise CalibrationError(f"identify: the accelerometer sent {len(samples)} samples during the sweep "
                               f"(is it plugged in and enabled in the rig file?); nothing saved")
    t = np.array([s.t for s in samples])
    acc = np.array([(s.ax, s.ay, s.az) for s in samples])
    order = np.argsort(t, kind="stable")
    t, acc = t[order], acc[order]
    axis = bed_axis(acc)
    y = acc @ axis
    times = schedule.times_s + t0
    r = measure_response(times, schedule.dirs, schedule.step_m, t, y, band_hz)
    model = fit_plant(r, samples=t.size, gate=False)
    model = refine_in_time(model, times, schedule.dirs, schedule.step_m, t, y)
    if model.gain < 0:
        raise CalibrationError("identify: the bed axis came out reversed; nothing saved")
    model = judged(model, r, times, schedule.dirs, schedule.step_m, t, y, gate=judge)
    # the accelerometer's bed axis as mounted (sensor frame, signed by the fit): live telemetry and
    # the trial's accelerations project on it instead of assuming the sensor's x
    model = replace(model, extra={**model.extra, "accel_axis": [float(v) for v in axis]})
    return IdentifyResult(model, r, axis, schedule)


def identify_plant(rig: Rig, *, step_m: float, gamma: float, home_first: bool = True,
                   duration_s: float = SWEEP_S, settle_s: float = SETTLE_S, progress: Progress | None = None,
                   stop_event: threading.Event | None = None) -> IdentifyResult:
    """Run the identification sweep(s) on the rig and fit the plant (see the module doc)."""
    if rig.accel is None:
        raise CalibrationError("identify: this rig has no accelerometer enabled (rig file [accelerometer] "
                               "enabled = true); the plant cannot be identified, nothing saved")
    bar = progress or (lambda f, m: None)
    mech = rig.config.mechanics
    if home_first:
        home(rig, step_m=step_m, progress=lambda f, m: bar(0.1 * f, m), stop_event=stop_event)
    bar(0.1, f"identify: sweeping {SWEEP_HZ[0]:g}-{SWEEP_HZ[1]:g} Hz for {duration_s:g} s")
    first = _sweep(rig, excitation_for(mech, duration_s), step_m=step_m, gamma=gamma, stop_event=stop_event,
                   progress=lambda f, m: bar(0.1 + 0.4 * f, m), label="sweeping", settle_s=settle_s)
    why = _first_pass_problem(first, mech.max_acceleration_mps2)
    if why is None:
        try:
            res = identify_from_samples(first.schedule, first.t0, first.samples)
            bar(1.0, _done_text(res))
            return res
        except CalibrationError as exc:
            why = str(exc).removeprefix("identify: ").removesuffix("; nothing saved")
    probe = _probe(first)
    scale = 1.0 if first.tripped_hz is None or probe is not None else min(
        1.0, BED_FRACTION * mech.max_acceleration_mps2 / max(first.peak_mps2, 1e-9))
    bar(0.5, f"identify: {why}; sweeping again for {SECOND_SWEEP_S:g} s, "
             + ("shaped around the first pass's resonance" if probe is not None else f"at {scale:.0%} amplitude"))
    second = _sweep(rig, excitation_for(mech, SECOND_SWEEP_S, gain=shaped_gain(probe, scale)), step_m=step_m,
                    gamma=gamma, stop_event=stop_event, progress=lambda f, m: bar(0.5 + 0.4 * f, m),
                    label="second sweep", settle_s=settle_s)
    again = _first_pass_problem(second, mech.max_acceleration_mps2)
    if again is not None:
        raise CalibrationError(f"identify: {why}; the second sweep too: {again}; nothing saved")
    try:
        res = identify_from_samples(second.schedule, second.t0, second.samples)
    except CalibrationError as exc:
        raise CalibrationError(f"identify: first sweep: {why}; second sweep: "
                               + str(exc).removeprefix("identify: ")) from None
    bar(1.0, _done_text(res) + " (second sweep)")
    return res


def _first_pass_problem(p: _Pass, limit: float) -> str | None:
    """Why a sweep's data is not used as it is (None: fit it)."""
    if p.tripped_hz is not None:
        return (f"the bed's acceleration reached {p.peak_mps2:.1f} m/s^2 at {p.tripped_hz:.1f} Hz (the watchdog stops at "
                f"{WATCH_FRACTION * limit:.1f}: the table amplifies its resonance)")
    return None


def _probe(p: _Pass) -> PlantModel | None:
    """A model of the first pass (up to where it stopped), to shape the second; None if none fits."""
    top = min(BAND_HZ[1], 1.3 * p.tripped_hz) if p.tripped_hz is not None else BAND_HZ[1]
    try:
        return identify_from_samples(p.schedule, p.t0, p.samples, (BAND_HZ[0], max(top, 8.0)), judge=False).model
    except (CalibrationError, ValueError, np.linalg.LinAlgError):
        return None


def _done_text(res: IdentifyResult) -> str:
    m = res.model
    return (f"identify: {m.describe()} (coherence {m.coherence:.3f}, model coherence "
            f"{m.extra.get('model_coherence', float('nan')):.3f}, residual {m.residual:.1%})")
