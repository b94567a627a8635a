"""Bed displacement from tag corners (metres along the bed axis, relative to a reference pose).

Four estimators, all starting from the same reference (corners averaged over still frames):

* ``per_tag`` (the Shakebot paper): each tag's pose H_i^c by cv2.solvePnP(SOLVEPNP_IPPE_SQUARE)
  with the nominal tag size; the relative transform to the reference pose of the same tag,
  H_i^j = inv(H_j^c) H_i^c; its translation along the tag's x axis, averaged over visible tags.
* ``joint``: the tags are rigidly fixed to the bed, so one rigid bed pose is solved from all
  visible corners (cv2.solvePnP ITERATIVE from the previous pose) against the bed layout measured
  at the reference; the displacement is R_ref^T (t - t_ref) along the axis.
* ``plane`` (default): the bed only slides in its plane, so with the reference plane
  pose fixed the two in-plane translations are the only unknowns; they follow from all corners by
  linear least squares (two reweighted passes = minimum reprojection error), no iteration.
* ``plane_tilt``: the same solve with the bed's small out-of-plane motion as three more unknowns
  (heave along the plane normal, the two tilts about the in-plane axes, linearised: a point (a, b)
  of the plane moves by (tilt_x b - tilt_y a) along the normal), still linear least squares, for a
  rail that is not straight or a carriage that rocks on its bearings. With a single tag in view it
  falls back to the in-plane solve (one tag's corners separate tilt from translation poorly). Not
  the default: on a flat bed its freedom turns small intrinsics errors into a seeming heave, which
  scales long travels (the switch distance read 0.13 % long with it, within 0.1 % without).

The bed layout (tag positions on the plate, coplanar) is fitted once, jointly, from the averaged
reference corners (scipy least_squares over the plane pose and each tag's in-plane pose).
The perception scale sigma multiplies every output: x = sigma * d (calibrated: D = sigma d).

A rolling shutter (``rolling_shutter_s`` > 0, the plane methods, frame times given) reads row y
at tau = (y / (height - 1) - 0.5) * rolling_shutter_s after the frame's instant, so each corner
sits where the bed was at its own row's instant. The plane solve then places every corner at
d + v tau, with v the bed's velocity at the frame from a parabola through the previous
displacements and a first solve of this one: the displacement is the bed at the frame's mid-row
instant, whichever tags are visible.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import cv2
import numpy as np
from scipy.optimize import least_squares

from shakebot_tui.perception.intrinsics import CameraIntrinsics

METHODS = ("plane", "joint", "per_tag", "plane_tilt")
HISTORY_GAP_S = 0.05      # a previous displacement older than this says nothing of the velocity now
JUMP_M = 0.002            # a displacement this far from the history's extrapolation (plus what
JUMP_ACCEL = 30.0         # an acceleration of this many m/s^2 adds over the gap): a new start
MAX_SPEED = 2.0           # m/s (the belt-driven bed tops out near 1 m/s): a faster apparent bed is
                          # frames across a jump (or a frame torn by the read-out), not a velocity
_FLIP = np.diag([1.0, -1.0, -1.0])  # aruco tag frame (y up, z to camera) <-> plane frame (y down, z away)


def tag_object_points(size_m: float) -> np.ndarray:
    """Corners of one tag in its aruco/IPPE frame (4, 3), m: TL, TR, BR, BL, y up."""
    h = size_m / 2.0
    return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])


def _plane_corners(size_m: float, a: float, b: float, theta: float) -> np.ndarray:
    """Corners (4, 2) in plane coordinates (x along the first tag's x, y down) of a tag at (a, b)."""
    h = size_m / 2.0
    base = np.array([[-h, -h], [h, -h], [h, h], [-h, h]])
    c, s = math.cos(theta), math.sin(theta)
    return base @ np.array([[c, s], [-s, c]]) + np.array([a, b])


def pose_matrix(rvec: np.ndarray, tvec: np.ndarray) -> np.ndarray:
    H = np.eye(4)
    H[:3, :3] = cv2.Rodrigues(np.asarray(rvec, float).reshape(3))[0]
    H[:3, 3] = np.asarray(tvec, float).reshape(3)
    return H


def tag_pose(corners: np.ndarray, intr: CameraIntrinsics, size_m: float) -> np.ndarray:
    """H_i^c (4x4, tag -> camera) of one tag by IPPE_SQUARE."""
    ok, rvec, tvec = cv2.solvePnP(tag_object_points(size_m), np.asarray(corners, np.float64).reshape(4, 1, 2),
                                  intr.K, intr.dist, flags=cv2.SOLVEPNP_IPPE_SQUARE)
    if not ok:
        raise ValueError("solvePnP(IPPE_SQUARE) failed for a tag")
    return pose_matrix(rvec, tvec)


@dataclass(frozen=True)
class BedModel:
    """The bed at the reference: plane pose (plane -> camera) and each tag's corners on the plane."""

    R: np.ndarray = field(repr=False)                 # 3x3
    t: np.ndarray = field(repr=False)                 # (3,), m
    corners: dict[int, np.ndarray] = field(repr=False)  # id -> (4, 2) plane coordinates, m
    ref_pixels: dict[int, np.ndarray] = field(repr=False)  # id -> averaged reference corners, px
    rms_px: float = 0.0


def fit_bed_model(ref: dict[int, np.ndarray], intr: CameraIntrinsics, size_m: float) -> BedModel:
    """Fit the coplanar bed layout to averaged reference corners {id: (4, 2) px}."""
    ids = sorted(ref)
    if not ids:
        raise ValueError("reference: no tag was visible in the reference frames")
    H0 = tag_pose(ref[ids[0]], intr, size_m)
    R0 = H0[:3, :3] @ _FLIP
    t0 = H0[:3, 3]
    x0 = [*cv2.Rodrigues(R0)[0].ravel(), *t0]
    for i in ids[1:]:
        Hi = tag_pose(ref[i], intr, size_m)
        p = R0.T @ (Hi[:3, 3] - t0)
        Ri = R0.T @ Hi[:3, :3] @ _FLIP
        x0 += [p[0], p[1], math.atan2(Ri[1, 0], Ri[0, 0])]
    obs = np.concatenate([intr.undistort_points(ref[i]) for i in ids])  # normalised

    def layout(x):
        out = {ids[0]: _plane_corners(size_m, 0.0, 0.0, 0.0)}
        for k, i in enumerate(ids[1:]):
            a, b, th = x[6 + 3 * k: 9 + 3 * k]
            out[i] = _plane_corners(size_m, a, b, th)
        return out

    def resid(x):
        R = cv2.Rodrigues(np.asarray(x[:3]))[0]
        P = np.concatenate([layout(x)[i] for i in ids])
        X = P[:, :1] * R[:, 0] + P[:, 1:2] * R[:, 1] + np.asarray(x[3:6])
        return ((X[:, :2] / X[:, 2:3]) - obs).ravel() * intr.fx

    sol = least_squares(resid, np.asarray(x0, float), method="lm", xtol=1e-12, ftol=1e-12)
    R = cv2.Rodrigues(sol.x[:3])[0]
    rms = float(np.sqrt(np.mean(sol.fun ** 2)))
    return BedModel(R=R, t=sol.x[3:6].copy(), corners=layout(sol.x), ref_pixels={i: ref[i].copy() for i in ids},
                    rms_px=rms)


def average_corners(detections: list[dict[int, np.ndarray]]) -> dict[int, np.ndarray]:
    """Per-tag mean of corner detections over still frames (tags seen in at least half of them)."""
    acc: dict[int, list[np.ndarray]] = {}
    for d in detections:
        for i, c in d.items():
            acc.setdefault(i, []).append(np.asarray(c, float))
    need = max(1, len(detections) // 2)
    return {i: np.mean(v, 0) for i, v in acc.items() if len(v) >= need}


class DisplacementEstimator:
    """Displacement of the bed along its axis relative to the reference, m (sigma applied).

    tag_size_m is the NOMINAL tag size; sigma (from calibration) corrects the scale.  axis is the
    bed axis in plane coordinates (default: the first tag's x axis, i.e. printed square to the bed).
    """

    def __init__(self, intrinsics: CameraIntrinsics, tag_size_m: float, *, sigma: float = 1.0,
                 method: str = "plane", axis: tuple[float, float] = (1.0, 0.0),
                 rolling_shutter_s: float = 0.0) -> None:
        if method not in METHODS:
            raise ValueError(f"method = {method!r}: must be one of {', '.join(METHODS)}")
        if not (math.isfinite(sigma) and sigma != 0):
            raise ValueError(f"sigma = {sigma!r}: must be a finite non-zero scale")
        self.intr = intrinsics
        self.size = float(tag_size_m)
        self.sigma = float(sigma)
        self.method = method
        a = np.asarray(axis, float)
        self.axis = a / np.linalg.norm(a)
        if not (math.isfinite(rolling_shutter_s) and rolling_shutter_s >= 0):
            raise ValueError(f"rolling_shutter_s = {rolling_shutter_s!r}: must be a finite read-out time >= 0 s")
        self.rolling_shutter_s = float(rolling_shutter_s)
        self.model: BedModel | None = None
        self._history: deque[tuple[float, np.ndarray]] = deque(maxlen=3)   # (t, d) of the last frames
        self._ref_tag_H: dict[int, np.ndarray] = {}
        self._rt: tuple[np.ndarray, np.ndarray] | None = None
        self._lin: dict[tuple[tuple[int, ...], bool], PlaneLinearisation] = {}

    @property
    def ready(self) -> bool:
        return self.model is not None

    def set_reference(self, detections: list[dict[int, np.ndarray]]) -> BedModel:
        """Reference pose from still frames (each a {id: corners} dict)."""
        ref = average_corners(detections)
        self._history.clear()
        self.model = fit_bed_model(ref, self.intr, self.size)
        self._ref_tag_H = {i: tag_pose(c, self.intr, self.size) for i, c in ref.items()}
        self._rt = (cv2.Rodrigues(self.model.R)[0], self.model.t.copy())
        self._lin.clear()
        return self.model

    def measure(self, tags: dict[int, np.ndarray], t: float | None = None) -> tuple[float, int] | None:
        """(sigma * displacement along the axis in m, number of tags used), or None if no known tag.
        t: the frame's time (s), which a rolling shutter needs (the frames' order gives the velocity)."""
        model = self.model
        if model is None:
            raise RuntimeError("set_reference() must be called before measure()")
        ids = [i for i in tags if i in model.corners]
        if not ids:
            return None
        d: np.ndarray | None
        if self.method == "per_tag":
            d = self._per_tag(tags, ids)
        elif self.method == "joint":
            d = self._joint(model, tags, ids)
        elif self.rolling_shutter_s > 0 and t is not None:
            d = self._plane_rolling(model, tags, ids, float(t))
        else:
            d = self._plane(model, tags, ids)
        if d is None:
            return None
        return self.sigma * float(d @ self.axis), len(ids)

    def _per_tag(self, tags: dict[int, np.ndarray], ids: list[int]) -> np.ndarray:
        ds = []
        for i in ids:
            Hrel = np.linalg.inv(self._ref_tag_H[i]) @ tag_pose(tags[i], self.intr, self.size)
            ds.append([Hrel[0, 3], -Hrel[1, 3]])  # tag frame y up -> plane y down
        return np.mean(ds, 0)

    def _joint(self, model: BedModel, tags: dict[int, np.ndarray], ids: list[int]) -> np.ndarray | None:
        assert self._rt is not None  # set with the model
        P = np.concatenate([model.corners[i] for i in ids])
        obj = np.column_stack([P, np.zeros(len(P))])
        img = np.concatenate([np.asarray(tags[i], float) for i in ids]).reshape(-1, 1, 2)
        rvec, tvec = (v.copy() for v in self._rt)
        ok, rvec, tvec = cv2.solvePnP(obj, img, self.intr.K, self.intr.dist, rvec, tvec,
                                      useExtrinsicGuess=True, flags=cv2.SOLVEPNP_ITERATIVE)
        if not ok:
            return None
        self._rt = (rvec, tvec)
        d = model.R.T @ (tvec.reshape(3) - model.t)
        return d[:2]

    def _velocity(self, t: float, d_now: np.ndarray | None) -> np.ndarray:
        """The bed's in-plane velocity (m/s) at t: the slope at t of the parabola through the last
        three of the previous displacements (each within HISTORY_GAP_S of the next and of t) and
        d_now (or of the line through two); zero without a recent history, or when the points ask
        for more than JUMP_ACCEL or MAX_SPEED (frames across a jump are no motion)."""
        pts: list[tuple[float, np.ndarray]] = []
        later = t
        for ti, di in reversed(self._history):
            if not (0 < later - ti <= HISTORY_GAP_S):
                break
            pts.insert(0, (ti - t, di))
            later = ti
        if d_now is not None:
            pts.append((0.0, d_now))
        if len(pts) < 2:
            return np.zeros(2)
        if len(pts) == 2:
            v = (pts[1][1] - pts[0][1]) / (pts[1][0] - pts[0][0])
            return v if float(np.linalg.norm(v)) <= MAX_SPEED else np.zeros(2)
        (x0, y0), (x1, y1), (x2, y2) = pts[-3:]
        w0, w1, w2 = (x1 - x0) * (x2 - x0), (x0 - x1) * (x2 - x1), (x0 - x2) * (x1 - x2)
        accel = 2.0 * (y0 / w0 + y1 / w1 + y2 / w2)
        if float(np.linalg.norm(accel)) > JUMP_ACCEL:
            return np.zeros(2)            # no bed accelerates so: frames across a move, or a torn frame
        # derivative at 0 of the Lagrange parabola through (x0, y0), (x1, y1), (x2 = 0, y2)
        v = ((-x1 - x2) / ((x0 - x1) * (x0 - x2)) * y0 + (-x0 - x2) / ((x1 - x0) * (x1 - x2)) * y1
             + (-x0 - x1) / ((x2 - x0) * (x2 - x1)) * y2)
        return v if float(np.linalg.norm(v)) <= MAX_SPEED else np.zeros(2)

    def _plane_rolling(self, model: BedModel, tags: dict[int, np.ndarray], ids: list[int], t: float) -> np.ndarray:
        """_plane with each corner at its row's read-out instant (see the module docstring)."""
        px = np.concatenate([np.asarray(tags[i], float) for i in ids])
        tau = (px[:, 1] / max(self.intr.height - 1, 1) - 0.5) * self.rolling_shutter_s
        n = self.intr.undistort_points(px)
        v_prev = self._velocity(t, None)
        d = self._plane(model, tags, ids, v_prev[None, :] * tau[:, None], n)
        if len(self._history) >= 2:
            t0, d0 = self._history[-1]
            off = float(np.linalg.norm(d - d0 - v_prev * (t - t0)))
            if off > JUMP_M + 0.5 * JUMP_ACCEL * (t - t0) ** 2:
                # the bed was moved (or re-seen) between frames, or this frame is torn across a
                # jump by the read-out: measured as if global, and no history starts from it
                self._history.clear()
                return self._plane(model, tags, ids, None, n)
        d = self._plane(model, tags, ids, self._velocity(t, d)[None, :] * tau[:, None], n)
        self._history.append((t, d))
        return d

    def _plane(self, model: BedModel, tags: dict[int, np.ndarray], ids: list[int],
               shift: np.ndarray | None = None, n: np.ndarray | None = None) -> np.ndarray:
        """In-plane translation (2,) m; shift (corners, 2) m: where each corner's bed was, relative
        to the frame's instant (the rolling shutter); n: the corners undistorted, when known."""
        tilt = self.method == "plane_tilt" and len(ids) > 1
        key = (tuple(ids), tilt)
        lin = self._lin.get(key)
        if lin is None:    # depends only on the model and which tags are in view: cached
            lin = plane_linearisation(model.R, model.t, np.concatenate([model.corners[i] for i in ids]), tilt=tilt)
            if len(self._lin) > 32:
                self._lin.clear()
            self._lin[key] = lin
        if shift is not None:
            lin = PlaneLinearisation(X0=lin.X0 + shift[:, :1] * model.R[:, 0] + shift[:, 1:2] * model.R[:, 1], J=lin.J)
        if n is None:
            n = self.intr.undistort_points(np.concatenate([np.asarray(tags[i], float) for i in ids]))
        return plane_solve(lin, n)[:2]


@dataclass(frozen=True)
class PlaneLinearisation:
    """What the plane solve needs of the reference: the plane points in the camera frame X0 (k, 3),
    m, and how they move per unknown J (k, 3, dof)."""

    X0: np.ndarray
    J: np.ndarray


def plane_linearisation(R: np.ndarray, t: np.ndarray, P: np.ndarray, *, tilt: bool = False) -> PlaneLinearisation:
    """Reference plane pose (R, t: plane -> camera, m) and plane points P (k, 2), m, linearised for
    the unknowns (d_x, d_y) in-plane, m, or with tilt also (heave m, tilt_x rad, tilt_y rad): the
    point (a, b) moves by d_x r1 + d_y r2 + (heave + tilt_x b - tilt_y a) r3."""
    r1, r2, r3 = R[:, 0], R[:, 1], R[:, 2]
    X0 = P[:, :1] * r1 + P[:, 1:2] * r2 + t
    ones = np.ones((len(P), 1))
    cols = [ones * r1, ones * r2]
    if tilt:
        cols += [ones * r3, P[:, 1:2] * r3, -P[:, :1] * r3]
    return PlaneLinearisation(X0=X0, J=np.stack(cols, axis=2))


def plane_solve(lin: PlaneLinearisation, n: np.ndarray) -> np.ndarray:
    """The unknowns of ``lin`` that best explain the observed normalised corners n (k, 2): linear
    least squares on n * Z - X = 0 weighted by 1 / Z (two passes: the minimum reprojection error up
    to second order), by the normal equations (dof <= 5, well conditioned)."""
    X0, J = lin.X0, lin.J
    z = X0[:, 2]
    A = np.concatenate([n[:, :1] * J[:, 2] - J[:, 0], n[:, 1:2] * J[:, 2] - J[:, 1]])
    b = np.concatenate([X0[:, 0] - n[:, 0] * z, X0[:, 1] - n[:, 1] * z])
    q = np.zeros(J.shape[2])
    for _ in range(2):
        w = 1.0 / (z + J[:, 2] @ q)
        w2 = np.concatenate([w, w]) ** 2
        Aw = A * w2[:, None]
        q = np.linalg.solve(Aw.T @ A, Aw.T @ b)
    return q
