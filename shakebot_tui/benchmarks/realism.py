"""Perception under the simulator's realism effects (issue 16 item 3, in part): displacement RMS /
max of today's pipeline (ROI tracker, cornerSubPix corners, the in-plane solve, sigma fitted on held
positions) against the true bed at each frame's stamp, on the clean simulator (the baseline, same
run) and with each effect alone and all together:

- motion blur: exposure_s = 10 ms (0.5 m/s smears 5 mm across the exposure)
- rolling shutter: 10 ms read-out top to bottom
- timestamp jitter: 1 ms standard deviation of the host's frame stamps
- USB bursts: frames arrive 4 at a time, each stamped at the arrival of its burst's last frame (the
  first of a burst 3 periods late)
- camera latency: the frame shows the bed 40 ms before its stamp (today's default sim: 6 ms), with
  the rig file's camera.latency_s = 0 and, in "latency_40ms_known", = 0.04 s (the reader subtracts it)

The stamps go through the frame-stamp filter exactly as PerceptionReader applies it
(perception.stamps.filter_for / regularised); each row's note also gives what the raw stamps give.
The intrinsics are the true ones (so only the effect differs between rows); targets RMS <= 0.1 mm,
max <= 0.3 mm. The effects are opt-in in the sim ([sim.camera] exposure_s, rolling_shutter_s,
timestamp_jitter_s, usb_burst_frames, [sim.truth.camera] latency_s) until the pipeline meets the
targets under them.
"""

from __future__ import annotations

import numpy as np

from typing import NamedTuple

from shakebot_tui.benchmarks import BenchResult, one_cv_thread

EFFECTS: dict[str, tuple[dict, dict]] = {     # name -> ([sim.camera] keys, [sim.truth.camera] keys)
    "clean": ({}, {"latency_s": 0.0}),
    "motion_blur": ({"exposure_s": 0.01}, {"latency_s": 0.0}),
    "rolling_shutter": ({"rolling_shutter_s": 0.01}, {"latency_s": 0.0}),
    "timestamp_jitter": ({"timestamp_jitter_s": 0.001}, {"latency_s": 0.0}),
    "usb_bursts": ({"usb_burst_frames": 4}, {"latency_s": 0.0}),
    "latency_40ms": ({}, {"latency_s": 0.04}),
    "latency_40ms_known": ({}, {"latency_s": 0.04}),
    "all": ({"exposure_s": 0.01, "rolling_shutter_s": 0.01, "timestamp_jitter_s": 0.001, "usb_burst_frames": 4},
            {"latency_s": 0.04}),
}

KNOWN_LATENCY_S = {"latency_40ms_known": 0.04}   # the rig file's camera.latency_s (the reader subtracts it)


class Accuracy(NamedTuple):
    """Displacement errors, m: RMS, max and RMS after the best constant time shift with the stamps
    as the reader makes them (filtered), and RMS / max with the camera's raw stamps."""

    rms: float
    max: float
    aligned: float
    raw_rms: float
    raw_max: float


def accuracy(effect: str, *, pulse_s: float = 2.0, fps: float = 100.0) -> Accuracy:
    """The displacement errors of today's pipeline under one EFFECTS entry."""
    from drivers.rigconfig import CameraConfig
    from drivers.sim.camera import CameraFaults, SimCamera
    from drivers.sim.clock import SimClock
    from shakebot_tui.benchmarks.detection import _bed
    from shakebot_tui.perception.displacement import DisplacementEstimator
    from shakebot_tui.perception.intrinsics import CameraIntrinsics
    from shakebot_tui.perception.stamps import filter_for, regularised
    from shakebot_tui.perception.tags import TagTracker

    render, truth_cam = EFFECTS[effect]
    clock = SimClock()
    bed = _bed(pulse_s)
    sim = {"camera": {"max_queue": 10_000, **render}, "truth": {"camera": dict(truth_cam)}}
    cam = SimCamera(clock, bed, CameraConfig(fps=fps), sim, CameraFaults())
    clock.advance_to(0.4 + pulse_s)
    frames = cam.read()
    known = KNOWN_LATENCY_S.get(effect, 0.0)
    flt = filter_for(cam.fps)
    stamps = np.array([regularised(flt, f.t, f.index) for f in frames])   # as PerceptionReader stamps them
    tracker = TagTracker(cam.cfg.tag_ids)
    dets = [tracker.detect(f.image, float(s)) for f, s in zip(frames, stamps)]
    t, t_raw = stamps - known, np.array([f.t for f in frames]) - known
    tr = cam.truth
    intr = CameraIntrinsics(K=tr.K, dist=tr.dist, width=tr.width, height=tr.height)
    est = DisplacementEstimator(intr, cam.cfg.tag_size_m)
    est.set_reference(dets[:8])
    meas = [est.measure(det) for det in dets]
    d = np.array([m[0] if m is not None else np.nan for m in meas])
    rms, mx, aligned = errors(d, t, bed, tr.latency_s - known)
    raw_rms, raw_max, _ = errors(d, t_raw, bed, tr.latency_s - known)
    return Accuracy(rms, mx, aligned, raw_rms, raw_max)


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
        acc = {name: accuracy(name, fps=fps) for name in EFFECTS}
    clean_rms, clean_max = acc["clean"].rms, acc["clean"].max
    out = []
    for name, (rms, mx, aligned, raw_rms, raw_max) in acc.items():
        ok = rms <= 1e-4 and mx <= 3e-4
        verdict = f"{'meets' if ok else 'misses'} the targets RMS <= 0.1 mm, max <= 0.3 mm"
        if name == "clean":
            note = f"the easy simulator (no blur, global shutter, exact stamps, no latency); max {mx * 1e3:.3f} mm"
        else:
            note = f"max {mx * 1e3:.3f} mm (clean {clean_max * 1e3:.3f}); {verdict}"
        note += (f"; RMS {aligned * 1e3:.3f} mm after the best constant time shift (what a known latency "
                 f"removes); raw camera stamps (no stamp filter): RMS {raw_rms * 1e3:.3f} mm, max "
                 f"{raw_max * 1e3:.3f} mm; 0.28 m cosine stroke in 2.0 s at {fps:.0f} fps, true intrinsics")
        out.append(BenchResult(f"realism.{name}_rms_mm", rms * 1e3, "mm", "clean simulator, same pipeline",
                               clean_rms * 1e3, clean_rms / rms if rms > 0 else None, note))
    return out
