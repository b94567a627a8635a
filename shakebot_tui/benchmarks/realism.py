"""Perception under the simulator's realism effects (issue 16 item 3): displacement RMS / max
against the true bed at each frame's instant, of the pipeline (edge-fitted corners, perception.edges;
the rolling-shutter-aware in-plane solve; sigma fitted on held positions) against the pipeline before
it (cornerSubPix corners, the global-shutter solve) in the same run, on the clean simulator and with
each effect alone and all together:

- motion blur: exposure_s = 10 ms (0.5 m/s smears 5 mm across the exposure)
- rolling shutter: 10 ms read-out top to bottom (and with tag 1 occluded: the tags' rows no longer
  balance); the rig file's camera.rolling_shutter_s = 0.01 s for the new pipeline
- timestamp jitter: 1 ms standard deviation of the host's frame stamps
- USB bursts: frames arrive 4 at a time, each stamped at the arrival of its burst's last frame (the
  first of a burst 3 periods late)
- camera latency: the frame shows the bed 40 ms before its stamp (today's default sim: 6 ms), with
  the rig file's camera.latency_s = 0 and, in "latency_40ms_known" and "all", = 0.04 s (the reader
  subtracts it: a latency must be measured, nothing in a frame reveals it)

- MJPEG: every frame JPEG-encoded at quality 70 and decoded (a UVC camera's 8x8 block artefacts)
- lighting drift: the exposure gain swings +/-25 % with a 0.7 s period over a 0.8..1.2 illumination
  ramp across the image (the bright corner saturates the tags' white border)
- out-of-plane bed motion: heave 0.3 mm and pitch/roll 0.08 deg along a wavy rail, pitch 0.1 deg/g
  and roll 0.05 deg/g of carriage rocking (the new pipeline solves heave and tilts too, the
  estimator's "plane_tilt" method; before, "plane")
- all: every effect above at once (the latency known, the read-out known)

The new pipeline's stamps go through the frame-stamp filter exactly as PerceptionReader applies it
(perception.stamps.filter_for / regularised); the pipeline before it used the camera's raw stamps.
The intrinsics are the true ones (so only the effect differs between rows); targets RMS <= 0.1 mm,
max <= 0.3 mm.
"""

from __future__ import annotations

import numpy as np

from shakebot_tui.benchmarks import BenchResult, one_cv_thread

LIGHT = {"gain_drift": 0.25, "gain_period_s": 0.7, "light_gradient": 0.4}   # +/-25 % exposure, 0.8-1.2 ramp
EFFECTS: dict[str, tuple[dict, dict]] = {     # name -> ([sim.camera] keys, [sim.truth.camera] keys)
    "clean": ({}, {"latency_s": 0.0}),
    "motion_blur": ({"exposure_s": 0.01}, {"latency_s": 0.0}),
    "rolling_shutter": ({"rolling_shutter_s": 0.01}, {"latency_s": 0.0}),
    "rolling_shutter_occluded": ({"rolling_shutter_s": 0.01}, {"latency_s": 0.0}),
    "timestamp_jitter": ({"timestamp_jitter_s": 0.001}, {"latency_s": 0.0}),
    "usb_bursts": ({"usb_burst_frames": 4}, {"latency_s": 0.0}),
    "latency_40ms": ({}, {"latency_s": 0.04}),
    "latency_40ms_known": ({}, {"latency_s": 0.04}),
    "mjpeg_q70": ({"jpeg_quality": 70}, {"latency_s": 0.0}),
    "light_drift": (dict(LIGHT), {"latency_s": 0.0}),
    "out_of_plane": ({}, {"latency_s": 0.0}),
    "all": ({"exposure_s": 0.01, "rolling_shutter_s": 0.01, "timestamp_jitter_s": 0.001, "usb_burst_frames": 4,
             "jpeg_quality": 70, **LIGHT}, {"latency_s": 0.04}),
}

KNOWN_LATENCY_S = {"latency_40ms_known": 0.04, "all": 0.04}   # the rig file's camera.latency_s (the reader subtracts it)
OCCLUDED = {"rolling_shutter_occluded": {1}}   # tags hidden for the whole run
# [sim.truth.out_of_plane]: a rail 0.3 mm out of straight with 0.08 deg pitch and roll over a 0.3 m
# wave, and a carriage rocking 0.1 deg/g pitch, 0.05 deg/g roll
RAIL = {"heave_m": 0.0003, "pitch_deg": 0.08, "roll_deg": 0.08, "wavelength_m": 0.3,
        "pitch_per_g_deg": 0.1, "roll_per_g_deg": 0.05}
OUT_OF_PLANE = {"out_of_plane": RAIL, "all": RAIL}


def accuracy(effect: str, *, pulse_s: float = 2.0, fps: float = 100.0, refine: str = "edges"
             ) -> tuple[float, float, float]:
    """(RMS, max, RMS after the best time shift) displacement error, m, of the pipeline under one
    EFFECTS entry, with the tracker's corner refinement `refine` ("subpix": the pipeline before
    edge fitting, which also solved as if the shutter were global and the bed flat, and took the
    raw stamps)."""
    render, truth_cam = EFFECTS[effect]
    new = refine == "edges"
    readout = float(render.get("rolling_shutter_s", 0.0)) if new else 0.0
    return pipeline_error(render, truth_cam, refine=refine, pulse_s=pulse_s, fps=fps,
                          known_latency_s=KNOWN_LATENCY_S.get(effect, 0.0), known_readout_s=readout,
                          occluded=OCCLUDED.get(effect, set()), filter_stamps=new,
                          out_of_plane=OUT_OF_PLANE.get(effect, {}),
                          method="plane_tilt" if new and effect in OUT_OF_PLANE else "plane")


def pipeline_error(render: dict, truth_cam: dict, *, refine: str = "edges", pulse_s: float = 2.0,
                   fps: float = 100.0, known_latency_s: float = 0.0, known_readout_s: float = 0.0,
                   occluded: set[int] | frozenset[int] = frozenset(), seed: int = 0,
                   filter_stamps: bool = True, out_of_plane: dict | None = None,
                   method: str | None = None) -> tuple[float, float, float]:
    """errors() of the tag pipeline on SimCamera frames of detection._bed (holds, then a 0.28 m
    cosine stroke in pulse_s): render / truth_cam are [sim.camera] / [sim.truth.camera] keys (the
    hidden truths); known_latency_s / known_readout_s what the rig file tells the pipeline;
    filter_stamps: the reader's frame-stamp filter (else the camera's raw stamps); out_of_plane: the
    [sim.truth.out_of_plane] keys; method: the estimator's (None: its default)."""
    from drivers.rigconfig import CameraConfig
    from drivers.sim.camera import CameraFaults, SimCamera
    from drivers.sim.clock import SimClock
    from shakebot_tui.benchmarks.detection import _bed
    from shakebot_tui.perception.displacement import DisplacementEstimator
    from shakebot_tui.perception.intrinsics import CameraIntrinsics
    from shakebot_tui.perception.stamps import filter_for, regularised
    from shakebot_tui.perception.tags import TagTracker

    clock = SimClock()
    bed = _bed(pulse_s)
    sim = {"seed": seed, "camera": {"max_queue": 10_000, **render},
           "truth": {"camera": dict(truth_cam), "out_of_plane": dict(out_of_plane or {})}}
    cam = SimCamera(clock, bed, CameraConfig(fps=fps), sim, CameraFaults(occluded=set(occluded)))
    clock.advance_to(0.4 + pulse_s)
    frames = cam.read()
    tr = cam.truth
    intr = CameraIntrinsics(K=tr.K, dist=tr.dist, width=tr.width, height=tr.height)
    flt = filter_for(cam.fps, enabled=filter_stamps)
    stamps = np.array([regularised(flt, f.t, f.index) for f in frames])   # as PerceptionReader stamps them
    tracker = TagTracker(cam.cfg.tag_ids, refine=refine, intrinsics=intr)
    dets = [tracker.detect(f.image, float(s)) for f, s in zip(frames, stamps)]
    t = stamps - known_latency_s
    est = DisplacementEstimator(intr, cam.cfg.tag_size_m, rolling_shutter_s=known_readout_s)
    if method is not None:
        est.method = method
    est.set_reference([det for det, s in zip(dets, stamps) if s < 0.09][:8])   # the bed still until 0.1 s
    meas = [est.measure(det, float(s)) for det, s in zip(dets, stamps)]
    d = np.array([m[0] if m is not None else np.nan for m in meas])
    return errors(d, t, bed, tr.latency_s - known_latency_s)


def errors(d: np.ndarray, t: np.ndarray, bed, latency_s: float) -> tuple[float, float, float]:
    """(RMS, max, RMS after the best constant time shift), m, of the raw displacements d at frame
    stamps t against the true bed. sigma is fitted on the held positions (the bed still, as in the
    calibration: frames whose scene instant t - latency lies in a hold) as detection.HOLD defines."""
    from shakebot_tui.benchmarks.detection import HOLD

    seen = t - latency_s
    hold = [(seen >= 0.115 + 0.05 * k) & (seen < 0.145 + 0.05 * k) for k in range(len(HOLD))]
    ref = float(bed(np.array([0.0]))[0])
    used = [k for k, h in enumerate(hold) if np.isfinite(d[h]).any()]   # raw burst stamps can skip one
    dm = np.array([np.nanmean(d[hold[k]]) for k in used])
    Dm = np.array([HOLD[k] - ref for k in used])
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
        acc = {name: (accuracy(name, fps=fps), accuracy(name, fps=fps, refine="subpix")) for name in EFFECTS}
    out = []
    for name, ((rms, mx, aligned), (old_rms, old_max, _)) in acc.items():
        ok = rms <= 1e-4 and mx <= 3e-4
        note = (f"max {mx * 1e3:.3f} mm (before: RMS {old_rms * 1e3:.3f}, max {old_max * 1e3:.3f}); "
                f"{'meets' if ok else 'misses'} the targets RMS <= 0.1 mm, max <= 0.3 mm; RMS {aligned * 1e3:.3f} mm "
                f"after the best constant time shift; 0.28 m cosine stroke in 2.0 s at {fps:.0f} fps, true intrinsics")
        out.append(BenchResult(f"realism.{name}_rms_mm", rms * 1e3, "mm", "cornerSubPix, global shutter, raw stamps",
                               old_rms * 1e3, old_rms / rms if rms > 0 else None, note))
    return out
