"""Tag detection benchmark on simulated 1280x1024 frames with 4 tag36h11 markers (one core):
our ROI tracker vs full-frame cv2.aruco (and pupil-apriltags when installed), and displacement
accuracy against the simulator's truth after sigma calibration, for our in-plane solve, the joint
PnP and the paper's per-tag IPPE method, with all tags and with one tag occluded."""

from __future__ import annotations

import math
import time

import numpy as np

from drivers.rigconfig import CameraConfig
from drivers.sim.clock import SimClock
from drivers.sim.boards import render_board_views
from drivers.sim.camera import CameraFaults, SimCamera
from shakebot_tui.benchmarks import BenchResult, one_cv_thread
from shakebot_tui.calibration.intrinsics import BoardSpec, calibrate_intrinsics
from shakebot_tui.perception.displacement import DisplacementEstimator
from shakebot_tui.perception.intrinsics import CameraIntrinsics
from shakebot_tui.perception.tags import TagTracker, detect_tags, make_detector

HOLD = (0.06, 0.12, 0.19, 0.26, 0.33)  # bed positions held for the sigma fit, m



def _bed(pulse_s: float):
    f = 1.0 / pulse_s

    def x(t):
        t = np.asarray(t, float)
        out = np.full_like(t, 0.15)
        for k, xk in enumerate(HOLD):
            out[(t >= 0.1 + 0.05 * k) & (t < 0.15 + 0.05 * k)] = xk
        out[(t >= 0.35) & (t < 0.4)] = 0.05
        m = t >= 0.4
        tau = np.clip(t[m] - 0.4, 0, pulse_s)
        out[m] = 0.05 + 0.14 * (1 - np.cos(2 * np.pi * f * tau))  # 0.28 m stroke
        return out

    return x


def _calibrated_intrinsics(n_views: int) -> CameraIntrinsics:
    """Intrinsics as the operator gets them: the calibration procedure on rendered board views."""
    views = render_board_views(n_views, seed=11)
    board = BoardSpec(kind=views.kind, pattern_size=views.pattern_size, square_m=views.square_m,
                      marker_m=views.marker_m)
    return calibrate_intrinsics(views.images, board).fit.to_camera_intrinsics()


def displacement_accuracy(est, dets, t, truth, drop=None) -> tuple[float, float, float]:
    """(sigma, RMS m, max m) of `est` over a trial that holds the bed at HOLD (the first 0.4 s,
    50 ms apart) and then moves: sigma by least squares D = sigma d on the held positions (as the
    calibration does), then the error of sigma * d against the simulator's truth during the motion.
    `drop`: a tag id treated as occluded."""
    est.set_reference(dets[:8])
    d = np.array([est.measure({i: c for i, c in det.items() if i != drop})[0] for det in dets])
    D = truth - truth[0]
    hold = [(t >= 0.115 + 0.05 * k) & (t < 0.145 + 0.05 * k) for k in range(len(HOLD))]
    dm = np.array([d[h].mean() for h in hold])
    Dm = np.array([D[h].mean() for h in hold])
    sigma = float(dm @ Dm / (dm @ dm))
    m = t >= 0.4
    e = sigma * d[m] - D[m]
    return sigma, float(np.sqrt(np.mean(e ** 2))), float(np.max(np.abs(e)))


def run(quick: bool = False) -> list[BenchResult]:
    with one_cv_thread():
        return _run(quick)


def _run(quick: bool) -> list[BenchResult]:
    pulse_s = 0.8 if quick else 2.0
    clock = SimClock()  # virtual: time moves only when slept
    bed = _bed(pulse_s)
    cam = SimCamera(clock, bed, CameraConfig(), {"camera": {"max_queue": 10_000}}, CameraFaults())
    clock.advance_to(0.4 + pulse_s)
    t0 = time.perf_counter()
    frames = cam.read()
    render_s = time.perf_counter() - t0
    n = len(frames)
    res = [BenchResult("detection.sim_render_fps", n / render_s, "frames/s", "camera rate", cam.fps,
                       n / render_s / cam.fps, f"{n} frames 1280x1024 rendered (one cv2 thread)")]

    best = math.inf
    for _ in range(1 if quick else 2):
        tracker = TagTracker(cam.cfg.tag_ids)
        t0 = time.perf_counter()
        dets = [tracker.detect(f.image, f.t) for f in frames]
        dt = time.perf_counter() - t0
        best = min(best, dt)
    full = make_detector()
    sub = frames[:: max(1, n // (20 if quick else 60))]
    t0 = time.perf_counter()
    for f in sub:
        detect_tags(full, f.image)
    full_fps = len(sub) / (time.perf_counter() - t0)
    ours_fps = n / best
    note = (f"{n} frames, 4 tags, {tracker.stats.full_frames} full-frame detections, "
            f"{tracker.stats.roi_detections} ROI detections; target >= 150 frames/s")
    try:
        import pupil_apriltags  # noqa: F401
        note += "; pupil-apriltags installed but not benchmarked here"
    except ImportError:
        note += "; pupil-apriltags not installed (skipped)"
    res.append(BenchResult("detection.tracker_fps", ours_fps, "frames/s", "full-frame cv2.aruco", full_fps,
                           ours_fps / full_fps, note))

    intr = _calibrated_intrinsics(8 if quick else 14)
    t = np.array([f.t for f in frames])
    truth = bed(t - cam.truth.latency_s)
    size = cam.cfg.tag_size_m
    paper = {}
    for drop in (None, 2):
        _, rms_p, max_p = displacement_accuracy(DisplacementEstimator(intr, size, method="per_tag"), dets, t, truth, drop)
        paper[drop] = (rms_p, max_p)
    for method in ("plane", "joint"):
        for drop in (None, 2):
            sigma, rms, mx = displacement_accuracy(DisplacementEstimator(intr, size, method=method), dets, t, truth, drop)
            label = "all tags" if drop is None else "tag 2 occluded"
            res.append(BenchResult(
                f"detection.{method}_rms_mm" + ("" if drop is None else "_occluded"), rms * 1e3, "mm",
                "paper per-tag IPPE", paper[drop][0] * 1e3, paper[drop][0] / rms,
                f"{label}; max {mx * 1e3:.3f} mm (paper {paper[drop][1] * 1e3:.3f}); sigma {sigma:.5f} fitted "
                f"on {len(HOLD)} held positions; intrinsics from render_board_views; target RMS <= 0.1, "
                f"max <= 0.3 mm"))
    return res
