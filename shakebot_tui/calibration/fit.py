"""Least-squares scale fits y = s x through the origin (Moore-Penrose), with MAD outlier rejection.

Pure functions on arrays; used for sigma (tag vs step displacement) and gamma (achieved vs
commanded displacement).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shakebot_tui.calibration.errors import CalibrationError

MAD_TO_SIGMA = 1.4826  # MAD of a normal distribution x this = its standard deviation


@dataclass(frozen=True, eq=False)
class ScaleFit:
    """Result of :func:`fit_scale`: y ~ value * x (+ offset) over the kept samples."""

    value: float
    residuals: np.ndarray     # y - value * x for every sample (kept and rejected), same unit as y
    kept: np.ndarray          # bool mask of samples used in the final fit
    iterations: int
    x: np.ndarray             # the regressor of every sample
    offset: float = 0.0       # fitted intercept (0 unless intercept=True)

    @property
    def n_kept(self) -> int:
        return int(np.count_nonzero(self.kept))

    @property
    def kept_residuals(self) -> np.ndarray:
        return self.residuals[self.kept]

    @property
    def rms(self) -> float:
        r = self.kept_residuals
        return float(np.sqrt(np.mean(r * r))) if r.size else float("nan")


def lstsq_scale(x: np.ndarray, y: np.ndarray) -> float:
    """The s minimising |y - s x|^2: the Moore-Penrose solution of the overdetermined x s = y."""
    a = np.asarray(x, dtype=float).reshape(-1, 1)
    b = np.asarray(y, dtype=float).ravel()
    s = np.linalg.pinv(a) @ b
    return float(s[0])


def lstsq_scale_offset(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """(s, c) minimising |y - s x - c|^2 (Moore-Penrose solution of [x 1] (s, c) = y)."""
    xv = np.asarray(x, dtype=float).ravel()
    A = np.column_stack([xv, np.ones_like(xv)])
    s, c = np.linalg.pinv(A) @ np.asarray(y, dtype=float).ravel()
    return float(s), float(c)


def mad_sigma(r: np.ndarray) -> float:
    """Robust standard deviation of r: 1.4826 x median(|r - median(r)|)."""
    r = np.asarray(r, dtype=float)
    return float(MAD_TO_SIGMA * np.median(np.abs(r - np.median(r))))


def fit_scale(x: np.ndarray, y: np.ndarray, *, min_samples: int = 5, k: float = 4.0,
              noise_floor: float = 0.0, max_reject_fraction: float = 0.3, intercept: bool = False,
              what: str = "scale") -> ScaleFit:
    """Fit y = s x (+ c when ``intercept``) by least squares, then repeatedly drop samples whose residual is more than
    k x max(MAD sigma, noise_floor) from the median residual and refit, until nothing changes.

    Raises CalibrationError when fewer than ``min_samples`` samples are given or kept, when more
    than ``max_reject_fraction`` of them are outliers, or when x carries no information.
    """
    x = np.asarray(x, dtype=float).ravel()
    y = np.asarray(y, dtype=float).ravel()
    if x.shape != y.shape:
        raise ValueError(f"{what}: x and y differ in length ({x.size} vs {y.size})")
    finite = np.isfinite(x) & np.isfinite(y)
    if np.count_nonzero(finite) < min_samples:
        raise CalibrationError(f"{what}: {np.count_nonzero(finite)} usable samples, at least {min_samples} "
                               f"are needed (increase the sample count or check the sensor)")
    kept = finite.copy()
    s = c = 0.0
    it = 0
    for it in range(1, 21):
        xs = x[kept]
        spread_x = float(np.ptp(xs)) if intercept else float(np.sum(xs * xs))
        if spread_x <= 0.0:
            raise CalibrationError(f"{what}: every kept sample has the same x; the fit is undetermined")
        if intercept:
            s, c = lstsq_scale_offset(xs, y[kept])
        else:
            s = lstsq_scale(xs, y[kept])
        r = y - s * x - c
        rk = r[kept]
        spread = max(mad_sigma(rk), noise_floor)
        if spread <= 0.0:
            break
        new = finite & (np.abs(r - np.median(rk)) <= k * spread)
        if np.array_equal(new, kept):
            break
        kept = new
        if np.count_nonzero(kept) < min_samples:
            break
    n_kept = int(np.count_nonzero(kept))
    n = int(np.count_nonzero(finite))
    if n_kept < min_samples:
        raise CalibrationError(f"{what}: only {n_kept} of {n} samples survive outlier rejection, at least "
                               f"{min_samples} are needed")
    if n - n_kept > max_reject_fraction * n:
        raise CalibrationError(f"{what}: {n - n_kept} of {n} samples are outliers (more than "
                               f"{max_reject_fraction:.0%}); the measurement is unreliable")
    r = y - s * x - c
    return ScaleFit(value=s, residuals=r, kept=kept, iterations=it, x=x, offset=c)
