"""tag36h11 detection with cv2.aruco, and a tracker that searches only around predicted positions.

``TagTracker.detect(image, t)`` returns {tag id: corners (4, 2) px} in the aruco corner order
(top-left, top-right, bottom-right, bottom-left of the printed tag).  After one full-frame
detection it predicts each tag's corners at the next frame time (constant velocity in pixels),
detects only inside a region of interest around each prediction, and falls back to a full-frame
detection when a tracked tag is lost (at most once every ``full_retry_s`` while a tag stays away,
so a permanently occluded tag does not cost a full frame every time).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import AbstractSet

import cv2
import numpy as np

TAG_DICTIONARY = cv2.aruco.DICT_APRILTAG_36h11


def make_detector(*, refine: str = "subpix", single_window: int | None = None) -> cv2.aruco.ArucoDetector:
    """An ArucoDetector for tag36h11 with sub-pixel corner refinement.

    refine: "subpix" (cornerSubPix, fast) or "apriltag" (AprilTag's edge refinement, slower).
    single_window: one adaptive-threshold window (px) instead of OpenCV's 3..23 sweep (for ROIs).
    """
    p = cv2.aruco.DetectorParameters()
    if refine == "subpix":
        p.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        p.cornerRefinementWinSize = 4
        p.cornerRefinementMaxIterations = 40
        p.cornerRefinementMinAccuracy = 0.005
    elif refine == "apriltag":
        p.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_APRILTAG
    elif refine != "none":
        raise ValueError(f"refine = {refine!r}: must be 'subpix', 'apriltag' or 'none'")
    if single_window is not None:
        p.adaptiveThreshWinSizeMin = int(single_window)
        p.adaptiveThreshWinSizeMax = int(single_window)
        p.adaptiveThreshWinSizeStep = 10
    return cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(TAG_DICTIONARY), p)


def detect_tags(detector: cv2.aruco.ArucoDetector, image: np.ndarray,
                wanted: set[int] | None = None) -> dict[int, np.ndarray]:
    """Full-frame detection: {id: corners (4, 2) float64 px} (ids outside `wanted` are ignored)."""
    corners, ids, _ = detector.detectMarkers(image)
    out: dict[int, np.ndarray] = {}
    if ids is None:
        return out
    for c, raw_id in zip(corners, ids.ravel()):
        i = int(raw_id)
        if wanted is None or i in wanted:
            out[i] = c.reshape(4, 2).astype(np.float64)
    return out


@dataclass
class _Track:
    corners: np.ndarray          # (4, 2) px at time t
    t: float
    vel: np.ndarray = field(default_factory=lambda: np.zeros(2))  # px/s of the centre


@dataclass
class TrackerStats:
    frames: int = 0
    full_frames: int = 0
    roi_detections: int = 0
    lost: int = 0


class TagTracker:
    """Detect the bed's tags frame after frame, cheaply.

    tag_ids: the tags to look for.  roi_margin: ROI half-size as a multiple of the tag's size in
    pixels (plus the predicted motion uncertainty).
    """

    def __init__(self, tag_ids: tuple[int, ...] | list[int], *, refine: str = "subpix",
                 roi_margin: float = 0.45, full_retry_s: float = 0.1, tracking: bool = True) -> None:
        self.tag_ids = tuple(int(i) for i in tag_ids)
        if not self.tag_ids:
            raise ValueError("tag_ids: must name at least one tag")
        self.wanted = set(self.tag_ids)
        self.full = make_detector(refine=refine)
        self.roi = make_detector(refine=refine, single_window=13)
        self.roi_margin = float(roi_margin)
        self.full_retry_s = float(full_retry_s)
        self.tracking = bool(tracking)
        self.tracks: dict[int, _Track] = {}
        self.stats = TrackerStats()
        self._last_full_t = -math.inf

    def reset(self) -> None:
        self.tracks.clear()
        self._last_full_t = -math.inf

    def _predict(self, tr: _Track, t: float) -> np.ndarray:
        return tr.corners + tr.vel * (t - tr.t)

    def _update(self, found: dict[int, np.ndarray], t: float, reacquired: AbstractSet[int] = frozenset()) -> None:
        for i, c in found.items():
            old = self.tracks.get(i)
            if old is not None and t > old.t and i not in reacquired:
                step = c.mean(0) - old.corners.mean(0)
                size = float(np.linalg.norm(c[0] - c[2]))
                # A jump larger than the tag (re-acquired after a loss) says nothing about velocity.
                ok = (t - old.t) < 0.25 and float(np.linalg.norm(step)) < size
                vel = step / (t - old.t) if ok else np.zeros(2)
            else:
                vel = np.zeros(2)
            self.tracks[i] = _Track(c, t, vel)
        for i in list(self.tracks):
            if i not in found:
                del self.tracks[i]

    def _full(self, image: np.ndarray, t: float) -> dict[int, np.ndarray]:
        self.stats.full_frames += 1
        self._last_full_t = t
        return detect_tags(self.full, image, self.wanted)

    def detect(self, image: np.ndarray, t: float) -> dict[int, np.ndarray]:
        """Tags visible in `image` (grey uint8) taken at time t (s)."""
        self.stats.frames += 1
        if not self.tracking or not self.tracks:
            full = self._full(image, t)
            self._update(full, t)
            return full
        h, w = image.shape[:2]
        found: dict[int, np.ndarray] = {}
        lost = False
        for i, tr in list(self.tracks.items()):
            pred = self._predict(tr, t)
            size = float(np.linalg.norm(pred[0] - pred[2]))  # diagonal, px
            motion = float(np.linalg.norm(tr.vel)) * max(t - tr.t, 0.0) * 0.5
            m = self.roi_margin * size + motion + 6.0
            x0 = max(0, int(pred[:, 0].min() - m))
            x1 = min(w, int(pred[:, 0].max() + m) + 1)
            y0 = max(0, int(pred[:, 1].min() - m))
            y1 = min(h, int(pred[:, 1].max() + m) + 1)
            if x1 - x0 < 16 or y1 - y0 < 16:
                lost = True
                continue
            self.stats.roi_detections += 1
            got = detect_tags(self.roi, image[y0:y1, x0:x1], {i})
            if i in got:
                found[i] = got[i] + np.array([x0, y0], dtype=np.float64)
            else:
                lost = True
        missing = len(found) < len(self.tag_ids)
        if lost or (missing and t - self._last_full_t >= self.full_retry_s):
            if lost:
                self.stats.lost += 1
            full = self._full(image, t)
            reacquired = {i for i in full if i not in found}
            for i, c in full.items():
                found.setdefault(i, c)
            self._update(found, t, reacquired)
            return found
        self._update(found, t)
        return found
