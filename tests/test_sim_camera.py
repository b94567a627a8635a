"""The simulated camera against its own hidden truths: tags decoded with the right ids where the true
pinhole model puts them, frame timing and latency, faults, validation, calibration-board views."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from drivers.clock import ManualClock
from drivers.rigconfig import CameraConfig
from drivers.sim.boards import render_board_views
from drivers.sim.camera import CameraFaults, SimCamera
from drivers.sim.camera_model import camera_truth
from drivers.validate import ConfigError

_PARAMS = cv2.aruco.DetectorParameters()
_PARAMS.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
DETECTOR = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11), _PARAMS)


def _camera(position=lambda t: np.full_like(np.asarray(t, float), 0.2), sim=None, faults=None, clock=None):
    clock = clock or ManualClock()
    return clock, SimCamera(clock, position, CameraConfig(), sim or {}, faults or CameraFaults())


def _true_corners(cam: SimCamera, tag_id: int, x: float) -> np.ndarray:
    """Project a tag's true corners with the true camera model (independent of the renderer's map)."""
    tr = cam.truth
    ab = cam.scene.tag_corners_bed(tag_id) + np.array([x - tr.centre_position_m, 0.0])
    obj = np.column_stack([ab, np.zeros(4)])
    p, _ = cv2.projectPoints(obj, cv2.Rodrigues(tr.R)[0], tr.t, tr.K, tr.dist)
    return p.reshape(4, 2)


@pytest.mark.parametrize("x", [0.0, 0.1925, 0.385])
def test_tags_decoded_where_the_true_model_projects_them(x):
    clock, cam = _camera(lambda t: np.full_like(np.asarray(t, float), x), sim={"camera": {"noise_std": 0.0}})
    clock.t = 0.011
    frames = cam.read()
    assert frames and frames[-1].image.shape == (1024, 1280) and frames[-1].image.dtype == np.uint8
    corners, ids, _ = DETECTOR.detectMarkers(frames[-1].image)
    assert ids is not None and sorted(ids.ravel().tolist()) == [0, 1, 2, 3]
    for c, i in zip(corners, ids.ravel()):
        err = np.abs(c.reshape(4, 2) - _true_corners(cam, int(i), x)).max()
        assert err < 0.25, (i, err)


def test_frame_times_rate_and_latency():
    v = 0.4  # m/s: 4 mm between frames, 2.4 mm of latency
    clock, cam = _camera(lambda t: 0.1 + v * np.asarray(t, float),
                         sim={"truth": {"camera": {"latency_s": 0.006}}, "camera": {"noise_std": 0.0}})
    clock.t = 0.1
    frames = cam.read()
    assert [f.index for f in frames] == list(range(11))
    assert np.allclose([f.t for f in frames], np.arange(11) / 100.0)
    assert cam.read() == []  # nothing new until time advances
    clock.t = 0.125
    assert [f.index for f in cam.read()] == [11, 12]
    f = frames[5]
    corners, ids, _ = DETECTOR.detectMarkers(f.image)
    c0 = corners[list(ids.ravel()).index(0)].reshape(4, 2)
    seen = np.abs(c0 - _true_corners(cam, 0, 0.1 + v * (f.t - 0.006))).max()
    stamped = np.abs(c0 - _true_corners(cam, 0, 0.1 + v * f.t)).max()
    assert seen < 0.3 and stamped > 2.0


def test_queue_is_bounded_and_thins_evenly():
    """51 frames due, 5 kept: evenly spaced over the backlog (a simulator behind real time thins
    the stream; it does not leave a hole in it), the rest counted as dropped."""
    clock, cam = _camera(sim={"camera": {"max_queue": 5}})
    clock.t = 0.5
    frames = cam.read()
    idx = [f.index for f in frames]
    assert idx[0] == 0 and idx[-1] == 50 and len(idx) == 5 and max(np.diff(idx)) <= 13
    assert cam.health().dropped == 46


def test_health_does_not_wait_for_a_batch_being_rendered():
    """The engine polls health() while a reader thread renders (up to max_queue frames, ~100 ms):
    health() must answer during the rendering, not after it."""
    import threading

    clock, cam = _camera(sim={"camera": {"max_queue": 32}})
    answered = []
    real_render = cam.scene.render

    def render(offset_m, occluded=frozenset()):
        if not answered:  # first frame of the batch: ask for health from another thread now
            th = threading.Thread(target=lambda: answered.append(cam.health()))
            th.start()
            th.join(5.0)
            answered.append(None if th.is_alive() else "in time")
        return real_render(offset_m, occluded)

    cam.scene.render = render
    clock.t = 0.3
    frames = cam.read()
    assert len(frames) == 31
    assert answered[-1] == "in time" and answered[0].ok


def test_faults_lost_drop_and_occlusion():
    faults = CameraFaults()
    clock, cam = _camera(faults=faults)
    faults.lost = True
    clock.t = 0.05
    assert cam.read() == [] and not cam.health().ok
    faults.lost = False
    faults.drop_rate = 0.5
    got = 0  # read one frame period at a time so the queue bound does not hide the drop rate
    for k in range(200):
        clock.t = 0.05 + (k + 1) * 0.01
        got += len(cam.read())
    assert 70 <= got <= 130 and cam.health().ok and cam.health().dropped >= 70
    faults.drop_rate = 0.0
    faults.occluded = {2}
    clock.t += 0.01
    img = cam.read()[-1].image
    _, ids, _ = DETECTOR.detectMarkers(img)
    assert sorted(ids.ravel().tolist()) == [0, 1, 3]
    assert "occluded" in cam.health().message


def test_truth_validation_names_the_key():
    with pytest.raises(ConfigError, match=r"sim\.truth\.camera\.fx"):
        camera_truth(CameraConfig(), {"truth": {"camera": {"fx": -3}}})
    with pytest.raises(ConfigError, match=r"sim\.camera\.nosie_std.*unknown key"):
        SimCamera(ManualClock(), lambda t: t, CameraConfig(), {"camera": {"nosie_std": 1.0}})
    tr = camera_truth(CameraConfig(), {"truth": {"camera": {"tag_size_m": 0.0507, "fx": 990.0}}})
    assert tr.tag_size_m == 0.0507 and tr.K[0, 0] == 990.0


def test_board_views_calibrate_to_the_true_intrinsics():
    sim = {"truth": {"camera": {"fx": 1010.0, "fy": 1011.0, "cx": 650.0, "cy": 500.0, "k1": -0.15}}}
    views = render_board_views(8, seed=3, sim=sim)
    obj, img = [], []
    for im in views.images:
        ok, c = cv2.findChessboardCorners(im, views.pattern_size)
        assert ok
        c = cv2.cornerSubPix(im, c, (5, 5), (-1, -1), (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 30, 1e-3))
        obj.append(views.object_points())
        img.append(c)
    rms, K, dist, _, _ = cv2.calibrateCamera(obj, img, (views.width, views.height), None, None)
    assert rms < 0.1
    assert abs(K[0, 0] - 1010.0) < 3.0 and abs(K[1, 1] - 1011.0) < 3.0
    assert abs(K[0, 2] - 650.0) < 2.0 and abs(K[1, 2] - 500.0) < 2.0
    assert abs(dist.ravel()[0] + 0.15) < 0.02


def test_exposure_blurs_along_the_motion_centred_on_the_seen_instant():
    v = 0.5  # m/s: 4 ms exposure smears 2 mm (~3.4 px)
    pos = lambda t: 0.1 + v * np.asarray(t, float)  # noqa: E731
    sharp_clock, sharp = _camera(pos, sim={"camera": {"noise_std": 0.0}})
    blur_clock, blurred = _camera(pos, sim={"camera": {"noise_std": 0.0, "exposure_s": 0.004}})
    sharp_clock.t = blur_clock.t = 0.05
    a, b = sharp.read()[-1], blurred.read()[-1]
    # edges across the motion get softer: less squared-gradient energy along x, not along y
    gx_a, gx_b = ((np.diff(f.image.astype(float), axis=1) ** 2).sum() for f in (a, b))
    gy_a, gy_b = ((np.diff(f.image.astype(float), axis=0) ** 2).sum() for f in (a, b))
    assert gx_b < 0.8 * gx_a and gy_b > 0.9 * gy_a
    c_a, ids_a, _ = DETECTOR.detectMarkers(a.image)
    c_b, ids_b, _ = DETECTOR.detectMarkers(b.image)
    assert sorted(ids_b.ravel().tolist()) == [0, 1, 2, 3]
    ca = {int(i): c.reshape(4, 2).mean(0) for c, i in zip(c_a, ids_a.ravel())}
    cb = {int(i): c.reshape(4, 2).mean(0) for c, i in zip(c_b, ids_b.ravel())}
    assert max(np.abs(ca[i] - cb[i]).max() for i in ca) < 0.3  # tag centres stay at mid-exposure
