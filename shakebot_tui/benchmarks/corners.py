"""Corner bias of the tag detector against the simulator's true corners, as the blur changes (issue
16 item 2, measured part): cornerSubPix (the trials' default) and AprilTag's edge refinement, each
corner's error along the tag's diagonal (negative = inside the true square), the edge blur the
console measures (perception.sharpness) and what the change of the bias does to the tag scale (and
so to a sigma calibrated at another focus)."""

from __future__ import annotations

import math

import cv2
import numpy as np

from shakebot_tui.benchmarks import BenchResult, one_cv_thread

BLURS_PX = (0.5, 0.7, 1.0, 1.2)    # the renderer's Gaussian blur (image px)
POSITIONS_M = (0.1, 0.2, 0.3)


def _still(x: float):
    """Bed position function of a bed held at x (m)."""
    return lambda t: np.full_like(np.asarray(t, float), x)


def radial_bias(blur_px: float, refine: str, positions_m: tuple[float, ...] = POSITIONS_M
                ) -> tuple[float, float, float]:
    """(mean radial corner error px, the measured edge blur px, the mean tag side px) over the four
    tags at the given still bed positions (noise 2 grey levels)."""
    from drivers.clock import ManualClock
    from drivers.rigconfig import CameraConfig
    from drivers.sim.camera import CameraFaults, SimCamera
    from shakebot_tui.perception.sharpness import focus_of
    from shakebot_tui.perception.tags import detect_tags, make_detector

    from shakebot_tui.perception.edges import refine_quads
    from shakebot_tui.perception.intrinsics import CameraIntrinsics

    det = make_detector(refine=refine)
    rad, blur, side = [], [], []
    for x in positions_m:
        clock = ManualClock()
        cam = SimCamera(clock, _still(x), CameraConfig(), {"camera": {"blur_px": blur_px}}, CameraFaults())
        clock.t = 0.011
        img = cam.read()[-1].image
        tags = detect_tags(det, img)
        tr = cam.truth
        if refine == "edges":     # the tracker's corners: the square's fitted edges (perception.edges)
            ids = sorted(tags)
            fits = refine_quads(img, np.array([tags[i] for i in ids]), CameraIntrinsics(tr.K, tr.dist, tr.width, tr.height))
            tags = {i: f.corners for i, f in zip(ids, fits) if f is not None}
        for i, c in tags.items():
            ab = cam.scene.tag_corners_bed(i) + np.array([x - tr.centre_position_m, 0.0])
            p, _ = cv2.projectPoints(np.column_stack([ab, np.zeros(4)]), cv2.Rodrigues(tr.R)[0], tr.t, tr.K, tr.dist)
            true = p.reshape(4, 2)
            u = true - true.mean(0)
            u /= np.linalg.norm(u, axis=1, keepdims=True)
            rad.extend(((c - true) * u).sum(1).tolist())
        f = focus_of(img, tags)
        if f is not None:
            blur.append(f.blur_px)
            side.append(f.side_px)
    return float(np.mean(rad)), float(np.mean(blur)), float(np.mean(side))


def run(quick: bool = False) -> list[BenchResult]:
    pos = POSITIONS_M[1:2] if quick else POSITIONS_M
    with one_cv_thread():
        m = {(b, r): radial_bias(b, r, pos) for b in BLURS_PX for r in ("subpix", "apriltag", "edges")}
    out = []
    for b in BLURS_PX:
        sub, meas, side = m[(b, "subpix")]
        apr = m[(b, "apriltag")][0]
        out.append(BenchResult(f"corners.subpix_bias_px_blur{b:g}", sub, "px", "AprilTag edge refinement", apr,
                               abs(apr / sub) if sub else None,
                               f"radial corner error vs the sim's true corners (negative = inside), blur "
                               f"{b:g} px rendered, {meas:.2f} px measured at the edges, tag side {side:.1f} px"))
        edge = m[(b, "edges")][0]
        out.append(BenchResult(f"corners.edges_bias_px_blur{b:g}", edge, "px", "cornerSubPix", sub,
                               abs(sub / edge) if edge else None,
                               f"the trials' corners (perception.edges: the square's four fitted edges, what "
                               f"the tracker reports) at blur {b:g} px; AprilTag's refinement {apr:+.3f} px"))
    (s7, _, side7), (s12, _, _) = m[(0.7, "subpix")], m[(1.2, "subpix")]
    a7, a12 = m[(0.7, "apriltag")][0], m[(1.2, "apriltag")][0]
    shift = math.sqrt(2.0) * (s12 - s7) / side7
    shift_a = math.sqrt(2.0) * (a12 - a7) / side7
    out.append(BenchResult("corners.scale_shift_blur0.7_to_1.2_pct", abs(shift) * 100, "%", "AprilTag edge refinement",
                           abs(shift_a) * 100, abs(shift / shift_a) if shift_a else None,
                           "how far a sigma calibrated at a 0.7 px blur would be off at 1.2 px with cornerSubPix "
                           f"corners (sqrt(2) x the bias change / the tag side); bias slope {(s12 - s7) / 0.5:.3f} px "
                           "per px of blur"))
    e7, e12 = m[(0.7, "edges")][0], m[(1.2, "edges")][0]
    shift_e = math.sqrt(2.0) * (e12 - e7) / side7
    out.append(BenchResult("corners.edges_scale_shift_blur0.7_to_1.2_pct", abs(shift_e) * 100, "%", "cornerSubPix",
                           abs(shift) * 100, abs(shift / shift_e) if shift_e else None,
                           "the same with the trials' edge-fitted corners: a focus drift no longer moves sigma"))
    return out
