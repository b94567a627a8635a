"""Bed displacement from tag corners (metres along the bed axis, relative to a reference pose).

Four estimators, all starting from the same reference (corners averaged over still frames):

* ``per_tag`` (the Shakebot paper): each tag's pose H_i^c by cv2.solvePnP(SOLVEPNP_IPPE_SQUARE)
  with the nominal tag size; the relative transform to the reference pose of the same tag,
  H_i^j = inv(H_j^c) H_i^c; its translation along the tag's x axis, averaged over visible tags.
* ``joint``: the tags are rigidly fixed to the bed, so one rigid bed pose is solved from all
  visible corners (cv2.solvePnP ITERATIVE from the previous pose) against the bed layout measured
  at the reference; the displacement is R_ref^T (t - t_ref) along the axis.
* ``plane`` (default, most accurate): the bed only slides in its plane, so with the reference plane
  pose fixed the two in-plane translations are the only unknowns; they follow from all corners by
  linear least squares (two reweighted passes = minimum reprojection error), no iteration.
* ``plane_tilt``: the same solve with the bed's small out-of-plane motion as three more unknowns
  (heave along the plane normal, the two tilts about the in-plane axes, linearised: a point (a, b)
  of the plane moves by (tilt_x b - tilt_y a) along the normal), still linear least squares, for a
  rail that is not straight or a carriage that rocks on its bearings. With a single tag in view it
  falls back to the in-plane solve (one tag's corners separate tilt from translation poorly).

The bed layout (tag positions on the plate, coplanar) is fitted once, jointly, from the averaged
reference corners (scipy least_squares over the plane pose and each tag's in-plane pose).
The perception scale sigma multiplies every output: x = sigma * d (calibrated: D = sigma d).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np
from scipy.optimize import least_squares

from shakebot_tui.perception.intrinsics import CameraIntrinsics

METHODS = ("plane", "joint", "per_tag", "plane_tilt")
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
                 method: str = "plane", axis: tuple[float, float] = (1.0, 0.0)) -> None:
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
        self.model: BedModel | None = None
        self._ref_tag_H: dict[int, np.ndarray] = {}
        self._rt: tuple[np.ndarray, np.ndarray] | None = None
        self._lin: dict[tuple[tuple[int, ...], bool], PlaneLinearisation] = {}

    @property
    def ready(self) -> bool:
        return self.model is not None

    def set_reference(self, detections: list[dict[int, np.ndarray]]) -> BedModel:
        """Reference pose from still frames (each a {id: corners} dict)."""
        ref = average_corners(detections)
        self.model = fit_bed_model(ref, self.intr, self.size)
        self._ref_tag_H = {i: tag_pose(c, self.intr, self.size) for i, c in ref.items()}
        self._rt = (cv2.Rodrigues(self.model.R)[0], self.model.t.copy())
        self._lin.clear()
        return self.model

    def measure(self, tags: dict[int, np.ndarray]) -> tuple[float, int] | None:
        """(sigma * displacement along the axis in m, number of tags used), or None if no known tag."""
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

    def _plane(self, model: BedModel, tags: dict[int, np.ndarray], ids: list[int]) -> np.ndarray:
        tilt = self.method == "plane_tilt" and len(ids) > 1
        key = (tuple(ids), tilt)
        lin = self._lin.get(key)
        if lin is None:    # depends only on the model and which tags are in view: cached
            lin = plane_linearisation(model.R, model.t, np.concatenate([model.corners[i] for i in ids]), tilt=tilt)
            if len(self._lin) > 32:
                self._lin.clear()
            self._lin[key] = lin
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
