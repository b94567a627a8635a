"""TelemetrySnapshot: the latest engine view the UI polls (immutable)."""

from __future__ import annotations

from dataclasses import dataclass

from shakebot_tui.engine.faults import Fault
from shakebot_tui.engine.states import State


@dataclass(frozen=True)
class TelemetrySnapshot:
    """The latest engine view, copied under a lock (immutable; safe to keep).

    position_m: best estimate of the bed position (commanded from the step count once homed),
    commanded_m: the trajectory's commanded position now, measured_m: camera-measured position
    (None without a camera fix). velocity_mps / acceleration_mps2: latest estimates (acceleration
    from the accelerometer's x axis, gravity-free). accel_rate_hz / camera_fps: measured sensor
    rates. inputs: active input names (left_limit, right_limit, estop, alarm). trial_progress 0..1.
    queued_s: step lookahead queued now, min_queued_s: smallest lookahead seen during the current
    trial's streaming, underruns: step-queue underruns while this engine streamed trial motions
    (late first steps of homing / positioning moves are not counted). camera_decimation /
    camera_processed_fps: while the tag tracker runs, it tracks every n-th frame (frames/s tracked;
    perception.budget), perception_note the one-line reason when that is fewer than all ('' when
    every frame is tracked or the tracker is not running).
    """

    state: State = State.IDLE
    homed: bool = False
    t: float = 0.0
    position_m: float | None = None
    commanded_m: float | None = None
    measured_m: float | None = None
    velocity_mps: float = 0.0
    acceleration_mps2: float = 0.0
    accel_rate_hz: float = 0.0
    camera_fps: float = 0.0
    camera_decimation: int = 1
    camera_processed_fps: float = 0.0
    perception_note: str = ""
    inputs: tuple[str, ...] = ()
    fault: Fault | None = None
    trial_number: int = 0          # the running trial, else the last one (0 = none yet)
    trial_progress: float = 0.0
    queued_s: float = 0.0
    underruns: int = 0
    min_queued_s: float | None = None
    calibration_id: str | None = None
    calibration_age_s: float | None = None
    calibration_nominal: bool = True
    session_dir: str | None = None
    message: str = ""
