"""The switch distance cross-checked by the camera (issue 16 item 1).

The step size rests on one hand-typed length, the rig file's ``travel_between_switches_m``: 1.2 mm
off there puts the step size, sigma and every move 0.3 % off with zero residuals. The camera holds a
second, independent length: the printed tag size (``camera.tag_size_m``) seen through the calibrated
intrinsics. Two still bed positions near the ends of the travel, both reached moving +x (the same
backlash at both), are read by the tags with AprilTag's edge refinement (no sub-pixel corner bias,
which would shrink the tags by ~0.5 %); the tag displacement over the step count between them is
the camera's metres per step, and times the switch-to-switch count it is the camera's switch
distance. Calibration reports both and warns beyond 0.2 % (switch_trips.TravelCheck.warning).
"""

from __future__ import annotations

import threading
from typing import Callable

from drivers.rigtypes import Rig
from shakebot_tui.calibration.errors import CalibrationError
from shakebot_tui.calibration.moves import move_to, settle
from shakebot_tui.calibration.record import IntrinsicsFit
from shakebot_tui.calibration.switch_trips import CROSSCHECK_LIMIT, TravelCheck, TravelResult
from shakebot_tui.calibration.tagview import TagView
from shakebot_tui.perception.intrinsics import CameraIntrinsics

Progress = Callable[[float, str], None]

APPROACH_M = 0.003      # each reading position is reached by a final +x move of this length
FRAMES = 6              # frames averaged per reading


def camera_travel(rig: Rig, travel: TravelResult, intrinsics: CameraIntrinsics | IntrinsicsFit, *,
                  frames: int = FRAMES, settle_s: float = 0.3, limit: float = CROSSCHECK_LIMIT,
                  progress: Progress | None = None, stop_event: threading.Event | None = None) -> TravelCheck:
    """Measure the switch distance with the camera on a homed rig (after measure_travel).

    The two readings lie the rig's travel margin (+ the approach) inside each switch; the bed is
    parked at the lower one afterwards. CalibrationError when the camera sees no tag."""
    bar = progress or (lambda f, m: None)
    mech = rig.config.mechanics
    step = travel.step_m
    lo = mech.travel_margin_m + 2 * APPROACH_M
    hi = travel.travel_m - mech.travel_margin_m
    if hi - lo < 0.05:
        raise CalibrationError(f"switch distance cross-check: usable travel {lo:.3f}..{hi:.3f} m is too short")
    view = TagView(rig, intrinsics, frames=frames, stop_event=stop_event, refine="apriltag")

    def reach(x: float) -> int:
        move_to(rig, x - APPROACH_M, step, stop_event=stop_event, what="switch distance cross-check")
        n = move_to(rig, x, step, stop_event=stop_event, what="switch distance cross-check")
        settle(rig, settle_s, stop_event)
        return n

    bar(0.0, "switch distance cross-check: reading the tags near the left switch")
    n_lo = reach(lo)
    view.set_reference()
    model = view.estimator.model
    tags = tuple(sorted(model.corners)) if model is not None else ()
    bar(0.5, "switch distance cross-check: reading the tags near the right switch")
    n_hi = reach(hi)
    reading = view.read()
    move_to(rig, lo, step, stop_event=stop_event, what="switch distance cross-check")
    if reading is None:
        raise CalibrationError("switch distance cross-check: the camera lost the tags near the right switch "
                               "(check that it sees the whole travel)")
    camera_step = reading.value / (n_hi - n_lo)
    check = TravelCheck(file_m=travel.travel_m, camera_m=camera_step * travel.steps, span_m=reading.value,
                        tags=tags, limit=limit)
    bar(1.0, f"switch distance: rig file {check.file_m * 1e3:.2f} mm, camera {check.camera_m * 1e3:.2f} mm "
             f"({check.deviation * 100:+.3f} %)")
    return check
