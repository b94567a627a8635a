"""The simulated camera's scene: the bed texture with its tag36h11 markers and the fixed map from
every image pixel to the bed plane.

Rendering is a single ``cv2.remap`` per frame.  The bed plane is fixed relative to the camera and
the bed only translates along its axis, so the map from every (distorted) image pixel to the bed
plane is computed once (exact inverse distortion with ``cv2.undistortPointsIter``, then the
plane's homography); per frame only the texture column shifts by the bed position.  This is the
warp-a-texture approach (``warpPerspective`` + a distortion remap) fused into one exact pass.
When the bed leaves its plane (``pose``: heave, pitch, roll; drivers.sim.bed_pose) the map of the
bed's bounding box is recomputed for that frame's plane instead (the cached rays, a new homography).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from drivers.sim.camera_model import CameraRender, CameraTruth, pixel_rays, plane_coords, rot_x, rot_y

TAG_DICT = cv2.aruco.DICT_APRILTAG_36h11
TAG_CELLS = 8  # tag36h11: 6x6 data cells + the black border ring; the tag side is the black square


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
        self._rays = rays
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

    def _tilted_map(self, box: tuple[int, int, int, int], offset_m: float,
                    pose: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray]:
        """Texture coordinates (map_x, map_y) over box for the bed at offset_m out of its plane by
        pose = (heave m along the plane normal, pitch rad about the across axis, roll rad about the
        bed axis), rotated about the bed centre."""
        y0, y1, x0, x1 = box
        heave, pitch, roll = pose
        R = self.truth.R
        Rb = R @ rot_x(roll) @ rot_y(pitch)
        tb = self.truth.t + R @ np.array([offset_m, 0.0, heave])
        u, v = plane_coords(self._rays[y0:y1, x0:x1], Rb, tb)
        mx, my = (u - self._a0) * self.px_per_m, (v - self._b0) * self.px_per_m
        mx[~np.isfinite(mx)] = -1e6
        my[~np.isfinite(my)] = -1e6
        return mx.astype(np.float32), my.astype(np.float32)

    def render(self, offset_m: float, occluded: frozenset = frozenset(),
               rows_m: np.ndarray | None = None, pose: tuple[float, float, float] | None = None) -> np.ndarray:
        """Noise-free grey image with the bed displaced offset_m along its axis from the centre
        (rows_m: per image row, the offset of that row instead - a rolling shutter's read-out;
        pose: the bed's (heave m, pitch rad, roll rad) out of its plane, None = in the plane).

        Only the bed's bounding box is remapped; the rest is the static background.
        """
        tex = self.texture(occluded)
        out = self._background.copy()
        if rows_m is None:
            box = self.bed_box(offset_m)
        else:
            lo, hi = self.bed_box(float(rows_m.min())), self.bed_box(float(rows_m.max()))
            box = lo if hi is None else hi if lo is None else (
                min(lo[0], hi[0]), max(lo[1], hi[1]), min(lo[2], hi[2]), max(lo[3], hi[3]))
        if box is None:
            return out
        y0, y1, x0, x1 = box
        if pose is not None:
            mx, my = self._tilted_map(box, offset_m, pose)
            if rows_m is not None:   # the read-out's in-plane shifts about the pose's offset
                mx -= ((rows_m[y0:y1] - offset_m) * self.px_per_m).astype(np.float32)[:, None]
        elif rows_m is None:
            mx, my = self._map_x[y0:y1, x0:x1] - np.float32(offset_m * self.px_per_m), self._map_y[y0:y1, x0:x1]
        else:
            shift = (rows_m[y0:y1] * self.px_per_m).astype(np.float32)[:, None]
            mx, my = self._map_x[y0:y1, x0:x1] - shift, self._map_y[y0:y1, x0:x1]
        out[y0:y1, x0:x1] = cv2.remap(tex.image, mx, my, cv2.INTER_LINEAR,
                                      borderMode=cv2.BORDER_CONSTANT, borderValue=self.rcfg.background_level)
        return out
