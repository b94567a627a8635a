"""Tag tracking and bed displacement against the simulated camera's hidden truth (bed positions,
true intrinsics, true tag size)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from drivers.clock import ManualClock
from drivers.rigconfig import CameraConfig
from drivers.sim.boards import render_board_views
from drivers.sim.camera import CameraFaults, SimCamera
from shakebot_tui.benchmarks.detection import HOLD, displacement_accuracy
from shakebot_tui.calibration.intrinsics import BoardSpec, calibrate_intrinsics
from shakebot_tui.perception.displacement import DisplacementEstimator
from shakebot_tui.perception.intrinsics import CameraIntrinsics
from shakebot_tui.perception.tags import TagTracker

X_REF = 0.15


def bed_position(t):
    """0-0.1 s at X_REF; 0.1-0.35 s five held positions; then a 1.2 Hz cosine pulse of 0.15 m."""
    t = np.asarray(t, float)
    x = np.full_like(t, X_REF)
    for k, xk in enumerate(HOLD):
        x[(t >= 0.1 + 0.05 * k) & (t < 0.15 + 0.05 * k)] = xk
    m = t >= 0.4
    f = 1.2
    tau = np.clip(t[m] - 0.4, 0, 1 / f)
    x[m] = 0.05 + 0.075 * (1 - np.cos(2 * np.pi * f * tau))
    x[(t >= 0.35) & (t < 0.4)] = 0.05
    return x


@pytest.fixture(scope="module")
def trial():
    clock = ManualClock()
    cam = SimCamera(clock, bed_position, CameraConfig(), {"camera": {"max_queue": 10_000}}, CameraFaults())
    clock.t = 0.4 + 1 / 1.2
    frames = cam.read()
    tracker = TagTracker((0, 1, 2, 3))
    dets = [tracker.detect(f.image, f.t) for f in frames]
    t = np.array([f.t for f in frames])
    return cam, tracker, dets, t, bed_position(t - cam.truth.latency_s)


def _true_intrinsics(cam):
    return CameraIntrinsics(cam.truth.K, cam.truth.dist, cam.width, cam.height)


def test_tracker_finds_all_tags_with_rois_where_truth_puts_them(trial):
    cam, tracker, dets, t, truth = trial
    assert all(sorted(d) == [0, 1, 2, 3] for d in dets)
    # one full frame at the start and one after each of the 6 instantaneous jumps; none in the motion,
    # where the tags are measured from their edges alone but for one decoding per tag every 0.5 s
    st = tracker.stats
    assert st.full_frames <= 7 and st.roi_detections + st.edge_tracked >= 4 * (len(dets) - 7)
    assert st.edge_tracked >= 4 * (len(dets) - 7) - st.roi_detections and st.roi_detections <= 4 * 7 + 8
    # corners of the last frame against the true projection
    tr = cam.truth
    for i, c in dets[-1].items():
        ab = cam.scene.tag_corners_bed(i) + np.array([truth[-1] - tr.centre_position_m, 0])
        p, _ = cv2.projectPoints(np.column_stack([ab, np.zeros(4)]), cv2.Rodrigues(tr.R)[0], tr.t, tr.K, tr.dist)
        assert np.abs(c - p.reshape(4, 2)).max() < 0.1   # edge fitting; cornerSubPix was within 0.35


def test_tracker_falls_back_to_full_frame_when_a_tag_disappears():
    clock, faults = ManualClock(), CameraFaults()
    cam = SimCamera(clock, lambda t: 0.1 + 0.2 * np.asarray(t, float), CameraConfig(), {}, faults)
    tracker = TagTracker((0, 1, 2, 3), full_retry_s=0.05)
    clock.t = 0.05
    for f in cam.read():
        assert sorted(tracker.detect(f.image, f.t)) == [0, 1, 2, 3]
    faults.occluded = {1}
    clock.t = 0.2
    frames = cam.read()
    out = [tracker.detect(f.image, f.t) for f in frames]
    assert all(sorted(d) == [0, 2, 3] for d in out)
    full = tracker.stats.full_frames
    assert 2 <= full <= 1 + 1 + len(frames) // 4  # lost once, then retried only every 50 ms
    faults.occluded = set()
    clock.t = 0.3
    out = [tracker.detect(f.image, f.t) for f in cam.read()]
    assert sorted(out[-1]) == [0, 1, 2, 3]


@pytest.mark.parametrize("drop", [None, 2])
def test_plane_displacement_meets_accuracy_after_sigma(trial, drop):
    cam, _, dets, t, truth = trial
    est = DisplacementEstimator(_true_intrinsics(cam), CameraConfig().tag_size_m)
    sigma, rms, mx = displacement_accuracy(est, dets, t, truth, drop)
    assert rms <= 0.1e-3 and mx <= 0.3e-3, (rms, mx)
    # sigma recovers the hidden printed-tag scale (true 0.0503 / nominal 0.05) within the
    # detector's known sub-pixel corner bias (< 1 %)
    assert abs(sigma - cam.truth.tag_size_m / CameraConfig().tag_size_m) < 0.01


@pytest.mark.parametrize("method", ["joint", "per_tag"])
def test_joint_and_paper_methods_against_truth(trial, method):
    cam, _, dets, t, truth = trial
    est = DisplacementEstimator(_true_intrinsics(cam), CameraConfig().tag_size_m, method=method)
    _, rms, mx = displacement_accuracy(est, dets, t, truth, drop=2)
    assert rms <= (0.1e-3 if method == "joint" else 0.2e-3), rms


def test_displacement_with_intrinsics_calibrated_from_board_views(trial):
    cam, _, dets, t, truth = trial
    views = render_board_views(8, seed=5)
    board = BoardSpec(kind=views.kind, pattern_size=views.pattern_size, square_m=views.square_m,
                      marker_m=views.marker_m)
    intr = calibrate_intrinsics(views.images, board).fit.to_camera_intrinsics()  # the operator's path
    est = DisplacementEstimator(intr, CameraConfig().tag_size_m)
    _, rms, mx = displacement_accuracy(est, dets, t, truth)
    assert rms <= 0.1e-3 and mx <= 0.3e-3, (rms, mx)


def test_nominal_intrinsics_are_measurably_worse(trial):
    """The uncalibrated guess misses the lens distortion: the error is position-dependent (the tilt
    solve absorbs some of it as a seeming tilt of the bed, the in-plane solve none)."""
    cam, _, dets, t, truth = trial
    _, true_rms, _ = displacement_accuracy(DisplacementEstimator(_true_intrinsics(cam), CameraConfig().tag_size_m),
                                           dets, t, truth)
    for method, worse in (("plane", 0.2e-3), ("plane_tilt", 0.05e-3)):
        est = DisplacementEstimator(CameraIntrinsics.nominal(cam.width, cam.height), CameraConfig().tag_size_m,
                                    method=method)
        _, rms, _ = displacement_accuracy(est, dets, t, truth)
        assert rms > worse and rms > 5 * true_rms, (method, rms, true_rms)


def test_bad_inputs_are_refused():
    intr = CameraIntrinsics.nominal(1280, 1024)
    with pytest.raises(ValueError, match="method"):
        DisplacementEstimator(intr, 0.05, method="magic")
    with pytest.raises(ValueError, match="K ="):
        CameraIntrinsics(np.eye(3) * 2, np.zeros(5), 10, 10)
    with pytest.raises(ValueError, match="tag_ids"):
        TagTracker(())
