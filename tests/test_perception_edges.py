"""Issue 16 items 2 and 3: edge-fitted tag corners and the rolling-shutter-aware solve, against the
simulator's hidden truths (true corner projections, the true bed motion), with the blur, the
exposure, the read-out time and the occluded tags varied; each against cornerSubPix / the
global-shutter solve, which the same assertion fails."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from drivers.clock import ManualClock
from drivers.rigconfig import CameraConfig
from drivers.sim.camera import CameraFaults, SimCamera
from shakebot_tui.benchmarks.realism import pipeline_error
from shakebot_tui.perception.edges import refine_quad, refine_quads
from shakebot_tui.perception.intrinsics import CameraIntrinsics
from shakebot_tui.perception.tags import TagTracker, detect_tags, make_detector


def _still_frame(x: float, render: dict):
    clock = ManualClock()
    cam = SimCamera(clock, lambda t: np.full_like(np.asarray(t, float), x), CameraConfig(), {"camera": render},
                    CameraFaults())
    clock.t = 0.011
    return cam, cam.read()[-1].image


def _true_corners(cam, tag: int, x: float) -> np.ndarray:
    tr = cam.truth
    ab = cam.scene.tag_corners_bed(tag) + np.array([x - tr.centre_position_m, 0.0])
    p, _ = cv2.projectPoints(np.column_stack([ab, np.zeros(4)]), cv2.Rodrigues(tr.R)[0], tr.t, tr.K, tr.dist)
    return p.reshape(4, 2)


def _radial(c: np.ndarray, true: np.ndarray) -> np.ndarray:
    u = true - true.mean(0)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return ((c - true) * u).sum(1)


@pytest.mark.parametrize("blur_px, x", [(0.5, 0.12), (0.9, 0.2), (1.3, 0.27)])
def test_edge_corners_have_no_blur_dependent_bias(blur_px, x):
    cam, img = _still_frame(x, {"blur_px": blur_px})
    tr = cam.truth
    intr = CameraIntrinsics(tr.K, tr.dist, tr.width, tr.height)
    sub = detect_tags(make_detector(refine="subpix"), img)
    assert sorted(sub) == [0, 1, 2, 3]
    fits = refine_quads(img, np.array([sub[i] for i in sorted(sub)]), intr)
    edge_r = np.concatenate([_radial(f.corners, _true_corners(cam, i, x)) for i, f in zip(sorted(sub), fits)])
    sub_r = np.concatenate([_radial(sub[i], _true_corners(cam, i, x)) for i in sorted(sub)])
    assert abs(edge_r.mean()) < 0.03 and np.abs(edge_r).max() < 0.12, edge_r
    assert sub_r.mean() < -0.2          # cornerSubPix: inside the square, more so as the blur grows
    assert all(f.contrast > 150 and f.rms_px < 0.1 for f in fits)
    # without intrinsics the lines are fitted in pixels: only the lens's curvature is left
    raw = refine_quad(img, sub[0])
    assert raw is not None and np.abs(raw.corners - _true_corners(cam, 0, x)).max() < 0.15


def test_the_tag_scale_does_not_move_with_the_focus():
    """A focus drift from 0.7 to 1.2 px moved cornerSubPix's tag scale 0.165 % (the issue); the
    edge-fitted tag side stays within 0.02 %."""
    sides = {}
    for refine in ("edges", "subpix"):
        for blur in (0.7, 1.2):
            cam, img = _still_frame(0.2, {"blur_px": blur})
            tr = cam.truth
            tracker = TagTracker((0, 1, 2, 3), refine=refine, intrinsics=CameraIntrinsics(tr.K, tr.dist, tr.width, tr.height))
            tags = tracker.detect(img, 0.0)
            sides[refine, blur] = np.mean([np.linalg.norm(c - np.roll(c, 1, 0), axis=1).mean() for c in tags.values()])
    assert abs(sides["edges", 1.2] / sides["edges", 0.7] - 1) < 2e-4
    assert abs(sides["subpix", 1.2] / sides["subpix", 0.7] - 1) > 1e-3


def test_edges_refuse_what_is_not_a_tag_square():
    cam, img = _still_frame(0.2, {})
    c = detect_tags(make_detector(), img)[0]
    assert refine_quad(img, c - c.min(0) - 30) is None                  # off the image
    assert refine_quad(np.full_like(img, 128), c) is None               # no contrast
    assert refine_quad(img, c[:, ::-1] * 0 + c.mean(0) + np.array([[-3, -3], [3, -3], [3, 3], [-3, 3]])) is None


@pytest.mark.parametrize("exposure_s", [0.005, 0.012])
def test_motion_blur_meets_the_targets_with_edge_corners(exposure_s):
    """A 0.28 m stroke in 1.5 s (0.59 m/s peak) smeared over the exposure: RMS <= 0.1 mm, max <=
    0.3 mm against the true bed; cornerSubPix misses the max at the longer exposure."""
    rms, mx, _ = pipeline_error({"exposure_s": exposure_s}, {"latency_s": 0.0}, pulse_s=1.5, fps=60.0)
    assert rms <= 1e-4 and mx <= 3e-4, (rms, mx)
    if exposure_s > 0.01:
        _, old_max, _ = pipeline_error({"exposure_s": exposure_s}, {"latency_s": 0.0}, pulse_s=1.5, fps=60.0,
                                       refine="subpix")
        assert old_max > 3e-4, old_max


@pytest.mark.parametrize("readout_s, occluded", [(0.008, {1}), (0.016, {0, 1}), (0.012, set())])
def test_rolling_shutter_meets_the_targets_when_the_read_out_is_known(readout_s, occluded):
    """Each corner is placed at its row's read-out instant: with the top tags hidden the tags' rows
    no longer balance, and the global-shutter solve is late or early by the rows' mean offset."""
    kw = dict(pulse_s=1.5, fps=60.0, occluded=occluded)
    rms, mx, _ = pipeline_error({"rolling_shutter_s": readout_s}, {"latency_s": 0.0}, known_readout_s=readout_s, **kw)
    assert rms <= 0.25e-4 and mx <= 0.6e-4, (rms, mx)
    if occluded:
        rms0, mx0, _ = pipeline_error({"rolling_shutter_s": readout_s}, {"latency_s": 0.0}, **kw)
        assert mx0 > 3 * mx and rms0 > 0.8e-4 * readout_s / 0.008, (rms0, mx0)


def test_the_edge_tracker_decodes_when_a_check_fails_and_every_verify_interval():
    clock, faults = ManualClock(), CameraFaults()
    cam = SimCamera(clock, lambda t: 0.1 + 0.3 * np.asarray(t, float), CameraConfig(fps=50.0), {}, faults)
    tracker = TagTracker((0, 1, 2, 3), verify_s=0.2)
    clock.t = 0.6
    frames = cam.read()
    out = [tracker.detect(f.image, f.t) for f in frames]
    assert all(sorted(d) == [0, 1, 2, 3] for d in out)
    st = tracker.stats
    # each tag decoded at the start and then about every 0.2 s: 30 frames x 4 tags, ~3 decodings each
    assert st.full_frames == 1 and 8 <= st.roi_detections <= 16 and st.edge_tracked == 4 * len(frames) - 4 - st.roi_detections
    # a tag covered: its edges fail the checks, the ROI finds nothing, and the tag is dropped
    faults.occluded = {2}
    clock.t = 0.7
    later = [tracker.detect(f.image, f.t) for f in cam.read()]
    assert all(sorted(d) == [0, 1, 3] for d in later) and st.edge_rejected >= 1 and 2 not in tracker.tracks
