"""tag36h11 detection with cv2.aruco, and a tracker that searches only around predicted positions.

``TagTracker.detect(image, t)`` returns {tag id: corners (4, 2) px} in the aruco corner order
(top-left, top-right, bottom-right, bottom-left of the printed tag).  After one full-frame
detection it predicts each tag's corners at the next frame time (constant velocity in pixels) and
falls back to a full-frame detection when a tracked tag is lost (at most once every
``full_retry_s`` while a tag stays away, so a permanently occluded tag does not cost a full frame
every time).

With ``refine="edges"`` (the default) the corners are the intersections of the black square's
four fitted edges (perception.edges: no blur-dependent bias, unbiased under motion blur), and a
tracked tag is re-measured from its predicted quad alone, without decoding it: about half the
CPU of an aruco detection in its region of interest. The edges must then pass checks (contrast
against the tag's own at detection, the edge points' scatter, a jump within a third of a cell)
or the tag is detected in its region of interest; each tag is also decoded there every
``verify_s``, so a wrong or vanished tag cannot be followed for long. Other refine methods
("subpix", "apriltag", "none") use aruco's own corners and detect in the region every frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import AbstractSet

import cv2
import numpy as np

from shakebot_tui.perception.edges import CELLS, EdgeFit, refine_quads
from shakebot_tui.perception.intrinsics import CameraIntrinsics

REFINE_METHODS = ("edges", "subpix", "apriltag", "none")
EDGE_MAX_RMS_PX = 0.6          # edge points' scatter about their lines beyond which edges are not trusted
EDGE_MIN_CONTRAST = 0.5        # of the tag's contrast when it was last decoded
EDGE_MAX_JUMP_CELLS = 0.35     # refined corners this far from the prediction: not the same square
TAG_DICTIONARY = cv2.aruco.DICT_APRILTAG_36h11


def make_detector(*, refine: str = "subpix", single_window: int | None = None) -> cv2.aruco.ArucoDetector:
    """An ArucoDetector for tag36h11 with sub-pixel corner refinement.

    refine: "subpix" (cornerSubPix, fast) or "apriltag" (AprilTag's edge refinement, slower);
    "edges" detects with "subpix" (the tracker then refits the edges, perception.edges).
    single_window: one adaptive-threshold window (px) instead of OpenCV's 3..23 sweep (for ROIs).
    """
    p = cv2.aruco.DetectorParameters()
    if refine in ("subpix", "edges"):
        p.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        p.cornerRefinementWinSize = 4
        p.cornerRefinementMaxIterations = 40
        p.cornerRefinementMinAccuracy = 0.005
    elif refine == "apriltag":
        p.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_APRILTAG
    elif refine != "none":
        raise ValueError(f"refine = {refine!r}: must be one of {', '.join(REFINE_METHODS)}")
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
    contrast: float = 0.0        # grey levels, at the last decoding (edges only)
    decoded_t: float = -math.inf  # when it was last decoded by aruco


@dataclass
class TrackerStats:
    frames: int = 0
    full_frames: int = 0
    roi_detections: int = 0
    lost: int = 0
    edge_tracked: int = 0        # tags measured from their edges alone (no decoding)
    edge_rejected: int = 0       # edge fits that failed a check (the tag was detected instead)
    edge_fallbacks: int = 0      # decoded tags whose edges could not be fitted (aruco's corners used)


class TagTracker:
    """Detect the bed's tags frame after frame, cheaply.

    tag_ids: the tags to look for.  roi_margin: ROI half-size as a multiple of the tag's size in
    pixels (plus the predicted motion uncertainty).  refine: "edges" (default) or an aruco corner
    refinement (make_detector).  intrinsics: with them, edges are fitted as straight lines in the
    undistorted image (without, in pixels: about 0.05 px of lens curvature).  verify_s: how often
    an edge-tracked tag is decoded again (s).
    """

    def __init__(self, tag_ids: tuple[int, ...] | list[int], *, refine: str = "edges",
                 roi_margin: float = 0.45, full_retry_s: float = 0.1, tracking: bool = True,
                 intrinsics: CameraIntrinsics | None = None, verify_s: float = 0.5) -> None:
        self.tag_ids = tuple(int(i) for i in tag_ids)
        if not self.tag_ids:
            raise ValueError("tag_ids: must name at least one tag")
        if refine not in REFINE_METHODS:
            raise ValueError(f"refine = {refine!r}: must be one of {', '.join(REFINE_METHODS)}")
        self.wanted = set(self.tag_ids)
        self.refine = refine
        self.edges = refine == "edges"
        self.intrinsics = intrinsics
        self.full = make_detector(refine=refine)
        self.roi = make_detector(refine=refine, single_window=13)
        self.roi_margin = float(roi_margin)
        self.full_retry_s = float(full_retry_s)
        self.verify_s = float(verify_s)
        self.tracking = bool(tracking)
        self.tracks: dict[int, _Track] = {}
        self.stats = TrackerStats()
        self._last_full_t = -math.inf

    def reset(self) -> None:
        self.tracks.clear()
        self._last_full_t = -math.inf

    def _predict(self, tr: _Track, t: float) -> np.ndarray:
        return tr.corners + tr.vel * (t - tr.t)

    def _update(self, found: dict[int, np.ndarray], t: float, reacquired: AbstractSet[int] = frozenset(),
                decoded: dict[int, float] | None = None) -> None:
        """New tracks from this frame's corners; decoded: {id: contrast} of the tags aruco decoded."""
        decoded = decoded or {}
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
            if i in decoded:
                self.tracks[i] = _Track(c, t, vel, decoded[i], t)
            else:
                assert old is not None  # only a tracked tag is measured without decoding
                self.tracks[i] = _Track(c, t, vel, old.contrast, old.decoded_t)
        for i in list(self.tracks):
            if i not in found:
                del self.tracks[i]

    def _full(self, image: np.ndarray, t: float) -> dict[int, np.ndarray]:
        self.stats.full_frames += 1
        self._last_full_t = t
        return detect_tags(self.full, image, self.wanted)

    def _refit(self, image: np.ndarray, tags: dict[int, np.ndarray]) -> tuple[dict[int, np.ndarray], dict[int, float]]:
        """Decoded tags' corners from their edges (aruco's where the edges fail) and contrasts."""
        if not self.edges or not tags:
            return tags, {i: 0.0 for i in tags}
        ids = list(tags)
        fits = refine_quads(image, np.array([tags[i] for i in ids]), self.intrinsics)
        out, contrast = {}, {}
        for i, fit in zip(ids, fits):
            if fit is None:
                self.stats.edge_fallbacks += 1
            out[i] = fit.corners if fit is not None else tags[i]
            contrast[i] = fit.contrast if fit is not None else 0.0
        return out, contrast

    def _edge_ok(self, tr: _Track, pred: np.ndarray, fit: EdgeFit | None) -> bool:
        if fit is None or fit.rms_px > EDGE_MAX_RMS_PX or fit.contrast < EDGE_MIN_CONTRAST * tr.contrast:
            return False
        cell = float(np.abs(pred[2] - pred[0]).sum() + np.abs(pred[3] - pred[1]).sum()) / (4 * CELLS)  # ~ side / CELLS
        return float(np.abs(fit.corners - pred).max()) <= EDGE_MAX_JUMP_CELLS * cell

    def _edge_track(self, image: np.ndarray, t: float) -> tuple[dict[int, np.ndarray], list[int]]:
        """Tracked tags measured from their edges at the prediction, and the ids to detect in
        their ROI instead (a failed check, or the one most due for decoding again)."""
        due = [i for i, tr in self.tracks.items() if t - tr.decoded_t >= self.verify_s]
        verify = min(due, key=lambda i: self.tracks[i].decoded_t) if due else None
        ids = [i for i in self.tracks if i != verify]
        preds = {i: self._predict(self.tracks[i], t) for i in ids}
        fits = refine_quads(image, np.array([preds[i] for i in ids]), self.intrinsics) if ids else []
        found: dict[int, np.ndarray] = {}
        roi = [] if verify is None else [verify]
        for i, fit in zip(ids, fits):
            if fit is not None and self._edge_ok(self.tracks[i], preds[i], fit):
                found[i] = fit.corners
                self.stats.edge_tracked += 1
            else:
                self.stats.edge_rejected += 1
                roi.append(i)
        return found, roi

    def _roi(self, image: np.ndarray, t: float, ids: list[int]) -> tuple[dict[int, np.ndarray], bool]:
        """Detect each of ids inside its predicted region: (found corners, whether one was lost)."""
        h, w = image.shape[:2]
        found: dict[int, np.ndarray] = {}
        lost = False
        for i in ids:
            tr = self.tracks[i]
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
        return found, lost

    def detect(self, image: np.ndarray, t: float) -> dict[int, np.ndarray]:
        """Tags visible in `image` (grey uint8) taken at time t (s)."""
        self.stats.frames += 1
        if not self.tracking or not self.tracks:
            full, contrast = self._refit(image, self._full(image, t))
            self._update(full, t, decoded=contrast)
            return full
        found: dict[int, np.ndarray] = {}
        roi_ids = list(self.tracks)
        if self.edges:
            found, roi_ids = self._edge_track(image, t)
        got, lost = self._roi(image, t, roi_ids)
        got, decoded = self._refit(image, got)
        found.update(got)
        missing = len(found) < len(self.tag_ids)
        if lost or (missing and t - self._last_full_t >= self.full_retry_s):
            if lost:
                self.stats.lost += 1
            full, contrast = self._refit(image, {i: c for i, c in self._full(image, t).items() if i not in found})
            for i, c in full.items():
                found[i] = c
                decoded[i] = contrast[i]
            self._update(found, t, set(full), decoded)
            return found
        self._update(found, t, decoded=decoded)
        return found
