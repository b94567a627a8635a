"""Simulated top-down camera: renders the bed with its tag36h11 markers through a true pinhole model
with lens distortion, blur, noise, frame rate and latency (the hidden truths live in the rig TOML).

Rendering is a single ``cv2.remap`` per frame.  The bed plane is fixed relative to the camera and
the bed only translates along its axis, so the map from every (distorted) image pixel to the bed
plane is computed once (exact inverse distortion with ``cv2.undistortPointsIter``, then the
plane's homography); per frame only the texture column shifts by the bed position.  This is the
warp-a-texture approach (``warpPerspective`` + a distortion remap) fused into one exact pass.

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
    bed_level, background_level, max_queue (frames kept between reads), phase_s (first frame time),
    exposure_s (motion blur: the frame averages 3 renders across the exposure centred on the seen
    instant; 0 = none, the default, which keeps rendering at one remap per frame).

``render_board_views(n, seed=0, *, camera_cfg=None, sim=None, kind="chessboard",
pattern_size=(9, 6), square_m=0.03, marker_ratio=0.7, noise_std=None, distance_m=(0.35, 0.7),
max_tilt_deg=35.0) -> BoardViews`` renders n views of a calibration board from random poses through
the TRUE intrinsics (for intrinsic calibration):
    * kind="chessboard": pattern_size = inner corners (cols, rows) as cv2.findChessboardCorners
      wants; corner (i, j) is at (i*square_m, j*square_m, 0) (``BoardViews.object_points()``).
    * kind="charuco": a cv2.aruco.CharucoBoard of (cols+1, rows+1) squares, DICT_4X4_50 markers of
      side marker_ratio*square_m; ``BoardViews.board()`` rebuilds the board object.
``camera_truth(camera_cfg, sim)`` parses the hidden truths (for tests that assert against them).
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

import cv2
import numpy as np

from drivers.base import Camera, Clock, Frame, SensorHealth
from drivers.rigconfig import CameraConfig
from drivers.validate import Section

TAG_DICT = cv2.aruco.DICT_APRILTAG_36h11
TAG_CELLS = 8  # tag36h11: 6x6 data cells + the black border ring; the tag side is the black square


@dataclass
class CameraFaults:
    """Injected camera faults (mutable: the sim world flips them while a trial runs)."""

    lost: bool = False
    drop_rate: float = 0.0
    occluded: set[int] = field(default_factory=set)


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
        return _rot_z(self.axis_angle) @ _rot_x(self.tilt_x) @ _rot_y(self.tilt_y)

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


def _rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rot_z(a: float) -> np.ndarray:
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
    )
    s.finish()
    return r


def _seed(sim: Mapping[str, Any] | None) -> int:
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


def _tag_centres(n: int, pitch_x: float, pitch_y: float) -> list[tuple[float, float]]:
    """Bed-fixed tag centres (a along the axis, b across): the corners of the pitch rectangle for 4
    tags (order: top-left, top-right, bottom-right, bottom-left as seen by the camera)."""
    if n == 1:
        return [(0.0, 0.0)]
    if n == 4:
        hx, hy = pitch_x / 2, pitch_y / 2
        return [(-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy)]
    rows = 1 if n <= 2 else 2
    cols = math.ceil(n / rows)
    out = []
    for k in range(n):
        r, c = divmod(k, cols)
        a = -pitch_x / 2 + (pitch_x * c / (cols - 1) if cols > 1 else pitch_x / 2)
        b = 0.0 if rows == 1 else (-pitch_y / 2 if r == 0 else pitch_y / 2)
        out.append((a, b))
    return out


@dataclass(frozen=True)
class _Texture:
    image: np.ndarray          # uint8, blurred
    px_per_m: float
    a0: float                  # bed-fixed coordinate of texture column 0 / row 0 (pixel centre), m
    b0: float


class BedScene:
    """The bed texture and the fixed pixel -> bed-plane map of one simulated camera."""

    def __init__(self, truth: CameraTruth, render: CameraRender, tag_ids: tuple[int, ...]) -> None:
        self.truth = truth
        self.rcfg = render
        self.tag_ids = tuple(tag_ids)
        self.px_per_m = TAG_CELLS * render.cell_px / truth.tag_size_m
        self._dict = cv2.aruco.getPredefinedDictionary(TAG_DICT)
        self._markers = {i: cv2.aruco.generateImageMarker(self._dict, i, TAG_CELLS * render.cell_px)
                         for i in self.tag_ids}
        centres = _tag_centres(len(self.tag_ids), truth.tag_pitch_x_m, truth.tag_pitch_y_m)
        margin = max(0.045, 0.9 * truth.tag_size_m)
        half_a = truth.tag_pitch_x_m / 2 + margin
        half_b = truth.tag_pitch_y_m / 2 + margin
        s = self.px_per_m
        self._cols = int(round(2 * half_a * s))
        self._rows = int(round(2 * half_b * s))
        self._a0, self._b0 = -half_a, -half_b
        # Snap each tag to whole texture pixels; the true layout is what is drawn.
        n_px = TAG_CELLS * render.cell_px
        self._placement: dict[int, tuple[int, int]] = {}
        self.tag_centres: dict[int, tuple[float, float]] = {}
        for tid, (a, b) in zip(self.tag_ids, centres):
            c0 = int(round((a - self._a0) * s - n_px / 2 + 0.5))
            r0 = int(round((b - self._b0) * s - n_px / 2 + 0.5))
            self._placement[tid] = (c0, r0)
            self.tag_centres[tid] = (self._a0 + (c0 - 0.5 + n_px / 2) / s, self._b0 + (r0 - 0.5 + n_px / 2) / s)
        self._textures: dict[frozenset, _Texture] = {}
        rays = pixel_rays(truth.K, truth.dist, truth.width, truth.height)
        u, v = plane_coords(rays, truth.R, truth.t)
        # Texture coordinates at bed offset 0 (bed at centre_position_m); NaN -> far outside.
        mx = (u - self._a0) * s
        my = (v - self._b0) * s
        mx[~np.isfinite(mx)] = -1e6
        my[~np.isfinite(my)] = -1e6
        self._map_x = mx.astype(np.float32)
        self._map_y = my.astype(np.float32)
        self._background = np.full((truth.height, truth.width), render.background_level, np.uint8)
        # Bed plate outline (bed-fixed, m) for the per-frame bounding box of the pixels to render.
        self._outline = np.array([[self._a0, self._b0], [-self._a0, self._b0], [-self._a0, -self._b0],
                                  [self._a0, -self._b0]])
        self._rvec = cv2.Rodrigues(truth.R)[0]

    def tag_corners_bed(self, tag_id: int) -> np.ndarray:
        """True corners (4, 2) of a tag's black square in bed-fixed coordinates (a, b), m, in the
        aruco order (top-left, top-right, bottom-right, bottom-left in the image)."""
        a, b = self.tag_centres[tag_id]
        h = self.truth.tag_size_m / 2
        return np.array([[a - h, b - h], [a + h, b - h], [a + h, b + h], [a - h, b + h]])

    def texture(self, occluded: frozenset) -> _Texture:
        tex = self._textures.get(occluded)
        if tex is None:
            r = self.rcfg
            img = np.full((self._rows, self._cols), r.bed_level, np.uint8)
            # A faint pattern on the plate so the bed is not a flat grey card.
            yy, xx = np.mgrid[0:self._rows, 0:self._cols]
            img = np.clip(img.astype(np.int16) + (6 * np.sin(xx / 37.0) * np.cos(yy / 53.0)).astype(np.int16),
                          0, 255).astype(np.uint8)
            n_px = TAG_CELLS * r.cell_px
            quiet = r.cell_px * 2
            for tid, (c0, r0) in self._placement.items():
                cv2.rectangle(img, (c0 - quiet, r0 - quiet), (c0 + n_px + quiet - 1, r0 + n_px + quiet - 1),
                              235, -1)
                if tid in occluded:
                    cv2.circle(img, (c0 + n_px // 2, r0 + n_px // 2), int(0.75 * n_px), 90, -1)
                    continue
                m = self._markers[tid]
                img[r0:r0 + n_px, c0:c0 + n_px] = np.where(m > 127, 235, 22).astype(np.uint8)
            ratio = self.px_per_m / (self.truth.K[0, 0] / self.truth.height_m)  # texture px per image px
            sigma = math.hypot(r.blur_px, 0.5) * ratio
            img = cv2.GaussianBlur(img, (0, 0), sigma)
            tex = _Texture(img, self.px_per_m, self._a0, self._b0)
            if len(self._textures) > 8:
                self._textures.clear()
            self._textures[occluded] = tex
        return tex

    def bed_box(self, offset_m: float, pad: int = 6) -> tuple[int, int, int, int] | None:
        """Image rows/cols (y0, y1, x0, x1) that can show the bed at this offset, or None."""
        # Sample the plate edges densely enough that distortion cannot bulge them outside the box.
        t = np.linspace(0.0, 1.0, 9)[:, None]
        o = self._outline + np.array([offset_m, 0.0])
        edges = np.concatenate([o[i] + t * (o[(i + 1) % 4] - o[i]) for i in range(4)])
        obj = np.column_stack([edges, np.zeros(len(edges))])
        p, _ = cv2.projectPoints(obj, self._rvec, self.truth.t, self.truth.K, self.truth.dist)
        p = p.reshape(-1, 2)
        w, h = self.truth.width, self.truth.height
        x0 = max(0, int(math.floor(p[:, 0].min())) - pad)
        x1 = min(w, int(math.ceil(p[:, 0].max())) + pad + 1)
        y0 = max(0, int(math.floor(p[:, 1].min())) - pad)
        y1 = min(h, int(math.ceil(p[:, 1].max())) + pad + 1)
        if x0 >= x1 or y0 >= y1:
            return None
        return y0, y1, x0, x1

    def render(self, offset_m: float, occluded: frozenset = frozenset()) -> np.ndarray:
        """Noise-free grey image with the bed displaced offset_m along its axis from the centre.

        Only the bed's bounding box is remapped; the rest is the static background.
        """
        tex = self.texture(occluded)
        out = self._background.copy()
        box = self.bed_box(offset_m)
        if box is None:
            return out
        y0, y1, x0, x1 = box
        mx = self._map_x[y0:y1, x0:x1] - np.float32(offset_m * self.px_per_m)
        out[y0:y1, x0:x1] = cv2.remap(tex.image, mx, self._map_y[y0:y1, x0:x1], cv2.INTER_LINEAR,
                                      borderMode=cv2.BORDER_CONSTANT, borderValue=self.rcfg.background_level)
        return out


class SimCamera(Camera):
    """drivers.base.Camera rendering the simulated bed.

    bed_position(t_array) -> bed x (m, bed coordinate) at the given clock times.  Frame k is stamped
    t_k = phase_s + k/fps (available once clock.now() >= t_k) and shows the bed at t_k - latency_s.
    """

    def __init__(self, clock: Clock, bed_position: Callable[[np.ndarray], np.ndarray],
                 camera_cfg: CameraConfig, sim: Mapping[str, Any] | None = None,
                 faults: CameraFaults | None = None, *, source: str = "<rig>") -> None:
        self.clock = clock
        self.bed_position = bed_position
        self.cfg = camera_cfg
        self.width, self.height, self.fps = camera_cfg.width, camera_cfg.height, float(camera_cfg.fps)
        self.faults = faults if faults is not None else CameraFaults()
        self.truth = camera_truth(camera_cfg, sim, source)
        self.render_cfg = camera_render(sim, source)
        self.scene = BedScene(self.truth, self.render_cfg, camera_cfg.tag_ids)
        self._rng = np.random.default_rng(_seed(sim) + 7919)
        self._lock = threading.Lock()
        self._next_k = max(0, math.ceil((clock.now() - self.render_cfg.phase_s) * self.fps - 1e-9))
        self._dropped = 0
        self._last_t: float | None = None
        self._closed = False
        self._noise: list[np.ndarray] = []
        if self.render_cfg.noise_std > 0:
            pad = 64
            for _ in range(2):
                z = self._rng.normal(0.0, self.render_cfg.noise_std, (self.height + pad, self.width + pad))
                self._noise.append(np.round(z).astype(np.int16))

    def _noise_pick(self) -> tuple[int, int, int] | None:
        """Which noise bank and offset the next frame gets (drawn under the lock: deterministic)."""
        if not self._noise:
            return None
        bank = int(self._rng.integers(len(self._noise)))
        dy, dx = (int(v) for v in self._rng.integers(0, 64, 2))
        return bank, dy, dx

    def _finish(self, img: np.ndarray, pick: tuple[int, int, int] | None) -> np.ndarray:
        if pick is None:
            return img
        bank, dy, dx = pick
        return cv2.add(img, self._noise[bank][dy:dy + self.height, dx:dx + self.width], dtype=cv2.CV_8U)

    def read(self) -> list[Frame]:
        """Frames due since the last call. Which frames (and their noise) is decided under the lock;
        the rendering happens outside it, so health() never waits for a batch being rendered."""
        with self._lock:
            if self._closed:
                return []
            now = self.clock.now()
            k_last = math.floor((now - self.render_cfg.phase_s) * self.fps + 1e-9)
            if k_last < self._next_k:
                return []
            ks = np.arange(self._next_k, k_last + 1)
            self._next_k = k_last + 1
            if self.faults.lost:
                return []
            if self.faults.drop_rate > 0:
                keep = self._rng.random(ks.size) >= self.faults.drop_rate
                self._dropped += int(ks.size - keep.sum())
                ks = ks[keep]
            if ks.size > self.render_cfg.max_queue:
                self._dropped += int(ks.size - self.render_cfg.max_queue)
                ks = ks[-self.render_cfg.max_queue:]
            if ks.size == 0:
                return []
            ts = self.render_cfg.phase_s + ks / self.fps
            picks = [self._noise_pick() for _ in ks]
            occl = frozenset(self.faults.occluded)
            self._last_t = float(ts[-1])
        seen = ts - self.truth.latency_s
        exp = self.render_cfg.exposure_s
        c = self.truth.centre_position_m
        frames = []
        if exp > 0:
            sub = np.array([-exp / 3, 0.0, exp / 3])  # mid-points of three equal slices
            xs = np.asarray(self.bed_position((seen[:, None] + sub).ravel()), dtype=float).reshape(-1, 3)
            for k, t, xr, pick in zip(ks, ts, xs, picks):
                acc = np.sum([self.scene.render(xi - c, occl).astype(np.uint16) for xi in xr], axis=0)
                img = ((acc + 1) // 3).astype(np.uint8)
                frames.append(Frame(t=float(t), index=int(k), image=self._finish(img, pick)))
        else:
            x = np.asarray(self.bed_position(seen), dtype=float).reshape(-1)
            for k, t, xi, pick in zip(ks, ts, x, picks):
                img = self._finish(self.scene.render(xi - c, occl), pick)
                frames.append(Frame(t=float(t), index=int(k), image=img))
        return frames

    def health(self) -> SensorHealth:
        with self._lock:
            if self.faults.lost or self._closed:
                return SensorHealth(ok=False, rate_hz=0.0, last_t=self._last_t, dropped=self._dropped,
                                    message="camera lost: no frames arriving (check the cable / device)")
            rate = self.fps * (1.0 - self.faults.drop_rate)
            msg = f"dropping {self.faults.drop_rate:.0%} of frames" if self.faults.drop_rate > 0 else ""
            if self.faults.occluded:
                msg = (msg + "; " if msg else "") + f"tags occluded: {sorted(self.faults.occluded)}"
            return SensorHealth(ok=True, rate_hz=rate, last_t=self._last_t, dropped=self._dropped, message=msg)

    def close(self) -> None:
        with self._lock:
            self._closed = True


# --------------------------------------------------------------------------- calibration boards


@dataclass(frozen=True)
class BoardViews:
    """Rendered calibration-board views (grey uint8 images) and the board they show."""

    images: list[np.ndarray] = field(repr=False)
    kind: str
    pattern_size: tuple[int, int]   # chessboard inner corners (cols, rows)
    square_m: float
    marker_m: float
    width: int
    height: int

    def object_points(self) -> np.ndarray:
        """Chessboard inner-corner coordinates (cols*rows, 3), m, in findChessboardCorners order."""
        c, r = self.pattern_size
        g = np.zeros((r * c, 3), np.float32)
        g[:, :2] = np.mgrid[0:c, 0:r].T.reshape(-1, 2) * self.square_m
        return g

    def board(self):
        """The cv2.aruco.CharucoBoard (kind == 'charuco')."""
        c, r = self.pattern_size
        return cv2.aruco.CharucoBoard((c + 1, r + 1), self.square_m, self.marker_m,
                                      cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50))


def _board_texture(kind: str, pattern_size: tuple[int, int], square_px: int, marker_ratio: float):
    c, r = pattern_size
    nx, ny = c + 1, r + 1
    margin = square_px
    if kind == "chessboard":
        img: np.ndarray = np.full((ny * square_px + 2 * margin, nx * square_px + 2 * margin), 235, np.uint8)
        for j in range(ny):
            for i in range(nx):
                if (i + j) % 2 == 0:
                    y0, x0 = margin + j * square_px, margin + i * square_px
                    img[y0:y0 + square_px, x0:x0 + square_px] = 20
        # texture px of the first inner corner (board origin) = margin + square_px - 0.5
        origin = margin + square_px - 0.5
    elif kind == "charuco":
        board = cv2.aruco.CharucoBoard((nx, ny), 1.0, marker_ratio,
                                       cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50))
        size = (nx * square_px + 2 * margin, ny * square_px + 2 * margin)
        img = board.generateImage(size, marginSize=margin, borderBits=1)
        img = np.where(img > 127, 235, 20).astype(np.uint8)
        origin = margin - 0.5  # charuco object points start at the board's outer corner
    else:
        raise ValueError(f"kind = {kind!r}: must be 'chessboard' or 'charuco'")
    return img, origin


def render_board_views(n: int, seed: int = 0, *, camera_cfg: CameraConfig | None = None,
                       sim: Mapping[str, Any] | None = None, kind: str = "chessboard",
                       pattern_size: tuple[int, int] = (9, 6), square_m: float = 0.03,
                       marker_ratio: float = 0.7, noise_std: float | None = None,
                       distance_m: tuple[float, float] = (0.35, 0.7), max_tilt_deg: float = 35.0,
                       source: str = "<rig>") -> BoardViews:
    """Render n views of a calibration board from random poses through the TRUE intrinsics.

    Every view keeps the whole board inside the image (poses are resampled until it is).
    """
    if n < 1:
        raise ValueError(f"n = {n}: must be at least 1 view")
    cfg = camera_cfg or CameraConfig()
    truth = camera_truth(cfg, sim, source)
    rend = camera_render(sim, source)
    sigma_n = rend.noise_std if noise_std is None else noise_std
    square_px = 48
    tex, origin = _board_texture(kind, pattern_size, square_px, marker_ratio)
    px_per_m = square_px / square_m
    c, r = pattern_size
    if kind == "chessboard":
        outline = np.array([[-1, -1], [c, -1], [c, r], [-1, r]], float) * square_m
    else:
        outline = np.array([[0, 0], [c + 1, 0], [c + 1, r + 1], [0, r + 1]], float) * square_m
    centre = outline.mean(0)
    rays = pixel_rays(truth.K, truth.dist, truth.width, truth.height)
    rng = np.random.default_rng(seed)
    images: list[np.ndarray] = []
    tilt = math.radians(max_tilt_deg)
    while len(images) < n:
        for _ in range(200):
            R = _rot_z(rng.uniform(-math.pi, math.pi) * 0.25) @ _rot_x(rng.uniform(-tilt, tilt)) \
                @ _rot_y(rng.uniform(-tilt, tilt))
            z = rng.uniform(*distance_m)
            ray = np.array([rng.uniform(-0.35, 0.35), rng.uniform(-0.3, 0.3), 1.0])
            t = ray * z - R @ np.array([centre[0], centre[1], 0.0])
            obj = np.column_stack([outline, np.zeros(4)])
            p, _ = cv2.projectPoints(obj, cv2.Rodrigues(R)[0], t, truth.K, truth.dist)
            p = p.reshape(-1, 2)
            cam_z = (R @ obj.T).T[:, 2] + t[2]
            if (cam_z > 0.05).all() and (p[:, 0] > 10).all() and (p[:, 0] < truth.width - 10).all() \
                    and (p[:, 1] > 10).all() and (p[:, 1] < truth.height - 10).all():
                break
        else:
            raise ValueError("could not place the board inside the image; use a smaller square_m or larger distance_m")
        u, v = plane_coords(rays, R, t)
        mx = (u * px_per_m + origin).astype(np.float32)
        my = (v * px_per_m + origin).astype(np.float32)
        mx[~np.isfinite(mx)] = -1e6
        my[~np.isfinite(my)] = -1e6
        # blur ~ 0.7 image px: texture px per image px ~ px_per_m * z / f
        ratio = px_per_m * z / truth.K[0, 0]
        src = cv2.GaussianBlur(tex, (0, 0), max(0.5, math.hypot(rend.blur_px, 0.5) * ratio))
        img = cv2.remap(src, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                        borderValue=rend.background_level)
        if sigma_n > 0:
            noise = np.round(rng.normal(0, sigma_n, img.shape)).astype(np.int16)
            img = cv2.add(img, noise, dtype=cv2.CV_8U)
        images.append(img)
    return BoardViews(images=images, kind=kind, pattern_size=(c, r), square_m=square_m,
                      marker_m=marker_ratio * square_m, width=truth.width, height=truth.height)
