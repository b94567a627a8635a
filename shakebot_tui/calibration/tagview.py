"""Still-bed tag measurements for the calibrations: frames from rig.camera -> perception's tag
tracker -> perception's DisplacementEstimator (raw, sigma = 1) averaged over a few frames."""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np

from drivers.rigtypes import Rig
from shakebot_tui.calibration.errors import CalibrationError, CalibrationStopped
from shakebot_tui.calibration.record import IntrinsicsFit
from shakebot_tui.perception.displacement import DisplacementEstimator
from shakebot_tui.perception.sharpness import Focus, focus_of
from shakebot_tui.perception.intrinsics import CameraIntrinsics
from shakebot_tui.perception.tags import TagTracker


def camera_intrinsics(rig: Rig, intrinsics: CameraIntrinsics | IntrinsicsFit | None) -> CameraIntrinsics:
    """Calibrated intrinsics if given, else the nominal guess for the rig's camera size."""
    if intrinsics is None:
        return CameraIntrinsics.nominal(rig.config.camera.width, rig.config.camera.height)
    if isinstance(intrinsics, IntrinsicsFit):
        return intrinsics.to_camera_intrinsics()
    return intrinsics


@dataclass(frozen=True)
class TagReading:
    """Raw (sigma = 1) tag displacement along the bed axis relative to the reference, m."""

    value: float
    spread: float       # standard deviation over the frames, m
    frames: int         # frames that saw at least one reference tag
    tags: float         # mean number of tags used per frame


class TagView:
    """Tag displacement of the still bed, in raw tag metres (the nominal tag size)."""

    def __init__(self, rig: Rig, intrinsics: CameraIntrinsics | IntrinsicsFit | None = None, *,
                 frames: int = 4, stop_event: threading.Event | None = None, refine: str = "edges") -> None:
        if rig.camera is None:
            raise CalibrationError("the rig has no camera (camera.enabled = false): tag calibrations need one")
        self.rig = rig
        self.frames = max(1, int(frames))
        self.stop_event = stop_event
        cam = rig.config.camera
        intr = camera_intrinsics(rig, intrinsics)
        self.tracker = TagTracker(cam.tag_ids, refine=refine, intrinsics=intr)
        self.estimator = DisplacementEstimator(intr, cam.tag_size_m, sigma=1.0)

    def grab(self) -> list[dict[int, np.ndarray]]:
        """Tag detections of ``frames`` fresh frames (bounded wait: 1 s + 3 frame periods each)."""
        rig = self.rig
        camera = rig.camera
        assert camera is not None  # __init__ refused a rig without one
        fps = max(1.0, float(getattr(camera, "fps", rig.config.camera.fps)))
        camera.read()                           # drop frames taken while the bed moved
        t_still = rig.clock.now()               # and any that arrive late but were taken before now
        self.tracker.reset()
        out: list[dict[int, np.ndarray]] = []
        deadline = rig.clock.now() + 1.0 + 3.0 * self.frames / fps
        seen = 0
        while seen < self.frames and rig.clock.now() < deadline:
            if self.stop_event is not None and self.stop_event.is_set():
                raise CalibrationStopped("stopped by the operator; nothing saved")
            rig.clock.sleep(1.0 / fps)
            for f in camera.read():
                if f.t - rig.config.camera.latency_s < t_still:   # seen before the bed was still
                    continue
                seen += 1
                det = self.tracker.detect(f.image, f.t)
                out.append(det)
                if det:
                    self._last_image = (f.image, det)
        if seen == 0:
            raise CalibrationError("the camera delivered no frames: check that it is connected and not in use")
        return out

    def set_reference(self) -> None:
        dets = self.grab()
        if not any(dets):
            raise CalibrationError(f"the camera sees none of the bed's tags {list(self.rig.config.camera.tag_ids)}: "
                                   f"check lighting, focus, the tag ids and that nothing covers them")
        self.estimator.set_reference(dets)
        model = self.estimator.model
        self.tags_used = tuple(sorted(model.corners)) if model is not None else ()
        if self._last_image is not None:
            self.focus = focus_of(*self._last_image)

    tags_used: tuple[int, ...] = ()   # the tags of the reference (the only ones a reading can use)
    focus: Focus | None = None         # the tags' edge blur at the reference
    _last_image: tuple[np.ndarray, dict[int, np.ndarray]] | None = None

    def missing_tags(self) -> tuple[int, ...]:
        """Configured tags the reference did not see."""
        return tuple(i for i in self.rig.config.camera.tag_ids if i not in self.tags_used)

    def read(self) -> TagReading | None:
        """Mean raw displacement over fresh frames, or None if no reference tag was seen."""
        vals, ntags = [], []
        for d in self.grab():
            if not d:
                continue
            m = self.estimator.measure(d)
            if m is not None:
                vals.append(m[0])
                ntags.append(m[1])
        if not vals:
            return None
        v = np.asarray(vals)
        return TagReading(value=float(np.mean(v)), spread=float(np.std(v)), frames=len(v),
                          tags=float(np.mean(ntags)))
