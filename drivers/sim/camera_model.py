"""The simulated camera's model: its hidden truths, its render settings and the pinhole geometry
(pixel rays through the true lens distortion, their intersection with a plane).

Hidden truths, ``[sim.truth.camera]`` (all optional; defaults below):
    fx, fy, cx, cy (px), k1, k2, p1, p2, k3      true intrinsics and distortion
    height_m                                      optical centre to the tag plane
    tilt_x_deg, tilt_y_deg                        camera tilt relative to the bed plane
    axis_angle_deg                                bed axis rotated in the image (misalignment)
    offset_x_m, offset_y_m                        bed centre offset from the optical axis
    centre_position_m                             bed coordinate x where the bed centre is at the offset
    tag_size_m                                    TRUE printed side of the black square (the nominal
                                                  value is camera_cfg.tag_size_m; perception's sigma
                                                  calibrates the ratio)
    tag_pitch_x_m, tag_pitch_y_m                  tag centre spacing along / across the bed axis
    latency_s                                     frame time stamp minus the instant the scene is seen
Rendering, ``[sim.camera]``:
    noise_std (grey levels), blur_px (Gaussian sigma, image px), cell_px (texture px per tag cell),
    bed_level, background_level, max_queue (frames kept between reads; when more are due, an evenly
    spaced max_queue of them: a simulator behind real time thins the stream, no hole), phase_s
    (first frame time),
    exposure_s (motion blur over an exposure centred on the seen instant; 0 = none, the default),
    exposure_slices (1, the default: one render smeared along the rows by the bed's travel over the
    exposure, a box as a steady speed makes, at about the cost of one render; 3: the average of
    three renders across the exposure, which also follows the out-of-plane pose within it),
    rolling_shutter_s (row read-out: the top row is seen rolling_shutter_s / 2 before the frame's
    instant, the bottom row as much after; 0 = global shutter, the default),
    timestamp_jitter_s (standard deviation of the host's frame stamp around the true instant, clipped
    at 3 sigma; 0 = exact stamps, the default),
    usb_burst_frames (frames arrive over USB in bursts of this many, k = 0..N-1, N..2N-1, ...: every
    frame of a burst is stamped at the arrival of its last frame, the true instant of that frame plus
    the jitter, so the earlier ones are late by up to N-1 periods; the frame index stays the true
    sequence number, as V4L2's; 1 = every frame on its own, the default).
    The camera's latency is [sim.truth.camera] latency_s.
    jpeg_quality (MJPEG: every frame JPEG-encoded at this quality, 1-100, and decoded, after the
    noise; 0 = off, the default), gain_drift (fractional amplitude of the exposure gain's slow
    swing, 1 + gain_drift sin(2 pi t / gain_period_s); 0 = off, the default), gain_period_s (s),
    light_gradient (fractional illumination ramp left to right across the image, 1 -/+ g/2; 0 = off,
    the default). drivers.sim.image_effects holds the maths.
The bed's small out-of-plane motion (heave, pitch, roll) is ``[sim.truth.out_of_plane]``, parsed
by drivers.sim.bed_pose, which lists its keys.

``camera_truth(camera_cfg, sim)`` parses the hidden truths (for tests that assert against them).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import cv2
import numpy as np

from drivers.rigconfig import CameraConfig
from drivers.validate import ConfigError, Section


@dataclass(frozen=True)
class CameraTruth:
    """The simulated camera's hidden parameters (SI; angles in radians)."""

    K: np.ndarray = field(repr=False)
    dist: np.ndarray = field(repr=False)
    width: int
    height: int
    height_m: float
    tilt_x: float
    tilt_y: float
    axis_angle: float
    offset_x_m: float
    offset_y_m: float
    centre_position_m: float
    tag_size_m: float
    tag_pitch_x_m: float
    tag_pitch_y_m: float
    latency_s: float

    @property
    def R(self) -> np.ndarray:
        """Bed plane -> camera rotation (columns: bed axis, across axis, plane normal)."""
        return rot_z(self.axis_angle) @ rot_x(self.tilt_x) @ rot_y(self.tilt_y)

    @property
    def t(self) -> np.ndarray:
        return np.array([self.offset_x_m, self.offset_y_m, self.height_m])


@dataclass(frozen=True)
class CameraRender:
    noise_std: float = 2.0
    blur_px: float = 0.7
    cell_px: int = 24
    bed_level: int = 185
    background_level: int = 55
    max_queue: int = 32
    phase_s: float = 0.0
    exposure_s: float = 0.0
    exposure_slices: int = 1
    rolling_shutter_s: float = 0.0
    timestamp_jitter_s: float = 0.0
    usb_burst_frames: int = 1
    jpeg_quality: int = 0
    gain_drift: float = 0.0
    gain_period_s: float = 2.0
    light_gradient: float = 0.0


def rot_x(a: float) -> np.ndarray:
    """Rotation matrix about the x axis by a radians."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(a: float) -> np.ndarray:
    """Rotation matrix about the y axis by a radians."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rot_z(a: float) -> np.ndarray:
    """Rotation matrix about the z axis by a radians."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _sub(parent: Mapping[str, Any] | None, name: str) -> Mapping[str, Any]:
    if not parent:
        return {}
    v = parent.get(name, {})
    return v if v is not None else {}


def camera_truth(camera_cfg: CameraConfig, sim: Mapping[str, Any] | None, source: str = "<rig>") -> CameraTruth:
    """Parse and validate ``[sim.truth.camera]`` (defaults scale with the image size)."""
    w, h = camera_cfg.width, camera_cfg.height
    s = Section(source, _sub(_sub(sim, "truth"), "camera"), "sim.truth.camera")
    f0 = 1050.0 * w / 1280.0
    fx = s.number("fx", 1.0, 1e6, f0, lo_open=True, unit="px")
    fy = s.number("fy", 1.0, 1e6, f0 * 1.0008, lo_open=True, unit="px")
    cx = s.number("cx", 0.0, float(w), w / 2.0 + 5.3 * w / 1280.0, unit="px")
    cy = s.number("cy", 0.0, float(h), h / 2.0 - 3.7 * h / 1024.0, unit="px")
    dist = [s.number(k, -2.0, 2.0, d) for k, d in
            (("k1", -0.11), ("k2", 0.06), ("p1", 0.0004), ("p2", -0.0003), ("k3", 0.0))]
    t = CameraTruth(
        K=np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]]),
        dist=np.array(dist),
        width=w, height=h,
        height_m=s.number("height_m", 0.05, 10.0, 0.62, unit="m"),
        tilt_x=math.radians(s.number("tilt_x_deg", -20.0, 20.0, 0.6, unit="deg")),
        tilt_y=math.radians(s.number("tilt_y_deg", -20.0, 20.0, -0.4, unit="deg")),
        axis_angle=math.radians(s.number("axis_angle_deg", -45.0, 45.0, 1.2, unit="deg")),
        offset_x_m=s.number("offset_x_m", -1.0, 1.0, 0.004, unit="m"),
        offset_y_m=s.number("offset_y_m", -1.0, 1.0, -0.003, unit="m"),
        centre_position_m=s.number("centre_position_m", -10.0, 10.0, 0.1925, unit="m"),
        tag_size_m=s.number("tag_size_m", 0.001, 1.0, camera_cfg.tag_size_m * 1.006, unit="m"),
        tag_pitch_x_m=s.number("tag_pitch_x_m", 0.0, 5.0, 0.26, unit="m"),
        tag_pitch_y_m=s.number("tag_pitch_y_m", 0.0, 5.0, 0.20, unit="m"),
        latency_s=s.number("latency_s", 0.0, 1.0, 0.006, unit="s"),
    )
    s.finish()
    if t.tag_pitch_x_m < 1.5 * t.tag_size_m and len(camera_cfg.tag_ids) > 1:
        raise ValueError(f"{source}: sim.truth.camera.tag_pitch_x_m = {t.tag_pitch_x_m}: must be at least "
                         f"1.5 x tag_size_m ({1.5 * t.tag_size_m:.4f} m) so the tags do not overlap")
    return t


def camera_render(sim: Mapping[str, Any] | None, source: str = "<rig>") -> CameraRender:
    """Parse and validate ``[sim.camera]``."""
    d = CameraRender()
    s = Section(source, _sub(sim, "camera"), "sim.camera")
    r = CameraRender(
        noise_std=s.number("noise_std", 0.0, 50.0, d.noise_std, unit="grey levels"),
        blur_px=s.number("blur_px", 0.0, 10.0, d.blur_px, unit="px"),
        cell_px=s.integer("cell_px", 4, 64, d.cell_px),
        bed_level=s.integer("bed_level", 0, 255, d.bed_level),
        background_level=s.integer("background_level", 0, 255, d.background_level),
        max_queue=s.integer("max_queue", 1, 10_000, d.max_queue),
        phase_s=s.number("phase_s", 0.0, 10.0, d.phase_s, unit="s"),
        exposure_s=s.number("exposure_s", 0.0, 0.1, d.exposure_s, unit="s"),
        exposure_slices=s.integer("exposure_slices", 1, 3, d.exposure_slices),
        rolling_shutter_s=s.number("rolling_shutter_s", 0.0, 0.1, d.rolling_shutter_s, unit="s"),
        timestamp_jitter_s=s.number("timestamp_jitter_s", 0.0, 0.01, d.timestamp_jitter_s, unit="s"),
        usb_burst_frames=s.integer("usb_burst_frames", 1, 16, d.usb_burst_frames),
        jpeg_quality=s.integer("jpeg_quality", 0, 100, d.jpeg_quality),
        gain_drift=s.number("gain_drift", 0.0, 0.9, d.gain_drift),
        gain_period_s=s.number("gain_period_s", 0.01, 1000.0, d.gain_period_s, unit="s"),
        light_gradient=s.number("light_gradient", 0.0, 1.5, d.light_gradient),
    )
    s.finish()
    if r.exposure_slices == 2:
        raise ConfigError(source, "sim.camera.exposure_slices", 2, "must be 1 (one smeared render) or 3 (three renders)")
    return r


def sim_seed(sim: Mapping[str, Any] | None) -> int:
    """The `[sim] seed` (0 when absent or not an integer)."""
    v = sim.get("seed", 0) if sim else 0
    return int(v) if isinstance(v, int) and not isinstance(v, bool) else 0


_RAY_CACHE: dict[tuple, np.ndarray] = {}


def pixel_rays(K: np.ndarray, dist: np.ndarray, width: int, height: int) -> np.ndarray:
    """Undistorted normalised coordinates (h, w, 2) of every pixel centre of the distorted image."""
    key = (K.tobytes(), np.asarray(dist, float).tobytes(), width, height)
    rays = _RAY_CACHE.get(key)
    if rays is None:
        xs, ys = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
        pts = np.stack([xs.ravel(), ys.ravel()], 1).reshape(-1, 1, 2)
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40, 1e-12)
        # cv2's stubs omit None for R and P, which OpenCV takes as "no rectification, normalised"
        n = cv2.undistortPointsIter(pts, K, np.asarray(dist, float), None, None, crit)  # type: ignore[call-overload]
        rays = n.reshape(height, width, 2)
        if len(_RAY_CACHE) > 4:
            _RAY_CACHE.clear()
        _RAY_CACHE[key] = rays
    return rays


def plane_coords(rays: np.ndarray, R: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Plane coordinates (u, v) in metres seen by every pixel, for a plane X = R [u v 0] + t.

    Pixels whose ray misses the plane (behind the camera) get NaN.
    """
    Hinv = np.linalg.inv(np.column_stack([R[:, 0], R[:, 1], t]))
    x, y = rays[..., 0], rays[..., 1]
    p0 = Hinv[0, 0] * x + Hinv[0, 1] * y + Hinv[0, 2]
    p1 = Hinv[1, 0] * x + Hinv[1, 1] * y + Hinv[1, 2]
    p2 = Hinv[2, 0] * x + Hinv[2, 1] * y + Hinv[2, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u, v = p0 / p2, p1 / p2
    bad = p2 <= 0
    u[bad] = np.nan
    v[bad] = np.nan
    return u, v
