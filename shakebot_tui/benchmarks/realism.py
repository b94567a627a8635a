"""Perception under the simulator's realism effects (issue 16 item 3, in part): displacement RMS /
max of today's pipeline (ROI tracker, cornerSubPix corners, the in-plane solve, sigma fitted on held
positions) against the true bed at each frame's stamp, on the clean simulator (the baseline, same
run) and with each effect alone and all together:

- motion blur: exposure_s = 10 ms (0.5 m/s smears 5 mm across the exposure)
- rolling shutter: 10 ms read-out top to bottom
- timestamp jitter: 1 ms standard deviation of the host's frame stamps
- camera latency: the frame shows the bed 40 ms before its stamp (today's default sim: 6 ms), with
  the rig file's camera.latency_s = 0 and, in "latency_40ms_known", = 0.04 s (the reader subtracts it)

- MJPEG: every frame JPEG-encoded at quality 70 and decoded (a UVC camera's 8x8 block artefacts)
- lighting drift: the exposure gain swings +/-25 % with a 0.7 s period over a 0.8..1.2 illumination
  ramp across the image (the bright corner saturates the tags' white border)
- out-of-plane bed motion: heave 0.3 mm and pitch/roll 0.08 deg along a wavy rail, pitch 0.1 deg/g
  and roll 0.05 deg/g of carriage rocking; "out_of_plane_tilt_solve" measures the same frames with
  the estimator's "plane_tilt" method (heave and tilts solved too), "scene_all" the three together

The intrinsics are the true ones (so only the effect differs between rows); targets RMS <= 0.1 mm,
max <= 0.3 mm. The effects are opt-in in the sim ([sim.camera] exposure_s, rolling_shutter_s,
timestamp_jitter_s, jpeg_quality, gain_drift, light_gradient, [sim.truth.camera] latency_s,
[sim.truth.out_of_plane]) until the pipeline meets the targets under them.
"""

from __future__ import annotations

import numpy as np

from shakebot_tui.benchmarks import BenchResult, one_cv_thread

LIGHT = {"gain_drift": 0.25, "gain_period_s": 0.7, "light_gradient": 0.4}   # +/-25 % exposure, 0.8-1.2 ramp
EFFECTS: dict[str, tuple[dict, dict]] = {     # name -> ([sim.camera] keys, [sim.truth.camera] keys)
    "clean": ({}, {"latency_s": 0.0}),
    "motion_blur": ({"exposure_s": 0.01}, {"latency_s": 0.0}),
    "rolling_shutter": ({"rolling_shutter_s": 0.01}, {"latency_s": 0.0}),
    "timestamp_jitter": ({"timestamp_jitter_s": 0.001}, {"latency_s": 0.0}),
    "latency_40ms": ({}, {"latency_s": 0.04}),
    "latency_40ms_known": ({}, {"latency_s": 0.04}),
    "all": ({"exposure_s": 0.01, "rolling_shutter_s": 0.01, "timestamp_jitter_s": 0.001}, {"latency_s": 0.04}),
    "mjpeg_q70": ({"jpeg_quality": 70}, {"latency_s": 0.0}),
    "light_drift": (dict(LIGHT), {"latency_s": 0.0}),
    "out_of_plane": ({}, {"latency_s": 0.0}),
    "out_of_plane_tilt_solve": ({}, {"latency_s": 0.0}),
    "scene_all": ({"jpeg_quality": 70, **LIGHT}, {"latency_s": 0.0}),
}

KNOWN_LATENCY_S = {"latency_40ms_known": 0.04}   # the rig file's camera.latency_s (the reader subtracts it)
# [sim.truth.out_of_plane]: a rail 0.3 mm out of straight with 0.08 deg pitch and roll over a 0.3 m
# wave, and a carriage rocking 0.1 deg/g pitch, 0.05 deg/g roll
RAIL = {"heave_m": 0.0003, "pitch_deg": 0.08, "roll_deg": 0.08, "wavelength_m": 0.3,
        "pitch_per_g_deg": 0.1, "roll_per_g_deg": 0.05}
OUT_OF_PLANE = {"out_of_plane": RAIL, "out_of_plane_tilt_solve": RAIL, "scene_all": RAIL}
METHOD = {"out_of_plane_tilt_solve": "plane_tilt", "scene_all": "plane_tilt"}   # default: "plane"


def accuracy(effect: str, *, pulse_s: float = 2.0, fps: float = 100.0) -> tuple[float, float, float]:
    """(RMS, max, RMS after the best time shift) displacement error, m, of today's pipeline under
    one EFFECTS entry."""
    from drivers.rigconfig import CameraConfig
    from drivers.sim.camera import CameraFaults, SimCamera
    from drivers.sim.clock import SimClock
    from shakebot_tui.benchmarks.detection import _bed
    from shakebot_tui.perception.displacement import DisplacementEstimator
    from shakebot_tui.perception.intrinsics import CameraIntrinsics
    from shakebot_tui.perception.tags import TagTracker

    render, truth_cam = EFFECTS[effect]
    clock = SimClock()
    bed = _bed(pulse_s)
    sim = {"camera": {"max_queue": 10_000, **render},
           "truth": {"camera": dict(truth_cam), "out_of_plane": OUT_OF_PLANE.get(effect, {})}}
    cam = SimCamera(clock, bed, CameraConfig(fps=fps), sim, CameraFaults())
    clock.advance_to(0.4 + pulse_s)
    frames = cam.read()
    tracker = TagTracker(cam.cfg.tag_ids)
    dets = [tracker.detect(f.image, f.t) for f in frames]
    t = np.array([f.t for f in frames]) - KNOWN_LATENCY_S.get(effect, 0.0)   # as PerceptionReader stamps them
    tr = cam.truth
    intr = CameraIntrinsics(K=tr.K, dist=tr.dist, width=tr.width, height=tr.height)
    est = DisplacementEstimator(intr, cam.cfg.tag_size_m, method=METHOD.get(effect, "plane"))
    est.set_reference(dets[:8])
    meas = [est.measure(det) for det in dets]
    d = np.array([m[0] if m is not None else np.nan for m in meas])
    return errors(d, t, bed, tr.latency_s - KNOWN_LATENCY_S.get(effect, 0.0))


def errors(d: np.ndarray, t: np.ndarray, bed, latency_s: float) -> tuple[float, float, float]:
    """(RMS, max, RMS after the best constant time shift), m, of the raw displacements d at frame
    stamps t against the true bed. sigma is fitted on the held positions (the bed still, as in the
    calibration: frames whose scene instant t - latency lies in a hold) as detection.HOLD defines."""
    from shakebot_tui.benchmarks.detection import HOLD

    seen = t - latency_s
    hold = [(seen >= 0.115 + 0.05 * k) & (seen < 0.145 + 0.05 * k) for k in range(len(HOLD))]
    ref = float(bed(np.array([0.0]))[0])
    dm = np.array([np.nanmean(d[h]) for h in hold])
    Dm = np.array([HOLD[k] - ref for k in range(len(HOLD))])
    A = np.column_stack([dm, np.ones_like(dm)])
    sigma, c = np.linalg.lstsq(A, Dm, rcond=None)[0]
    m = (t >= 0.45) & np.isfinite(d)      # a frame without a tag is no measurement
    x = sigma * d[m] + c

    def err(shift: float) -> np.ndarray:
        return x - (bed(t[m] - shift) - ref)

    e = err(0.0)
    shifts = np.arange(-0.1, 0.1001, 0.0005)
    best = min(float(np.sqrt(np.mean(err(s) ** 2))) for s in shifts)
    return float(np.sqrt(np.mean(e ** 2))), float(np.max(np.abs(e))), best


def run(quick: bool = False) -> list[BenchResult]:
    fps = 50.0 if quick else 100.0
    with one_cv_thread():
        acc = {name: accuracy(name, fps=fps) for name in EFFECTS}
    clean_rms, clean_max, _ = acc["clean"]
    out = []
    for name, (rms, mx, aligned) in acc.items():
        ok = rms <= 1e-4 and mx <= 3e-4
        verdict = f"{'meets' if ok else 'misses'} the targets RMS <= 0.1 mm, max <= 0.3 mm"
        if name == "clean":
            note = f"the easy simulator (no blur, global shutter, exact stamps, no latency); max {mx * 1e3:.3f} mm"
        else:
            note = f"max {mx * 1e3:.3f} mm (clean {clean_max * 1e3:.3f}); {verdict}"
        note += (f"; RMS {aligned * 1e3:.3f} mm after the best constant time shift (what a known latency "
                 f"removes); 0.28 m cosine stroke in 2.0 s at {fps:.0f} fps, true intrinsics")
        out.append(BenchResult(f"realism.{name}_rms_mm", rms * 1e3, "mm", "clean simulator, same pipeline",
                               clean_rms * 1e3, clean_rms / rms if rms > 0 else None, note))
    return out
