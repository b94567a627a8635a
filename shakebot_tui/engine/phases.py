"""The engine's rig procedures other than trials: homing and calibration, run on the worker thread
with the interlocks armed, so the header, the e-stop and the fault dialog work as in a trial."""

from __future__ import annotations

import threading
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

from drivers.streamer import StreamStall
from shakebot_tui.engine.commands import Calibrate
from shakebot_tui.engine.events import CalibrationDone, CalibrationProgress, Event, HomingDone
from shakebot_tui.engine.interlocks import Interlocks
from shakebot_tui.engine.states import State
from shakebot_tui.engine.telemetry import Telemetry

if TYPE_CHECKING:
    from drivers.base import Clock
    from drivers.rigtypes import Rig
    from shakebot_tui.calibration.record import CalibrationRecord


class Host(Protocol):
    """What a procedure uses of its worker."""

    rig: Rig
    clock: Clock
    telemetry: Telemetry
    interlocks: Interlocks
    data_dir: Path
    calibration_record: CalibrationRecord
    step_m: float
    homed: bool
    halt: threading.Event           # any reason to stop the current motion
    abort: threading.Event          # the operator's Abort
    shutting_down: threading.Event

    def position_m(self) -> float | None: ...
    def set_state(self, new: State) -> None: ...
    def emit(self, ev: Event) -> None: ...
    def enter_fault(self, *, moving: bool) -> None: ...


def home(w: Host) -> None:
    """Find the left switch (x = 0 there); a stuck or missing switch faults (homing_failed)."""
    from shakebot_tui.calibration.errors import CalibrationStopped, HomingError
    from shakebot_tui.calibration.homing import home as home_rig

    w.set_state(State.HOMING)
    w.interlocks.expect_limits = True
    w.homed = False
    try:
        res = home_rig(w.rig, step_m=w.step_m, stop_event=w.halt,
                       progress=lambda frac, msg: w.telemetry.update(message=msg, trial_progress=frac))
    except (HomingError, CalibrationStopped, StreamStall) as exc:
        w.rig.steps.stop()
        w.interlocks.expect_limits = False
        if w.interlocks.fault is None and w.shutting_down.is_set():
            return
        if w.interlocks.fault is None and w.abort.is_set():
            w.emit(HomingDone(False, "homing aborted by the operator"))
            w.set_state(State.STOPPING)
            w.set_state(State.IDLE)
            return
        if w.interlocks.fault is None:
            w.interlocks.trip("step_stall" if isinstance(exc, StreamStall) else "homing_failed", str(exc))
        w.emit(HomingDone(False, str(exc)))
        w.enter_fault(moving=True)
        return
    finally:
        w.interlocks.expect_limits = False
    w.homed = True
    msg = f"homed: x = 0 at the left switch, parked at {res.park_m * 1e3:.1f} mm"
    w.telemetry.update(message=msg, position_m=w.position_m(), homed=True)
    w.emit(HomingDone(True, msg, res))
    w.set_state(State.READY)


def calibrate(w: Host, cmd: Calibrate) -> None:
    """Run the procedure with the interlocks armed (limit switches are the goal of homing and the
    travel count, so they are the procedure's to judge). An e-stop, alarm, signal or stall faults
    the engine; a stuck switch is a homing fault; a measurement out of tolerance is only a failed
    step (the bed stopped normally). Ends with CalibrationDone, after the state it leaves."""
    from shakebot_tui.calibration.errors import CalibrationStopped, HomingError, RigStopped
    from shakebot_tui.calibration.procedures import run_calibration

    homed_before = w.homed
    moves = cmd.what != "intrinsics"
    w.set_state(State.CALIBRATING)
    w.interlocks.expect_limits = moves
    if moves:
        w.homed = False   # the procedures home (x = 0 again at the left switch)

    def progress(fraction: float, message: str) -> None:
        w.telemetry.update(message=message, trial_progress=fraction, t=w.clock.now(),
                           position_m=w.rig.steps.position_steps() * w.step_m)
        w.emit(CalibrationProgress(cmd.what, float(fraction), str(message)))

    try:
        run = run_calibration(w.rig, cmd.what, data_dir=w.data_dir, settings=cmd.settings,
                              base=cmd.base if cmd.base is not None else w.calibration_record,
                              save_record=False, progress=progress, stop_event=w.halt)
    except (StreamStall, HomingError, RigStopped) as exc:
        if w.interlocks.fault is None:
            reason = ("step_stall" if isinstance(exc, StreamStall) else
                      "homing_failed" if isinstance(exc, HomingError) else "calibration_failed")
            w.interlocks.trip(reason, f"calibration {cmd.what}: {exc}")
        _failed(w, cmd, exc)
    except Exception as exc:  # noqa: BLE001 - a refused measurement (or a bug): the step failed
        w.homed = homed_before and not isinstance(exc, CalibrationStopped)
        _failed(w, cmd, exc)
    else:
        w.homed = homed_before or moves
        _end(w)
        w.set_state(State.READY if w.homed else State.IDLE)
        w.emit(CalibrationDone(cmd.what, True, run))
    finally:
        _end(w)


def _end(w: Host) -> None:
    w.interlocks.expect_limits = False
    w.telemetry.update(position_m=w.position_m(), homed=w.homed)


def _failed(w: Host, cmd: Calibrate, exc: BaseException) -> None:
    """The state the failure leaves (FAULTED for a fault), then CalibrationDone(ok=False)."""
    w.rig.steps.stop()
    _end(w)
    if w.interlocks.fault is not None:   # e-stop, alarm, signal, stall: the fault dialog
        w.enter_fault(moving=True)
    elif not w.shutting_down.is_set():
        if w.abort.is_set():
            w.set_state(State.STOPPING)
        w.set_state(State.READY if w.homed else State.IDLE)
    w.emit(CalibrationDone(cmd.what, False, error=str(exc)))
