"""Camera intrinsics from chessboard or ChArUco views: detection (findChessboardCorners +
cornerSubPix, or the ChArUco detector), cv2.calibrateCamera, reprojection RMS.

Refused (CalibrationError) when fewer than ``min_views`` distinct views show the board, when the
views are too similar (board tilt spread or image coverage too small: the focal length would be
poorly determined), or when the reprojection RMS exceeds the tolerance.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

import cv2
import numpy as np

from shakebot_tui.calibration.errors import CalibrationError, CalibrationStopped
from shakebot_tui.calibration.record import INTRINSICS_TOLERANCE_PX, IntrinsicsFit

Progress = Callable[[float, str], None]

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm")
MIN_VIEWS = 8
MIN_TILT_SPREAD_DEG = 10.0   # largest angle between two board normals must reach this
MIN_COVERAGE = 0.25          # fraction of an 8 x 8 image grid that board corners must visit
DUPLICATE_PX = 3.0           # two views whose corners differ by less than this (RMS) are one view
_SUBPIX = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-3)


@dataclass(frozen=True)
class BoardSpec:
    """The calibration board: kind 'chessboard' (pattern_size = inner corners cols x rows) or
    'charuco' (pattern_size = inner corners; the board has cols+1 x rows+1 squares of DICT_4X4_50
    markers of side marker_m)."""

    kind: str = "chessboard"
    pattern_size: tuple[int, int] = (9, 6)
    square_m: float = 0.03
    marker_m: float = 0.021

    def __post_init__(self) -> None:
        if self.kind not in ("chessboard", "charuco"):
            raise ValueError(f"board kind = {self.kind!r}: must be 'chessboard' or 'charuco'")
        c, r = self.pattern_size
        if c < 2 or r < 2:
            raise ValueError(f"pattern_size = {self.pattern_size}: needs at least 2 x 2 inner corners")
        if not (0 < self.square_m <= 1.0) or (self.kind == "charuco" and not (0 < self.marker_m < self.square_m)):
            raise ValueError(f"square_m = {self.square_m} / marker_m = {self.marker_m}: need 0 < marker_m < "
                             f"square_m <= 1 m")

    def object_points(self) -> np.ndarray:
        """Chessboard inner corners (cols*rows, 3), m, in findChessboardCorners order."""
        c, r = self.pattern_size
        g = np.zeros((r * c, 3), np.float32)
        g[:, :2] = np.mgrid[0:c, 0:r].T.reshape(-1, 2) * self.square_m
        return g

    def charuco_board(self):
        c, r = self.pattern_size
        return cv2.aruco.CharucoBoard((c + 1, r + 1), self.square_m, self.marker_m,
                                      cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50))


@dataclass(frozen=True, eq=False)
class IntrinsicsResult:
    fit: IntrinsicsFit
    views_given: int
    views_detected: int
    views_used: int                       # distinct views given to calibrateCamera
    per_view_rms_px: tuple[float, ...]
    tilt_spread_deg: float
    coverage: float
    rvecs: tuple[np.ndarray, ...] = field(repr=False, default=())
    tvecs: tuple[np.ndarray, ...] = field(repr=False, default=())


def _gray(img: np.ndarray) -> np.ndarray:
    a = np.asarray(img)
    if a.ndim == 3:
        a = cv2.cvtColor(a, cv2.COLOR_BGR2GRAY)
    if a.dtype != np.uint8:
        a = np.clip(a, 0, 255).astype(np.uint8)
    return a


def load_images(folder: str | Path) -> list[np.ndarray]:
    """Every image file in a folder (sorted by name), as grey uint8."""
    p = Path(folder)
    if not p.is_dir():
        raise CalibrationError(f"{p}: not a folder of board images")
    out = []
    for f in sorted(p.iterdir()):
        if f.suffix.lower() in IMAGE_SUFFIXES:
            img = cv2.imread(str(f), cv2.IMREAD_GRAYSCALE)
            if img is None:
                raise CalibrationError(f"{f}: not a readable image")
            out.append(img)
    if not out:
        raise CalibrationError(f"{p}: no images ({', '.join(IMAGE_SUFFIXES)}) in the folder")
    return out


def detect_chessboard(image: np.ndarray, board: BoardSpec) -> np.ndarray | None:
    """Sub-pixel inner corners (N, 1, 2) float32, or None when the whole board is not found."""
    g = _gray(image)
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    ok, corners = cv2.findChessboardCorners(g, tuple(board.pattern_size), flags=flags)
    if not ok:
        return None
    return cv2.cornerSubPix(g, corners, (5, 5), (-1, -1), _SUBPIX)


def detect_charuco(image: np.ndarray, board: BoardSpec) -> tuple[np.ndarray, np.ndarray] | None:
    """(object points (N, 3), image points (N, 2)) of the ChArUco corners seen, or None (< 6)."""
    g = _gray(image)
    cb = board.charuco_board()
    det = cv2.aruco.CharucoDetector(cb)
    corners, ids, _, _ = det.detectBoard(g)
    if ids is None or len(ids) < 6:
        return None
    obj, img = cb.matchImagePoints(corners, ids)
    if obj is None or len(obj) < 6:
        return None
    return obj.reshape(-1, 3).astype(np.float32), img.reshape(-1, 2).astype(np.float32)


def _distinct(views: list[tuple[np.ndarray, np.ndarray]]) -> list[tuple[np.ndarray, np.ndarray]]:
    """Drop views whose image points repeat an earlier view's (within DUPLICATE_PX RMS)."""
    kept: list[tuple[np.ndarray, np.ndarray]] = []
    for obj, img in views:
        dup = False
        for o2, i2 in kept:
            if obj.shape == o2.shape and np.allclose(obj, o2):
                d = np.sqrt(np.mean(np.sum((img - i2) ** 2, axis=1)))
                d_rev = np.sqrt(np.mean(np.sum((img[::-1] - i2) ** 2, axis=1)))
                if min(d, d_rev) < DUPLICATE_PX:
                    dup = True
                    break
        if not dup:
            kept.append((obj, img))
    return kept


def _coverage(views: Iterable[np.ndarray], size: tuple[int, int], cells: int = 8) -> float:
    w, h = size
    hit = np.zeros((cells, cells), bool)
    for img in views:
        cx = np.clip((img[:, 0] / w * cells).astype(int), 0, cells - 1)
        cy = np.clip((img[:, 1] / h * cells).astype(int), 0, cells - 1)
        hit[cy, cx] = True
    return float(hit.mean())


def _tilt_spread_deg(rvecs: Sequence[np.ndarray]) -> float:
    normals = np.array([cv2.Rodrigues(np.asarray(r, float))[0][:, 2] for r in rvecs])
    cos = np.clip(normals @ normals.T, -1.0, 1.0)
    return float(np.degrees(np.arccos(cos.min())))


def calibrate_from_points(object_points: Sequence[np.ndarray], image_points: Sequence[np.ndarray],
                          image_size: tuple[int, int], *, min_views: int = MIN_VIEWS,
                          tolerance_px: float = INTRINSICS_TOLERANCE_PX,
                          min_tilt_spread_deg: float = MIN_TILT_SPREAD_DEG, min_coverage: float = MIN_COVERAGE,
                          views_given: int | None = None) -> IntrinsicsResult:
    """cv2.calibrateCamera on matched board points; image_size = (width, height) px."""
    views = [(np.asarray(o, np.float32).reshape(-1, 3), np.asarray(i, np.float32).reshape(-1, 2))
             for o, i in zip(object_points, image_points)]
    detected = len(views)
    given = detected if views_given is None else views_given
    if detected < min_views:
        raise CalibrationError(f"intrinsics: the board was found in {detected} of {given} views, at least "
                               f"{min_views} are needed (show the whole board, vary its pose)")
    views = _distinct(views)
    if len(views) < min_views:
        raise CalibrationError(f"intrinsics: only {len(views)} distinct views among {detected} (the rest repeat "
                               f"an earlier pose); at least {min_views} different poses are needed")
    w, h = image_size
    coverage = _coverage((i for _, i in views), (w, h))
    if coverage < min_coverage:
        raise CalibrationError(f"intrinsics: the board covered {coverage:.0%} of the image, at least "
                               f"{min_coverage:.0%} is needed (move it towards the corners and edges)")
    objs = [o for o, _ in views]
    imgs = [i.reshape(-1, 1, 2) for _, i in views]
    rms, K, dist, rvecs, tvecs = cv2.calibrateCamera(objs, imgs, (w, h), None, None)
    spread = _tilt_spread_deg(rvecs)
    if spread < min_tilt_spread_deg:
        raise CalibrationError(f"intrinsics: the views are too similar (board tilts span {spread:.1f} deg, at "
                               f"least {min_tilt_spread_deg:.0f} deg are needed): tilt the board more")
    per_view = []
    for o, i, r, t in zip(objs, imgs, rvecs, tvecs):
        p, _ = cv2.projectPoints(o, r, t, K, dist)
        per_view.append(float(np.sqrt(np.mean(np.sum((p.reshape(-1, 2) - i.reshape(-1, 2)) ** 2, axis=1)))))
    fit = IntrinsicsFit.from_arrays(K, dist, rms, w, h, len(views), tolerance_px)
    if not np.isfinite(rms) or rms > tolerance_px:
        raise CalibrationError(f"intrinsics: reprojection RMS {rms:.3f} px exceeds the tolerance "
                               f"{tolerance_px:.3f} px over {len(views)} views; refused, nothing saved")
    fit.check()
    return IntrinsicsResult(fit=fit, views_given=given, views_detected=detected, views_used=len(views),
                            per_view_rms_px=tuple(per_view), tilt_spread_deg=spread, coverage=coverage,
                            rvecs=tuple(rvecs), tvecs=tuple(tvecs))


def _image_of(item: Any) -> np.ndarray:
    """A drivers.base.Frame's image, or the item itself (an image)."""
    image: np.ndarray = getattr(item, "image", item)
    return image


def calibrate_intrinsics(images: str | Path | Sequence, board: BoardSpec | None = None, *,
                         min_views: int = MIN_VIEWS, tolerance_px: float = INTRINSICS_TOLERANCE_PX,
                         min_tilt_spread_deg: float = MIN_TILT_SPREAD_DEG, min_coverage: float = MIN_COVERAGE,
                         progress: Progress | None = None,
                         stop_event: threading.Event | None = None) -> IntrinsicsResult:
    """Detect the board in every image (a folder, or a list of images / drivers.base.Frame) and
    calibrate. All images must have the same size."""
    board = board or BoardSpec()
    progress = progress or (lambda f, m: None)
    if isinstance(images, (str, Path)):
        imgs = load_images(images)
    else:
        imgs = [_image_of(im) for im in images]
    if not imgs:
        raise CalibrationError("intrinsics: no images given")
    sizes = {(int(np.asarray(i).shape[1]), int(np.asarray(i).shape[0])) for i in imgs}
    if len(sizes) != 1:
        raise CalibrationError(f"intrinsics: the images differ in size ({sorted(sizes)}); use one camera mode")
    size = sizes.pop()
    objs, pts = [], []
    obj_cb = board.object_points()
    for k, img in enumerate(imgs):
        if stop_event is not None and stop_event.is_set():
            raise CalibrationStopped("intrinsics: stopped by the operator; nothing saved")
        if board.kind == "chessboard":
            c = detect_chessboard(img, board)
            if c is not None:
                objs.append(obj_cb)
                pts.append(c.reshape(-1, 2))
        else:
            r = detect_charuco(img, board)
            if r is not None:
                objs.append(r[0])
                pts.append(r[1])
        progress(0.9 * (k + 1) / len(imgs), f"intrinsics: board found in {len(pts)} of {k + 1} views")
    res = calibrate_from_points(objs, pts, size, min_views=min_views, tolerance_px=tolerance_px,
                                min_tilt_spread_deg=min_tilt_spread_deg, min_coverage=min_coverage,
                                views_given=len(imgs))
    progress(1.0, f"intrinsics: fx {res.fit.fx:.1f} px, fy {res.fit.fy:.1f} px, RMS {res.fit.rms_px:.3f} px "
                  f"over {res.views_used} views")
    return res
