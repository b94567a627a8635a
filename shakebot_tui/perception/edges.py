"""Edge-based corner refinement of a tag's black square: four straight edges fitted to sub-pixel
edge points, their intersections the corners.

Why: cornerSubPix pulls each corner 0.2-0.4 px inside the true square, by an amount that moves
with the blur (``shakebot bench --only corners``), and motion blur smears the corners it looks at.
A straight edge blurred by any symmetric point-spread function, or smeared across the exposure at
a steady speed, still crosses the mid grey level (white + black) / 2 exactly where the edge was
at mid-exposure; so points found on that level along the middle of each edge, fitted with a line,
put the corner where the square's edges meet, without that bias and under motion blur.

Per edge, profiles across it are sampled (bilinear, ``cv2.remap``) within BAND_CELLS of the
predicted edge, plus a few samples inside on the black border ring (BLACK_CELLS) and outside on the
white bed (WHITE_CELLS); a cell = side / 8 for tag36h11. The white level is each edge's
far-outside mean; the black level the tag's darkest edge-inside mean (an edge smeared across its
normal mixes white into its inner samples, the least-smeared edge does not). A level error shifts
opposite edges in opposite directions, so it scales the square but does not move it. Points are undistorted before the
lines are fitted when intrinsics are given (an image edge is curved by the lens), and the
corners are distorted back to pixels.

Everything here is a pure function of the image and a predicted quad.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from shakebot_tui.perception.intrinsics import CameraIntrinsics

CELLS = 8                 # tag36h11: the black square is 8 cells (6 data + the border ring)
ALONG = (0.2, 0.8)        # the part of each edge sampled (fractions of its length): corners excluded
N_ALONG = 12              # profiles per edge
STEP_CELLS = 1.0 / 20     # sample spacing along a profile, cells (0.53 px for an 85 px tag)
OUTSIDE_CELLS = 1.6       # profile reach out onto the bed
WHITE_CELLS = (1.2, 1.6)  # where the white level is read (outside)
BLACK_CELLS = (0.3, 0.6)  # where the black level is read (inside, on the border ring)
BAND_CELLS = 0.6          # the crossing is searched within this of the predicted edge
OUTLIER_FREE_PX = 0.3     # no edge point this far off its line: no refit without outliers
MIN_CONTRAST = 25.0       # grey levels between white and black below which nothing is measured


@dataclass(frozen=True)
class EdgeFit:
    """One refined quad: corners (4, 2) px in the input order, the contrast (grey levels), the RMS
    distance of the edge points from their lines (px) and how many points were used."""

    corners: np.ndarray
    contrast: float
    rms_px: float
    points: int


def _crossings(prof: np.ndarray, mid: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Sub-sample offset (in the offsets' unit) where each profile (rows) crosses its mid level
    (dark inside to white outside) nearest to offset 0; NaN when none. A line through the four samples around the
    crossing, solved for the level."""
    s = prof - mid[:, None]
    cross = (s[:, :-1] <= 0) & (s[:, 1:] > 0)
    dist = np.where(cross, np.abs(offsets[:-1] + 0.5 * STEP_CELLS), np.inf)
    j = np.argmin(dist, axis=1)
    ok = np.isfinite(dist[np.arange(prof.shape[0]), j])
    idx = np.clip(j[:, None] + np.arange(-1, 3)[None, :], 0, offsets.size - 1)
    o = offsets[idx]
    y = np.take_along_axis(s, idx, axis=1)
    om, ym = o.mean(1), y.mean(1)
    slope = ((o - om[:, None]) * (y - ym[:, None])).sum(1) / ((o - om[:, None]) ** 2).sum(1)
    with np.errstate(divide="ignore", invalid="ignore"):
        at = om - ym / slope
        good = ok & (slope > 0) & (np.abs(at - o[:, 1]) <= 2 * STEP_CELLS)
    return np.where(good, at, np.nan)


def _lines(p: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Weighted total-least-squares lines through points p (L, N, 2) with weights w (L, N):
    (unit normals (L, 2), offsets d with n . x = d (L,), residuals (L, N))."""
    sw = np.maximum(w.sum(1), 1e-12)
    c = (p * w[..., None]).sum(1) / sw[:, None]
    q = p - c[:, None, :]
    sxx = (w * q[..., 0] ** 2).sum(1)
    syy = (w * q[..., 1] ** 2).sum(1)
    sxy = (w * q[..., 0] * q[..., 1]).sum(1)
    th = 0.5 * np.arctan2(2.0 * sxy, sxx - syy)          # the direction of the line
    n = np.column_stack([-np.sin(th), np.cos(th)])
    d = (n * c).sum(1)
    return n, d, (p * n[:, None, :]).sum(2) - d[:, None]


def _robust_lines(p: np.ndarray, ok: np.ndarray, free: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """_lines over the valid points, refitted once without those beyond 3 x the median absolute
    residual (unless none is beyond `free`, in p's unit): (normals, offsets, residuals, the points kept)."""
    w = ok.astype(np.float64)
    n, d, r = _lines(p, w)
    if float(np.abs(np.where(ok, r, 0.0)).max()) <= free:
        return n, d, r, ok
    a = np.sort(np.where(ok, np.abs(r), np.inf), axis=1)
    mid = np.maximum(ok.sum(1) - 1, 0) // 2
    mad = a[np.arange(len(a)), mid]
    keep = ok & (np.abs(r) <= np.maximum(3.0 * mad, 1e-12)[:, None])
    keep = np.where((keep.sum(1) >= 3)[:, None], keep, ok)
    n, d, r = _lines(p, keep.astype(np.float64))
    return n, d, r, keep


def _to_plane(pts: np.ndarray, intr: CameraIntrinsics | None) -> np.ndarray:
    if intr is None:
        return pts
    return intr.undistort_points(pts.reshape(-1, 2)).reshape(pts.shape)


def _to_pixels(pts: np.ndarray, intr: CameraIntrinsics | None) -> np.ndarray:
    if intr is None:
        return pts
    flat = pts.reshape(-1, 2)
    obj = np.column_stack([flat, np.ones(len(flat))])
    px, _ = cv2.projectPoints(obj, np.zeros(3), np.zeros(3), intr.K, intr.dist)
    return px.reshape(pts.shape)


_NEXT = np.array([1, 2, 3, 0])
_PREV = np.array([3, 0, 1, 2])
_ALONG_S = np.linspace(ALONG[0], ALONG[1], N_ALONG)
_BAND = np.arange(round(-BAND_CELLS / STEP_CELLS), round(BAND_CELLS / STEP_CELLS) + 1) * STEP_CELLS
_WHITE = np.linspace(WHITE_CELLS[0], WHITE_CELLS[1], 3)
_BLACK = np.linspace(-BLACK_CELLS[1], -BLACK_CELLS[0], 3)
_OFFSETS = np.concatenate([_BAND, _WHITE, _BLACK])   # cells: the crossing band, then the level samples
_NB, _NW = _BAND.size, _WHITE.size


def refine_quads(image: np.ndarray, quads: np.ndarray, intr: CameraIntrinsics | None = None
                 ) -> list[EdgeFit | None]:
    """refine_quad for several predicted quads (T, 4, 2) px at once (one remap, one undistortion)."""
    c = np.asarray(quads, dtype=np.float64).reshape(-1, 4, 2)
    T = c.shape[0]
    if T == 0:
        return []
    edge = c[:, _NEXT] - c
    length = np.sqrt((edge ** 2).sum(2))                                          # T,4
    cell = length.mean(1) / CELLS
    valid = np.isfinite(cell) & (cell >= 2.0)
    if not valid.all():
        out: list[EdgeFit | None] = [None] * T
        if valid.any():
            for k, fit in zip(np.flatnonzero(valid), refine_quads(image, c[valid], intr)):
                out[int(k)] = fit
        return out
    u = edge / length[..., None]
    normal = np.stack([u[..., 1], -u[..., 0]], axis=2)                            # T,4,2
    flip = (((c + 0.5 * edge) - c.mean(1, keepdims=True)) * normal).sum(2) < 0
    normal[flip] *= -1.0
    base = c[:, :, None, :] + _ALONG_S[None, None, :, None] * edge[:, :, None, :]  # T,4,M,2
    off = _OFFSETS[None, :] * cell[:, None]                                       # T,K px
    h, w = image.shape[:2]
    reach = (OUTSIDE_CELLS * cell + 1.0)[:, None]
    inside = ((c.min(1) >= reach) & (c.max(1) <= np.array([w - 1, h - 1]) - reach)).all(1)
    mx = (base[:, :, :, None, 0] + off[:, None, None, :] * normal[:, :, None, None, 0]).astype(np.float32)
    my = (base[:, :, :, None, 1] + off[:, None, None, :] * normal[:, :, None, None, 1]).astype(np.float32)
    K = _OFFSETS.size
    prof = cv2.remap(image, mx.reshape(-1, K), my.reshape(-1, K), cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_REPLICATE).astype(np.float64).reshape(T, 4, N_ALONG, K)
    white = prof[..., _NB:_NB + _NW].mean(axis=(2, 3))                            # T,4
    black = prof[..., _NB + _NW:].mean(axis=(2, 3)).min(1)                        # T
    contrast = white.min(1) - black
    mid = np.repeat(((white + black[:, None]) / 2.0).reshape(-1), N_ALONG)
    at = _crossings(prof[..., :_NB].reshape(T * 4 * N_ALONG, _NB), mid, _BAND).reshape(T, 4, N_ALONG)
    ok = np.isfinite(at)
    edge_pts = base + (np.nan_to_num(at) * cell[:, None, None])[..., None] * normal[:, :, None, :]
    plane = _to_plane(edge_pts, intr).reshape(T * 4, N_ALONG, 2)
    scale = intr.fx if intr is not None else 1.0
    n, d, r, keep = _robust_lines(plane, ok.reshape(T * 4, N_ALONG), OUTLIER_FREE_PX / scale)
    n, d = n.reshape(T, 4, 2), d.reshape(T, 4)
    n0, d0 = n[:, _PREV], d[:, _PREV]                                             # edge k-1 meets edge k
    det = n0[..., 0] * n[..., 1] - n0[..., 1] * n[..., 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        xy = np.stack([(d0 * n[..., 1] - n0[..., 1] * d) / det, (n0[..., 0] * d - d0 * n[..., 0]) / det], axis=2)
    corners = _to_pixels(xy, intr)
    kept = keep.reshape(T, 4, N_ALONG)
    sq = np.where(kept, (r.reshape(T, 4, N_ALONG) * scale) ** 2, 0.0).sum((1, 2))
    npts = kept.sum((1, 2))
    good = (inside & (contrast >= MIN_CONTRAST) & (ok.sum(2) >= 4).all(1) & (np.abs(det) > 1e-9).all(1)
            & np.isfinite(corners).all((1, 2)))
    return [EdgeFit(corners=corners[k], contrast=float(contrast[k]), rms_px=float(np.sqrt(sq[k] / npts[k])),
                    points=int(npts[k])) if good[k] else None for k in range(T)]


def refine_quad(image: np.ndarray, corners: np.ndarray, intr: CameraIntrinsics | None = None) -> EdgeFit | None:
    """Corners (4, 2) px of the tag's black square refined from the predicted `corners` (within
    about a third of a cell), or None when its edges are not found (too little contrast, an edge
    near the image border or fewer than 4 points on one)."""
    c = np.asarray(corners, dtype=np.float64).reshape(1, 4, 2)
    return refine_quads(image, c, intr)[0]
