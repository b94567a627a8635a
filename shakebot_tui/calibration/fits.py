"""The fitted values a calibration record holds, each with its evidence and tolerance: Fit (step,
sigma, gamma) and IntrinsicsFit (the camera), and the caps no record may loosen."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from shakebot_tui.calibration.errors import CalibrationError

# Default tolerances (a fit is refused when its RMS residual exceeds them).
STEP_TOLERANCE_M = 0.5e-3       # pass-to-pass spread of the switch-to-switch travel, m
SIGMA_TOLERANCE_M = 0.5e-3      # RMS of D - sigma d over the bed positions, m
GAMMA_TOLERANCE_M = 0.5e-3      # RMS of D' - gamma D over the half-cosine moves, m
INTRINSICS_TOLERANCE_PX = 1.0   # reprojection RMS, px

# Hard caps: no record may declare a looser tolerance than these.
MAX_TOLERANCE_M = 2e-3
MAX_TOLERANCE_PX = 3.0

# Plausible value ranges (a value outside them means a wrong setup, not a calibration).
STEP_RANGE_M = (1e-7, 1e-2)
SCALE_RANGE = (0.5, 2.0)        # sigma and gamma


@dataclass(frozen=True)
class Fit:
    """One calibrated scalar with the evidence behind it.

    ``residuals`` are in metres (sigma, gamma: measured minus fitted displacement; step: each pass's
    switch-to-switch travel minus the mean, at the calibrated step size).
    """

    value: float
    residuals: tuple[float, ...]
    samples: int                    # samples kept in the fit
    tolerance_m: float              # refused when rms_m > tolerance_m
    rejected: int = 0               # samples dropped as outliers
    inputs: Mapping[str, Any] = field(default_factory=dict)  # settings / raw inputs (TOML-able)

    @property
    def rms_m(self) -> float:
        r = np.asarray(self.residuals, dtype=float)
        return float(np.sqrt(np.mean(r * r))) if r.size else 0.0

    def check(self, name: str, value_range: tuple[float, float]) -> None:
        """Raise CalibrationError when this fit may not be saved."""
        lo, hi = value_range
        if not (math.isfinite(self.value) and lo <= self.value <= hi):
            raise CalibrationError(f"{name} = {self.value!r} is implausible (allowed {lo:g}..{hi:g}); "
                                   f"check the rig setup and repeat the calibration")
        if self.samples < 1:
            raise CalibrationError(f"{name}: no samples")
        if not (0 < self.tolerance_m <= MAX_TOLERANCE_M):
            raise CalibrationError(f"{name}: tolerance {self.tolerance_m!r} m is outside (0, {MAX_TOLERANCE_M:g}] m")
        if not all(math.isfinite(r) for r in self.residuals):
            raise CalibrationError(f"{name}: residuals are not finite")
        if self.rms_m > self.tolerance_m:
            raise CalibrationError(
                f"{name}: RMS residual {self.rms_m * 1e3:.3f} mm exceeds the tolerance "
                f"{self.tolerance_m * 1e3:.3f} mm over {self.samples} samples; refused, nothing saved")


@dataclass(frozen=True)
class IntrinsicsFit:
    """Pinhole camera intrinsics from cv2.calibrateCamera (pixels)."""

    K: tuple[tuple[float, float, float], ...]   # 3x3 camera matrix
    dist: tuple[float, ...]                      # OpenCV distortion coefficients (k1 k2 p1 p2 k3 ...)
    rms_px: float                                # reprojection RMS
    width: int
    height: int
    views: int                                   # board views used
    tolerance_px: float = INTRINSICS_TOLERANCE_PX

    @classmethod
    def from_arrays(cls, K: np.ndarray, dist: np.ndarray, rms_px: float, width: int, height: int,
                    views: int, tolerance_px: float = INTRINSICS_TOLERANCE_PX) -> "IntrinsicsFit":
        k = np.asarray(K, dtype=float).reshape(3, 3)
        return cls(K=tuple((float(r[0]), float(r[1]), float(r[2])) for r in k),
                   dist=tuple(float(v) for v in np.asarray(dist, dtype=float).ravel()),
                   rms_px=float(rms_px), width=int(width), height=int(height), views=int(views),
                   tolerance_px=float(tolerance_px))

    @property
    def camera_matrix(self) -> np.ndarray:
        return np.array(self.K, dtype=float)

    @property
    def dist_coeffs(self) -> np.ndarray:
        return np.array(self.dist, dtype=float)

    @property
    def fx(self) -> float:
        return self.K[0][0]

    @property
    def fy(self) -> float:
        return self.K[1][1]

    def check(self) -> None:
        k = self.camera_matrix
        if not np.all(np.isfinite(k)) or k[0, 0] <= 0 or k[1, 1] <= 0 or k[2, 2] != 1.0:
            raise CalibrationError(f"intrinsics: camera matrix {k.tolist()} is not a valid pinhole matrix")
        if not (0 < self.tolerance_px <= MAX_TOLERANCE_PX):
            raise CalibrationError(f"intrinsics: tolerance {self.tolerance_px!r} px is outside (0, {MAX_TOLERANCE_PX:g}]")
        if not (math.isfinite(self.rms_px) and self.rms_px <= self.tolerance_px):
            raise CalibrationError(f"intrinsics: reprojection RMS {self.rms_px:.3f} px exceeds the tolerance "
                                   f"{self.tolerance_px:.3f} px; refused, nothing saved")

    def to_camera_intrinsics(self):
        """As perception's CameraIntrinsics (K, dist, width, height)."""
        from shakebot_tui.perception.intrinsics import CameraIntrinsics

        return CameraIntrinsics(K=self.camera_matrix, dist=self.dist_coeffs, width=self.width, height=self.height)
