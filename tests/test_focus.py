"""Issue 16 item 2 (measured part): the detector's corner bias against the simulator's true corners
as the blur varies, the edge blur the console measures, recorded at calibration, and the warning
when a trial's focus differs from the calibration's."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drivers.clock import ManualClock
from drivers.rigconfig import CameraConfig
from drivers.sim.camera import CameraFaults, SimCamera
from shakebot_tui.benchmarks.corners import radial_bias
from shakebot_tui.perception.sharpness import SUBPIX_BIAS_PER_BLUR, Focus, edge_blur_px
from shakebot_tui.perception.tags import TagTracker


def _frame(blur_px: float, noise: float = 2.0, x: float = 0.2):
    clock = ManualClock()
    cam = SimCamera(clock, lambda t: np.full_like(np.asarray(t, float), x), CameraConfig(),
                    {"camera": {"noise_std": noise, "blur_px": blur_px}}, CameraFaults())
    clock.t = 0.011
    f = cam.read()[-1]
    return f.image, TagTracker(cam.cfg.tag_ids).detect(f.image, f.t)


@pytest.mark.parametrize("blur", [0.45, 0.8, 1.25, 1.7])
def test_edge_blur_follows_the_hidden_blur(blur):
    """The measured edge sigma is the hidden lens blur combined with the renderer's fixed pixel
    footprint (~0.63 px): hypot(blur, 0.63) within 7 %."""
    img, tags = _frame(blur)
    b = edge_blur_px(img, tags)
    assert b is not None and abs(b / math.hypot(blur, 0.63) - 1) < 0.07, (b, blur)


def test_subpix_corner_bias_grows_with_blur_and_apriltag_has_none():
    s7, m7, side = radial_bias(0.7, "subpix", (0.2,))
    s12, m12, _ = radial_bias(1.2, "subpix", (0.2,))
    a7 = radial_bias(0.7, "apriltag", (0.2,))[0]
    a12 = radial_bias(1.2, "apriltag", (0.2,))[0]
    assert -0.45 < s12 < s7 < -0.15                 # inside the true square, more so when blurred
    assert abs(a7) < 0.05 and abs(a12) < 0.05
    # the constant the focus warning uses is the measured slope per px of measured edge blur
    slope = (s7 - s12) / (m12 - m7)
    assert abs(slope / SUBPIX_BIAS_PER_BLUR - 1) < 0.25, slope
    # so a sigma calibrated at 0.7 px is ~0.2 % off at 1.2 px, which is worth a warning
    shift = Focus(m7, side).scale_shift(Focus(m12, side))
    assert 0.0015 < abs(shift) < 0.003
    assert Focus(m7, side).warning(Focus(m12, side)) is not None
    assert Focus(m7, side).warning(Focus(m7 + 0.05, side)) is None


@pytest.mark.parametrize("seed,blur", [(111, 0.6), (112, 1.1)])
def test_sigma_records_the_focus_and_a_trial_at_another_focus_warns(tmp_path, seed, blur):
    """Sigma is calibrated at a hidden blur (varied); its record keeps the measured edge blur. A
    trial whose camera is 0.5 px blurrier (focus drifted) warns; one at the same focus does not."""
    from drivers.sim.build import build_sim_rig
    from shakebot_tui.calibration.record import CalibrationRecord
    from shakebot_tui.calibration.sigma import calibrate_sigma
    from shakebot_tui.engine.trial_run import focus_warning
    from test_calibration_sim import make_cfg, true_intrinsics

    rig = build_sim_rig(_with_blur(make_cfg(seed), blur), realtime=False)
    res = calibrate_sigma(rig, step_m=rig.sim.true_step_m, samples=6, intrinsics=true_intrinsics(rig.config),
                          seed=seed, frames=2)
    rig.close()
    inputs = res.fit().inputs
    assert abs(inputs["blur_px"] / math.hypot(blur, 0.63) - 1) < 0.07, inputs["blur_px"]
    assert inputs["tag_side_px"] > 50
    rec = CalibrationRecord.nominal_for(rig.config).updated(sigma=res.fit())
    same = Focus(*_focus_at(blur))
    drifted = Focus(*_focus_at(blur + 0.5))
    assert focus_warning(rec, same) is None
    w = focus_warning(rec, drifted)
    assert w is not None and "focus changed" in w and "recalibrate sigma" in w


def _focus_at(blur):
    from shakebot_tui.perception.sharpness import focus_of

    img, tags = _frame(blur)
    f = focus_of(img, tags)
    assert f is not None
    return f.blur_px, f.side_px


def _with_blur(cfg, blur):
    from dataclasses import replace

    sim = dict(cfg.sim)
    sim["camera"] = {**dict(sim.get("camera", {}) or {}), "blur_px": blur}
    return replace(cfg, sim=sim)


def test_the_engine_warns_when_a_trials_focus_differs_from_the_calibrations(tmp_path):
    """End to end: sigma recorded at a 0.6 px blur, the camera now at 1.2 px: the trial completes and
    the engine's messages carry the focus warning."""
    import tomllib

    from drivers.rig import build_rig
    from drivers.rigconfig import DEFAULT_RIG, parse_rig
    from shakebot_tui.calibration.record import CalibrationRecord, Fit
    from shakebot_tui.engine.api import Engine, Home, Message, MotionRequest, RunTrial, TrialCompleted

    b0, side = _focus_at(0.6)
    with open(DEFAULT_RIG, "rb") as fh:
        data = tomllib.load(fh)
    data["sim"]["start_position_m"] = 0.03
    data["sim"]["camera"]["blur_px"] = 1.2
    cfg = parse_rig(data, DEFAULT_RIG)
    fit = Fit(value=1.006, residuals=(1e-5,) * 6, samples=6, tolerance_m=5e-4,
              inputs={"blur_px": b0, "tag_side_px": side})
    rec = CalibrationRecord.nominal_for(cfg).updated(sigma=fit)
    rig = build_rig(cfg, realtime=False)
    eng = Engine(rig, data_dir=tmp_path, session_name="focus", use_camera=True, calibration=rec)
    eng.start()
    try:
        eng.submit(Home())
        assert eng.wait_idle(60)
        eng.submit(RunTrial(MotionRequest("pulse", pga_g=0.2, pgv_pga_s=0.05), accept_nominal=True))
        assert eng.wait_idle(180)
        evs = eng.poll_events()
    finally:
        eng.shutdown()
        rig.close()
    assert [e for e in evs if isinstance(e, TrialCompleted)][0].row["outcome"] == "completed"
    warns = [e.text for e in evs if isinstance(e, Message) and "focus changed" in e.text]
    assert len(warns) == 1, [e for e in evs if isinstance(e, Message)]


def test_the_reader_measures_the_focus_after_the_motion_not_while_it_tracks(monkeypatch):
    """The reference's edge blur (~40 ms of CPU here, ~0.2 s on a Pi 4) is not measured on the
    live path: processing the frames calls focus_of never; the first read of reader.focus calls
    it once, on the reference frame, and gives the blur the camera renders."""
    from types import SimpleNamespace

    from drivers.rigconfig import CameraConfig
    from drivers.sim.camera_model import CameraRender, camera_truth
    from shakebot_tui.benchmarks.cpu import _make_inputs
    from shakebot_tui.perception import reader as reader_mod
    from shakebot_tui.perception.intrinsics import CameraIntrinsics

    calls = []
    real = reader_mod.focus_of
    monkeypatch.setattr(reader_mod, "focus_of", lambda *a: calls.append(1) or real(*a))
    inp = _make_inputs(0.4, 0.08)
    cfg = CameraConfig(fps=100.0)
    tr = camera_truth(cfg, {})
    intr = CameraIntrinsics(K=tr.K, dist=tr.dist, width=tr.width, height=tr.height)
    rd = reader_mod.PerceptionReader(SimpleNamespace(), intr, cfg.tag_size_m, cfg.tag_ids, budget=None)
    assert len(list(rd.process(inp.frames))) > 20 and rd.estimator.ready
    assert calls == []
    f = rd.focus
    assert calls == [1] and f is not None
    blur = CameraRender().blur_px   # the bench's frames use the default render
    assert abs(f.blur_px / math.hypot(blur, 0.63) - 1) < 0.1, (f, blur)   # as sigma's test
    assert rd.focus is f and calls == [1]
