"""Words the console shows: state names, ages, fault causes and what to do about them."""

from __future__ import annotations

from shakebot_tui.engine.api import Fault, State


STATE_STYLE = {
    State.IDLE: "bold yellow",
    State.HOMING: "bold cyan",
    State.READY: "bold green",
    State.POSITIONING: "bold cyan",
    State.RUNNING: "bold magenta",
    State.STOPPING: "bold yellow",
    State.FAULTED: "bold white on red",
    State.CALIBRATING: "bold cyan",
}

STATE_HINT = {
    State.IDLE: "not homed - press h to home",
    State.HOMING: "seeking the left switch",
    State.READY: "ready",
    State.POSITIONING: "moving the bed",
    State.RUNNING: "shaking",
    State.STOPPING: "stopping",
    State.FAULTED: "FAULT - acknowledge it",
    State.CALIBRATING: "calibrating",
}


NOMINAL_NOTE = ("No calibration is saved for this rig: the nominal values are used, and the trial's row "
                "records it (nominal_calibration = true). Press c to calibrate.")


def before_shaking(*, homed: bool, nominal: bool) -> str:
    """What every dialog that shakes the bed says first (the same words on every screen): that the
    bed homes first, and that the rig runs on nominal calibration values. '' when neither applies."""
    lines = (["The bed is not homed: it will home first."] if not homed else []) + ([NOMINAL_NOTE] if nominal else [])
    return "\n".join(lines)


PHASE_WORDS = {
    "moving to start": "moving to the start position",
    "baseline": "recording the still bed (baseline)",
    "motion": "SHAKING",
    "settle": "letting the bed settle",
    "returning": "returning to the start",
}


def phase_text(state: State, message: str, progress: float) -> str:
    """What the bed is doing now, in words, with how far into it (the progress bar's meaning):
    e.g. 'moving to the start position - 40 %', 'homing: ... - 20 %'."""
    pct = f" - {100.0 * min(max(progress, 0.0), 1.0):.0f} %"
    if state == State.RUNNING:
        return PHASE_WORDS.get(message, message or "preparing the trial") + pct
    if state in (State.HOMING, State.CALIBRATING):
        return (message or STATE_HINT[state]) + pct
    if state == State.STOPPING:
        return "stopping: bringing the bed to rest"
    return STATE_HINT.get(state, state.value)


def age_text(age_s: float | None, nominal: bool) -> str:
    """'nominal' / '5 min ago' / '3 h ago' / '12 d ago'."""
    if nominal or age_s is None:
        return "nominal"
    if age_s < 90:
        return "just now"
    if age_s < 5400:
        return f"{age_s / 60:.0f} min ago"
    if age_s < 172800:
        return f"{age_s / 3600:.0f} h ago"
    return f"{age_s / 86400:.0f} d ago"


FAULT_TITLES = {
    "estop": "Emergency stop",
    "limit_switch": "Limit switch tripped",
    "driver_alarm": "Motor driver alarm",
    "accelerometer_lost": "Accelerometer lost",
    "camera_lost": "Camera lost",
    "position_deviation": "Bed position deviates from the command",
    "worker_exception": "Internal error in the engine",
    "signal": "Console signalled to stop",
    "homing_failed": "Homing failed",
    "step_stall": "Step stream stalled",
    "calibration_failed": "Calibration step failed",
}

FAULT_ADVICE = {
    "estop": "The motor was stopped at once. Check the table and the specimen. Release the "
             "hardware e-stop button if it is pressed, then acknowledge. Home again if asked.",
    "limit_switch": "The bed reached an end of travel. Check nothing is jammed, jog the bed off the "
                    "switch after acknowledging, and home again before the next trial.",
    "driver_alarm": "The CL86T driver reports an alarm (stall, over-current or lost position). Power-"
                    "cycle the driver if the alarm LED stays on, then acknowledge and home again.",
    "accelerometer_lost": "No samples from the HWT905. Check its USB/serial cable and that it runs "
                          "at 115200 baud, 200 Hz; then acknowledge.",
    "camera_lost": "No frames from the camera. Check the camera cable and lighting; then acknowledge.",
    "position_deviation": "The measured bed position left the commanded one: belt slip, a stall or "
                          "a loose pulley. Inspect the belt, acknowledge and home again.",
    "worker_exception": "A bug or device error stopped the engine. The detail below says where; "
                        "acknowledge, and report it if it repeats.",
    "signal": "The console was asked to stop (SSH drop or kill); motion was stopped first.",
    "homing_failed": "The left switch was not found. Check the switch wiring and that the belt "
                     "drives the bed; acknowledge and try homing again.",
    "step_stall": "The computer fell behind feeding the motor (a frozen process, a swap storm or a "
                  "blocked SD card), so the output was stopped rather than play steps late. Close "
                  "other programs, acknowledge and home again.",
    "calibration_failed": "The calibration step could not finish (the detail says why); nothing was "
                          "saved. Fix the cause, acknowledge, home and run the step again.",
}


def fault_title(fault: Fault) -> str:
    return FAULT_TITLES.get(fault.reason, fault.reason.replace("_", " ").capitalize())


def fault_advice(fault: Fault) -> str:
    return FAULT_ADVICE.get(fault.reason, "Check the rig, then acknowledge.")
