"""Pinhole camera intrinsics (camera matrix K in pixels + OpenCV distortion coefficients)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

NOMINAL_FOCAL_PX_PER_WIDTH = 1000.0 / 1280.0  # a 1280-px-wide camera with a ~6 mm lens: f ~ 1000 px


@dataclass(frozen=True)
class CameraIntrinsics:
    """K (3x3, px), dist (OpenCV order k1 k2 p1 p2 [k3 ...]), image size (px)."""

    K: np.ndarray = field(repr=False)
    dist: np.ndarray = field(repr=False)
    width: int
    height: int

    def __post_init__(self) -> None:
        K = np.asarray(self.K, dtype=np.float64)
        if K.shape != (3, 3) or not np.isfinite(K).all() or K[0, 0] <= 0 or K[1, 1] <= 0 or K[2, 2] != 1.0:
            raise ValueError(f"K = {np.asarray(self.K).tolist()}: must be a 3x3 camera matrix with fx, fy > 0 "
                             "and K[2][2] = 1")
        dist = np.asarray(self.dist if self.dist is not None else np.zeros(5), dtype=np.float64).reshape(-1)
        if dist.size not in (4, 5, 8, 12, 14) or not np.isfinite(dist).all():
            raise ValueError(f"dist = {dist.tolist()}: must hold 4, 5, 8, 12 or 14 finite OpenCV coefficients")
        if int(self.width) < 1 or int(self.height) < 1:
            raise ValueError(f"image size {self.width}x{self.height}: must be positive pixels")
        object.__setattr__(self, "K", K)
        object.__setattr__(self, "dist", dist)
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))

    @classmethod
    def nominal(cls, width: int, height: int, focal_px: float | None = None) -> "CameraIntrinsics":
        """Uncalibrated guess: square pixels, principal point at the image centre, no distortion."""
        f = float(focal_px) if focal_px is not None else NOMINAL_FOCAL_PX_PER_WIDTH * width
        K = np.array([[f, 0.0, (width - 1) / 2.0], [0.0, f, (height - 1) / 2.0], [0.0, 0.0, 1.0]])
        return cls(K=K, dist=np.zeros(5), width=width, height=height)

    @property
    def fx(self) -> float:
        return float(self.K[0, 0])

    @property
    def fy(self) -> float:
        return float(self.K[1, 1])

    @property
    def cx(self) -> float:
        return float(self.K[0, 2])

    @property
    def cy(self) -> float:
        return float(self.K[1, 2])

    def undistort_points(self, pts: np.ndarray) -> np.ndarray:
        """Pixel points (n, 2) -> undistorted normalised coordinates (n, 2) (accurate iteration)."""
        import cv2

        p = np.asarray(pts, dtype=np.float64).reshape(-1, 1, 2)
        if p.shape[0] == 0:
            return np.zeros((0, 2))
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 20, 1e-10)
        # cv2's stubs omit None for R and P, which OpenCV takes as "no rectification, normalised"
        n = cv2.undistortPointsIter(p, self.K, self.dist, None, None, crit)  # type: ignore[call-overload]
        return n.reshape(-1, 2)
