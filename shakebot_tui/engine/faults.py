"""Why the engine stopped (Fault, FAULT_REASONS) and the interlock thresholds (InterlockPolicy)."""

from __future__ import annotations

import enum
from dataclasses import dataclass

from shakebot_tui.motion.request import finite_number as _finite

class FaultReason(enum.StrEnum):
    """Why the engine faulted (Fault.reason; its value is what rows and dialogs show). The fault's
    detail carries the specifics."""

    ESTOP = "estop"                            # hardware e-stop input or Engine.estop()
    LIMIT_SWITCH = "limit_switch"              # a limit switch tripped outside homing
    DRIVER_ALARM = "driver_alarm"              # the CL86T alarm output
    ACCELEROMETER_LOST = "accelerometer_lost"  # no accelerometer samples for longer than allowed
    CAMERA_LOST = "camera_lost"                # no camera frames for longer than allowed
    POSITION_DEVIATION = "position_deviation"  # measured bed position far from the commanded one
    WORKER_EXCEPTION = "worker_exception"      # a bug or device error inside the worker
    SIGNAL = "signal"                          # SIGTERM / SIGHUP (SSH drop)
    HOMING_FAILED = "homing_failed"            # a switch missing, stuck or chattering
    STEP_STALL = "step_stall"                  # the step stream fell behind: due steps were not played
    CALIBRATION_FAILED = "calibration_failed"  # a calibration move was stopped by the rig


FAULT_REASONS: tuple[str, ...] = tuple(r.value for r in FaultReason)


@dataclass(frozen=True)
class Fault:
    """Why the engine stopped. `t` is the rig clock time, s. requires_ack: the engine stays
    FAULTED until Acknowledge()."""

    reason: FaultReason
    detail: str = ""
    t: float = 0.0
    requires_ack: bool = True

    def describe(self) -> str:
        return f"{self.reason}: {self.detail}" if self.detail else self.reason


@dataclass(frozen=True)
class InterlockPolicy:
    """Configurable interlock thresholds (SI).

    sensor_lost_s: a trial faults when the accelerometer (or camera, when used) delivered nothing
    for longer than this. position_tolerance_m: |measured - expected| beyond this faults (only
    checked when a measurement exists), the expected bed position delayed by the lag in
    [0, camera_lag_max_s] that fits the recent frames best (engine.deviation). require_accelerometer / require_camera: whether losing that
    sensor faults a trial (a rig without the device never requires it).
    """

    sensor_lost_s: float = 0.2
    position_tolerance_m: float = 0.01
    camera_lag_max_s: float = 0.1   # the most a frame may trail the command (camera latency + table lag), s
    require_accelerometer: bool = True
    require_camera: bool = True
    chunk_s: float = 0.05        # how much motion each streamed chunk covers, s
    baseline_s: float = 0.5      # still recording before the motion, s
    settle_s: float = 0.3        # still recording after the motion, s

    def __post_init__(self) -> None:
        _finite("sensor_lost_s", self.sensor_lost_s, 0.0, 10.0, lo_open=True, unit="s")
        _finite("position_tolerance_m", self.position_tolerance_m, 0.0, 1.0, lo_open=True, unit="m")
        _finite("camera_lag_max_s", self.camera_lag_max_s, 0.0, 1.0, unit="s")
        _finite("chunk_s", self.chunk_s, 0.0, 1.0, lo_open=True, unit="s")
        _finite("baseline_s", self.baseline_s, 0.0, 10.0, unit="s")
        _finite("settle_s", self.settle_s, 0.0, 10.0, unit="s")
