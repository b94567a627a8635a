"""Accelerometer processing: sensor-frame samples (gravity included) -> signed bed acceleration.

1. The mean of the still samples before the motion is gravity plus the sensor bias; it is removed
   (the two cannot be told apart from one orientation, and neither moves the bed).
2. The bed axis in the sensor frame is the calibrated mounting rotation's first row when given,
   otherwise the principal axis of the motion samples (SVD).
3. The projection on the axis is the signed bed acceleration; its sign is fixed against the
   camera displacement (the acceleration must correlate positively with the second derivative of
   x) or against a given axis hint.
4. Zero-phase Butterworth low-pass (filtfilt).
The paper's unsigned magnitude |a - a_still| is available with magnitude=True, for comparison.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.signal import butter, sosfiltfilt


@dataclass(frozen=True)
class BedAcceleration:
    t: np.ndarray = field(repr=False)     # s
    a: np.ndarray = field(repr=False)     # m/s^2 along the bed axis (unsigned if magnitude)
    axis: np.ndarray                      # unit bed axis in the sensor frame
    still_mean: np.ndarray                # gravity + bias removed, m/s^2 (sensor frame)
    still_std: float                      # noise std along the axis from the still samples, m/s^2
    rate_hz: float
    cutoff_hz: float | None
    magnitude: bool = False


def lowpass(a: np.ndarray, rate_hz: float, cutoff_hz: float, order: int = 4) -> np.ndarray:
    """Zero-phase Butterworth low-pass of uniformly sampled data."""
    nyq = rate_hz / 2.0
    if not 0 < cutoff_hz < nyq:
        raise ValueError(f"cutoff_hz = {cutoff_hz}: must be in (0, {nyq:g}) Hz for {rate_hz:g} Hz samples")
    sos = butter(order, cutoff_hz / nyq, output="sos")
    if a.shape[0] <= 3 * (2 * len(sos) + 1):
        return a.copy()
    return sosfiltfilt(sos, a, axis=0)


def process_acceleration(t: np.ndarray, acc: np.ndarray, *, still_until: float | None = None,
                         still_s: float = 0.3, rotation: np.ndarray | None = None,
                         axis_hint: np.ndarray | None = None,
                         camera: tuple[np.ndarray, np.ndarray] | None = None,
                         cutoff_hz: float | None = None, magnitude: bool = False) -> BedAcceleration:
    """Signed bed acceleration from 3-axis samples (t (n,) s, acc (n, 3) m/s^2 with gravity).

    still_until: clock time before which the bed is still (default t[0] + still_s).
    rotation: calibrated 3x3 sensor->bed rotation (its first row is the bed axis).
    axis_hint / camera=(t_cam, x_cam): fix the sign of the principal axis.
    cutoff_hz: low-pass corner (default min(25 Hz, 0.3 x sample rate)); 0 disables it.
    """
    t = np.asarray(t, float)
    acc = np.asarray(acc, float).reshape(-1, 3)
    if t.size != acc.shape[0] or t.size < 8:
        raise ValueError(f"accelerometer: need at least 8 samples with matching times, got {t.size}/{acc.shape[0]}")
    if np.any(np.diff(t) <= 0):
        raise ValueError("accelerometer: sample times must be strictly increasing")
    rate = 1.0 / float(np.median(np.diff(t)))
    t_still = t[0] + still_s if still_until is None else float(still_until)
    still = t < t_still
    if still.sum() < 3:
        raise ValueError(f"accelerometer: only {int(still.sum())} still samples before t = {t_still:.3f} s; "
                         "record at least a few before the motion starts")
    mean = acc[still].mean(0)
    dyn = acc - mean
    if rotation is not None:
        R = np.asarray(rotation, float)
        if R.shape != (3, 3):
            raise ValueError("rotation: must be a 3x3 sensor->bed rotation")
        axis = R[0] / np.linalg.norm(R[0])
    else:
        moving = dyn[~still] if (~still).sum() >= 3 else dyn
        _, _, vt = np.linalg.svd(moving - moving.mean(0), full_matrices=False)
        axis = vt[0]
    a = dyn @ axis
    if rotation is None:
        sign = 1.0
        if axis_hint is not None:
            sign = 1.0 if float(np.dot(axis, axis_hint)) >= 0 else -1.0
        elif camera is not None:
            sign = _sign_from_camera(t, a, *camera)
        axis, a = axis * sign, a * sign
    if cutoff_hz is None:
        cutoff_hz = min(25.0, 0.3 * rate)
    cut = float(cutoff_hz) if cutoff_hz else None
    if magnitude:
        a = np.linalg.norm(dyn, axis=1)
        if cut:
            a = np.abs(lowpass(a, rate, cut))
    elif cut:
        a = lowpass(a, rate, cut)
    return BedAcceleration(t=t, a=a, axis=axis, still_mean=mean, still_std=float(np.std(dyn[still] @ axis)),
                           rate_hz=rate, cutoff_hz=cut, magnitude=magnitude)


def _sign_from_camera(t: np.ndarray, a: np.ndarray, t_cam: np.ndarray, x_cam: np.ndarray) -> float:
    """+1 if the acceleration correlates positively with the camera's (smoothed) second derivative.

    Integrating the accelerometer twice instead would drift with sampling errors (a 20 Hz stream),
    so the comparison is made in acceleration, sample by sample.
    """
    t_cam = np.asarray(t_cam, float)
    x_cam = np.asarray(x_cam, float)
    if t_cam.size < 7:
        return 1.0
    a_cam = np.gradient(np.gradient(x_cam, t_cam), t_cam)
    a_cam = np.convolve(a_cam, np.ones(5) / 5.0, mode="same")
    ok = (t >= t_cam[0]) & (t <= t_cam[-1])
    if ok.sum() < 3:
        return 1.0
    c = float(np.dot(a[ok], np.interp(t[ok], t_cam, a_cam)))
    return 1.0 if c >= 0 or not math.isfinite(c) else -1.0
