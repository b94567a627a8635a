"""Errors raised by the calibration procedures (every message says what failed and what to do)."""

from __future__ import annotations


class CalibrationError(RuntimeError):
    """A calibration could not be completed or its result is out of tolerance; nothing was saved."""


class HomingError(CalibrationError):
    """Homing or the switch-to-switch travel failed (stuck/missing switch, timeout, travel bound)."""


class CalibrationStopped(CalibrationError):
    """The operator stopped the procedure (stop_event set); the motor was stopped, nothing saved."""


class RigStopped(CalibrationError):
    """A calibration move was stopped by the rig (e-stop, driver alarm, an unexpected limit switch)."""
