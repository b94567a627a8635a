"""Camera intrinsics: recovery of known focal lengths from synthetic projections and from the sim
camera's rendered board views (hidden truths in [sim.truth.camera]); refusals."""

from __future__ import annotations

import math
import threading
import tomllib

import cv2
import numpy as np
import pytest

from drivers.rigconfig import DEFAULT_RIG, parse_rig
from drivers.sim.boards import render_board_views
from drivers.sim.camera_model import camera_truth
from drivers.base import Frame
from shakebot_tui.calibration.errors import CalibrationError, CalibrationStopped
from shakebot_tui.calibration.intrinsics import BoardSpec, calibrate_from_points, calibrate_intrinsics


def _rot(ax, ay, az):
    return cv2.Rodrigues(np.array([ax, ay, az], float))[0]


def _synthetic(K, dist, n, seed, noise_px=0.1, max_tilt=0.6, size=(1280, 1024), same_pose=False):
    """Project the board's corners through a known camera from random poses."""
    board = BoardSpec()
    obj = board.object_points()
    rng = np.random.default_rng(seed)
    objs, pts = [], []
    centre = obj.mean(0)
    while len(pts) < n:
        if same_pose and pts:
            objs.append(obj)
            pts.append(pts[0] + rng.normal(0, 0.05, pts[0].shape).astype(np.float32))
            continue
        R = _rot(rng.uniform(-max_tilt, max_tilt), rng.uniform(-max_tilt, max_tilt), rng.uniform(-0.5, 0.5))
        z = rng.uniform(0.4, 0.7)
        t = np.array([rng.uniform(-0.12, 0.12), rng.uniform(-0.1, 0.1), z]) - R @ centre
        p, _ = cv2.projectPoints(obj, cv2.Rodrigues(R)[0], t, K, dist)
        p = p.reshape(-1, 2) + rng.normal(0, noise_px, (obj.shape[0], 2))
        if (p[:, 0] > 5).all() and (p[:, 0] < size[0] - 5).all() and (p[:, 1] > 5).all() and (p[:, 1] < size[1] - 5).all():
            objs.append(obj)
            pts.append(p.astype(np.float32))
    return objs, pts


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_synthetic_focal_length_recovered(seed):
    rng = np.random.default_rng(100 + seed)
    fx = rng.uniform(800, 1400)
    fy = fx * rng.uniform(0.995, 1.005)
    K = np.array([[fx, 0, rng.uniform(600, 680)], [0, fy, rng.uniform(480, 540)], [0, 0, 1]])
    dist = np.array([rng.uniform(-0.2, 0.1), rng.uniform(-0.05, 0.05), 0, 0, 0])
    objs, pts = _synthetic(K, dist, 12, seed)
    res = calibrate_from_points(objs, pts, (1280, 1024))
    assert abs(res.fit.fx / fx - 1) < 0.01 and abs(res.fit.fy / fy - 1) < 0.01
    assert res.fit.rms_px < 0.3 and res.views_used == 12


def test_too_few_views_refused():
    K = np.array([[1000.0, 0, 640], [0, 1000.0, 512], [0, 0, 1]])
    objs, pts = _synthetic(K, np.zeros(5), 5, 0)
    with pytest.raises(CalibrationError, match="at least 8"):
        calibrate_from_points(objs, pts, (1280, 1024))


def test_repeated_pose_refused():
    K = np.array([[1000.0, 0, 640], [0, 1000.0, 512], [0, 0, 1]])
    objs, pts = _synthetic(K, np.zeros(5), 12, 0, same_pose=True)
    with pytest.raises(CalibrationError, match="distinct views"):
        calibrate_from_points(objs, pts, (1280, 1024))


def test_fronto_parallel_views_refused_as_too_similar():
    K = np.array([[1000.0, 0, 640], [0, 1000.0, 512], [0, 0, 1]])
    objs, pts = _synthetic(K, np.zeros(5), 12, 0, max_tilt=0.02)
    with pytest.raises(CalibrationError, match="too similar"):
        calibrate_from_points(objs, pts, (1280, 1024))


def _cfg(truth_camera: dict):
    with open(DEFAULT_RIG, "rb") as fh:
        data = tomllib.load(fh)
    data.setdefault("sim", {}).setdefault("truth", {})["camera"] = truth_camera
    return parse_rig(data, "<test>")


@pytest.mark.parametrize("kind,seed", [("chessboard", 5), ("charuco", 6)])
def test_sim_camera_focal_within_1_percent(kind, seed):
    rng = np.random.default_rng(seed)
    f = float(rng.uniform(900, 1250))
    cfg = _cfg({"fx": f, "fy": f * float(rng.uniform(0.997, 1.003)), "k1": float(rng.uniform(-0.15, 0.05))})
    truth = camera_truth(cfg.camera, cfg.sim)
    views = render_board_views(10, seed=seed, camera_cfg=cfg.camera, sim=cfg.sim, kind=kind)
    board = BoardSpec(kind=kind, pattern_size=views.pattern_size, square_m=views.square_m, marker_m=views.marker_m)
    fr = []
    res = calibrate_intrinsics(views.images, board, progress=lambda a, m: fr.append(a))
    assert abs(res.fit.fx / truth.K[0, 0] - 1) < 0.01
    assert abs(res.fit.fy / truth.K[1, 1] - 1) < 0.01
    assert res.fit.rms_px < 0.5
    assert fr[-1] == 1.0 and all(0 <= a <= 1 for a in fr)


def test_images_without_a_board_refused():
    blank = [np.full((480, 640), 128, np.uint8) for _ in range(9)]
    with pytest.raises(CalibrationError, match="found in 0 of 9"):
        calibrate_intrinsics(blank)


def test_folder_of_images(tmp_path):
    with open(DEFAULT_RIG, "rb") as fh:
        data = tomllib.load(fh)
    cfg = parse_rig(data, "<test>")
    views = render_board_views(9, seed=11, camera_cfg=cfg.camera, sim=cfg.sim)
    for k, img in enumerate(views.images):
        cv2.imwrite(str(tmp_path / f"view-{k:02d}.png"), img)
    (tmp_path / "notes.txt").write_text("not an image")
    res = calibrate_intrinsics(tmp_path, BoardSpec(pattern_size=views.pattern_size, square_m=views.square_m))
    assert res.views_given == 9
    assert math.isclose(res.fit.fx, camera_truth(cfg.camera, cfg.sim).K[0, 0], rel_tol=0.01)
    # live frames (drivers.base.Frame) work the same, and a stop request is honoured
    frames = [Frame(t=0.1 * k, index=k, image=img) for k, img in enumerate(views.images)]
    live = calibrate_intrinsics(frames, BoardSpec(pattern_size=views.pattern_size, square_m=views.square_m))
    assert live.fit.fx == pytest.approx(res.fit.fx, rel=1e-6)
    ev = threading.Event()
    ev.set()
    with pytest.raises(CalibrationStopped):
        calibrate_intrinsics(frames, BoardSpec(pattern_size=views.pattern_size), stop_event=ev)
    with pytest.raises(CalibrationError, match="no images"):
        calibrate_intrinsics(_empty(tmp_path), BoardSpec())


def _empty(tmp_path):
    d = tmp_path / "empty"
    d.mkdir()
    return d
