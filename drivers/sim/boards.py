"""Simulated calibration-board photos for the intrinsics calibration.

``render_board_views(n, seed=0, *, camera_cfg=None, sim=None, kind="chessboard",
pattern_size=(9, 6), square_m=0.03, marker_ratio=0.7, noise_std=None, distance_m=(0.35, 0.7),
max_tilt_deg=35.0) -> BoardViews`` renders n views of a calibration board from random poses through
the TRUE intrinsics (drivers.sim.camera_model):
    * kind="chessboard": pattern_size = inner corners (cols, rows) as cv2.findChessboardCorners
      wants; corner (i, j) is at (i*square_m, j*square_m, 0) (``BoardViews.object_points()``).
    * kind="charuco": a cv2.aruco.CharucoBoard of (cols+1, rows+1) squares, DICT_4X4_50 markers of
      side marker_ratio*square_m; ``BoardViews.board()`` rebuilds the board object.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import cv2
import numpy as np

from drivers.rigconfig import CameraConfig
from drivers.sim.camera_model import (CameraRender, CameraTruth, camera_render, camera_truth, pixel_rays,
                                      plane_coords, rot_x, rot_y, rot_z)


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


def _board_outline(kind: str, pattern_size: tuple[int, int], square_m: float) -> np.ndarray:
    """Board corners (4, 2), m, in board coordinates: the outer squares' corners of a chessboard
    (origin at its first inner corner) or the outer corners of a charuco board."""
    c, r = pattern_size
    if kind == "chessboard":
        return np.array([[-1, -1], [c, -1], [c, r], [-1, r]], float) * square_m
    return np.array([[0, 0], [c + 1, 0], [c + 1, r + 1], [0, r + 1]], float) * square_m


def _board_inside(truth: CameraTruth, outline: np.ndarray, R: np.ndarray, t: np.ndarray,
                  margin_px: float = 10.0) -> bool:
    """Whether the board outline in pose (R, t) lies in front of the camera and inside the image."""
    obj = np.column_stack([outline, np.zeros(4)])
    p, _ = cv2.projectPoints(obj, cv2.Rodrigues(R)[0], t, truth.K, truth.dist)
    p = p.reshape(-1, 2)
    cam_z = (R @ obj.T).T[:, 2] + t[2]
    return bool((cam_z > 0.05).all() and (p[:, 0] > margin_px).all()
                and (p[:, 0] < truth.width - margin_px).all() and (p[:, 1] > margin_px).all()
                and (p[:, 1] < truth.height - margin_px).all())


def _random_board_pose(rng: np.random.Generator, truth: CameraTruth, outline: np.ndarray,
                       distance_m: tuple[float, float], max_tilt: float,
                       tries: int = 200) -> tuple[np.ndarray, np.ndarray, float]:
    """A random board pose (R, t, distance z in m) that keeps the whole board inside the image;
    max_tilt in radians. ValueError when none of `tries` draws fits."""
    centre = outline.mean(0)
    for _ in range(tries):
        R = rot_z(rng.uniform(-math.pi, math.pi) * 0.25) @ rot_x(rng.uniform(-max_tilt, max_tilt)) \
            @ rot_y(rng.uniform(-max_tilt, max_tilt))
        z = rng.uniform(*distance_m)
        ray = np.array([rng.uniform(-0.35, 0.35), rng.uniform(-0.3, 0.3), 1.0])
        t = ray * z - R @ np.array([centre[0], centre[1], 0.0])
        if _board_inside(truth, outline, R, t):
            return R, t, z
    raise ValueError("could not place the board inside the image; use a smaller square_m or larger distance_m")


def _render_board(tex: np.ndarray, origin: float, px_per_m: float, rays: np.ndarray, R: np.ndarray,
                  t: np.ndarray, z: float, truth: CameraTruth, rend: CameraRender) -> np.ndarray:
    """Noise-free grey image of the board texture (px_per_m texture px per m, board origin at
    texture px `origin`) in pose (R, t) at distance z (m), blurred by rend.blur_px image px."""
    u, v = plane_coords(rays, R, t)
    mx = (u * px_per_m + origin).astype(np.float32)
    my = (v * px_per_m + origin).astype(np.float32)
    mx[~np.isfinite(mx)] = -1e6
    my[~np.isfinite(my)] = -1e6
    # blur ~ 0.7 image px: texture px per image px ~ px_per_m * z / f
    ratio = px_per_m * z / truth.K[0, 0]
    src = cv2.GaussianBlur(tex, (0, 0), max(0.5, math.hypot(rend.blur_px, 0.5) * ratio))
    return cv2.remap(src, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                     borderValue=rend.background_level)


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
    outline = _board_outline(kind, pattern_size, square_m)
    rays = pixel_rays(truth.K, truth.dist, truth.width, truth.height)
    rng = np.random.default_rng(seed)
    images: list[np.ndarray] = []
    while len(images) < n:
        R, t, z = _random_board_pose(rng, truth, outline, distance_m, math.radians(max_tilt_deg))
        img = _render_board(tex, origin, px_per_m, rays, R, t, z, truth, rend)
        if sigma_n > 0:
            noise = np.round(rng.normal(0, sigma_n, img.shape)).astype(np.int16)
            img = cv2.add(img, noise, dtype=cv2.CV_8U)
        images.append(img)
    return BoardViews(images=images, kind=kind, pattern_size=(pattern_size[0], pattern_size[1]), square_m=square_m,
                      marker_m=marker_ratio * square_m, width=truth.width, height=truth.height)
