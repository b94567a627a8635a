"""Simulator speed: the fast (virtual) clock running a trial through the whole simulated rig —
steps streamed with a bounded lookahead into SimStepOutput, the plant, the HWT905 byte stream at
200 Hz parsed by the real driver, and the camera rendering 1280x1024 frames at 100 fps — as a
ratio of simulated time to wall time (> 1: faster than real time), with and without the camera."""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from drivers.rigconfig import AccelerometerConfig, CameraConfig, RigConfig, load_rig
from drivers.sim.build import build_sim_rig
from shakebot_tui.benchmarks import BenchResult
from shakebot_tui.motion.pulses import cosine_pulse
from shakebot_tui.motion.stepgen import generate_steps

LOOKAHEAD_S = 0.3   # steps queued ahead of the clock, like the engine
CHUNK_S = 0.05      # streaming period, s of rig time


def _trial_steps(duration_s: float, step_m: float, t0: float) -> tuple[np.ndarray, np.ndarray]:
    """Cosine pulses (0.3 g, PGV/PGA 0.15 s: 0.94 s, 13 cm, 0.44 m/s) back to back with 0.1 s
    of rest, filling duration_s (at least one pulse)."""
    pulse = cosine_pulse(0.3, 0.15)
    period = pulse.duration_s + 0.1
    ts, ds = [], []
    k = 0
    while k == 0 or (k + 1) * period <= duration_s + 1e-9:
        s = generate_steps(pulse, step_m, t0=t0 + k * period)
        ts.append(s.times_s)
        ds.append(s.dirs)
        k += 1
    return np.concatenate(ts), np.concatenate(ds)


def _config(camera: bool) -> RigConfig:
    cfg = load_rig()
    cam = dataclasses.replace(cfg.camera, enabled=camera, width=1280, height=1024, fps=100.0) \
        if isinstance(cfg.camera, CameraConfig) else cfg.camera
    acc = dataclasses.replace(cfg.accelerometer, enabled=True, baud=115200, rate_hz=200.0) \
        if isinstance(cfg.accelerometer, AccelerometerConfig) else cfg.accelerometer
    return dataclasses.replace(cfg, camera=cam, accelerometer=acc)


def run_trial(duration_s: float, camera: bool) -> dict:
    """Run one fast-clock trial; returns wall time and what the sensors delivered."""
    rig = build_sim_rig(_config(camera), realtime=False)
    try:
        clock = rig.clock
        t0 = clock.now() + 0.05
        times, dirs = _trial_steps(duration_s, rig.config.mechanics.step_m, t0)
        n_acc = n_frames = 0
        i = 0
        wall0 = time.perf_counter()
        t_end = t0 + duration_s
        while clock.now() < t_end:
            j = int(np.searchsorted(times, clock.now() + LOOKAHEAD_S, side="right"))
            if j > i:
                rig.steps.queue(times[i:j], dirs[i:j])
                i = j
            clock.sleep(CHUNK_S)
            n_acc += len(rig.accel.read()) if rig.accel is not None else 0
            if rig.camera is not None:
                n_frames += len(rig.camera.read())
        wall = time.perf_counter() - wall0
        sim_s = clock.now() - (t0 - 0.05)
        return {"wall_s": wall, "sim_s": sim_s, "accel_samples": n_acc, "frames": n_frames,
                "steps": int(rig.steps.steps_emitted()), "underruns": rig.steps.underruns()}
    finally:
        rig.close()


def run(quick: bool = False) -> list[BenchResult]:
    duration = 2.0 if quick else 10.0
    out = []
    for camera in (True, False):
        r = run_trial(duration, camera)
        ratio = r["sim_s"] / r["wall_s"]
        label = "with_camera" if camera else "no_camera"
        what = "camera 100 fps 1280x1024 + " if camera else ""
        out.append(BenchResult(
            f"sim.fast_clock_{label}", ratio, "x real time", "real time", 1.0, ratio,
            f"{duration:g} s trial, {what}HWT905 200 Hz: {r['wall_s']:.2f} s wall, {r['steps']} steps, "
            f"{r['accel_samples']} accel samples" + (f", {r['frames']} frames" if camera else "")))
    return out
