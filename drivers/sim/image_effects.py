"""What a real camera does to a frame after the optics: lighting that drifts (auto-exposure hunting,
a lamp that flickers or a cloud over a window) and MJPEG compression (a UVC camera's blocky 8x8
DCT artefacts). Pure functions of the image and their settings; the simulated camera applies them
in the sensor's order: light -> sensor noise (drivers.sim.camera) -> JPEG encoder.
"""

from __future__ import annotations

import math

import cv2
import numpy as np


def light_gain(t_s: float, drift: float, period_s: float) -> float:
    """The frame's overall exposure gain (1 = nominal) at time t_s, s: 1 + drift sin(2 pi t / period)."""
    return 1.0 + drift * math.sin(2.0 * math.pi * t_s / period_s)


def light_ramp(width: int, height: int, gradient: float) -> np.ndarray:
    """A static illumination gradient (float32, height x width): from 1 - gradient/2 at the left
    edge to 1 + gradient/2 at the right (a lamp on one side of the rig)."""
    x = np.linspace(-0.5, 0.5, width, dtype=np.float32) * np.float32(gradient) + np.float32(1.0)
    return np.ascontiguousarray(np.broadcast_to(x, (height, width)))


def apply_light(img: np.ndarray, gain: float, ramp: np.ndarray | None) -> np.ndarray:
    """Grey levels scaled by gain (and the ramp, when given), rounded and saturated to uint8."""
    if ramp is None:
        return cv2.convertScaleAbs(img, alpha=gain)
    return cv2.multiply(img, ramp, scale=gain, dtype=cv2.CV_8U)


def jpeg_roundtrip(img: np.ndarray, quality: int) -> np.ndarray:
    """The grey image JPEG-encoded at quality (1-100) and decoded again, as an MJPEG stream delivers it."""
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise RuntimeError("cv2.imencode(.jpg) failed")
    out = cv2.imdecode(buf, cv2.IMREAD_GRAYSCALE)
    if out is None:
        raise RuntimeError("cv2.imdecode(.jpg) failed")
    return out


def box_kernel(length_px: float) -> np.ndarray:
    """A centred 1-D box of width length_px (> 0) sampled on whole pixels: each tap the overlap of
    its pixel [k - 1/2, k + 1/2] with [-L/2, L/2], normalised (a fractional length keeps its exact
    mean and variance)."""
    half = length_px / 2.0
    n = max(int(math.ceil(half + 0.5)) - 1, 0)
    k = np.arange(-n, n + 1, dtype=np.float64)
    w = np.clip(np.minimum(k + 0.5, half) - np.maximum(k - 0.5, -half), 0.0, None)
    return w / w.sum()


def motion_smear(img: np.ndarray, length_px: float) -> np.ndarray:
    """The bed's travel over the exposure as a horizontal box blur of length_px pixels (the bed axis
    runs along the image rows within a few degrees; a steady speed over the exposure smears each
    point uniformly along it). Below 0.05 px the image is returned as is."""
    if not (length_px >= 0.05):
        return img
    k = box_kernel(float(length_px)).astype(np.float32).reshape(1, -1)
    return cv2.filter2D(img, -1, k, borderType=cv2.BORDER_REPLICATE)
