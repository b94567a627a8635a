"""Calibration on the simulated rig against its hidden truths (random per test, not the defaults):
step size, sigma and gamma within 0.2 %, the planner landing a 0.2 m move within 0.5 mm, and the
bad paths (switch that never triggers, stuck switch, no tags, too few samples) -> clear error,
nothing written."""

from __future__ import annotations

import copy
import tomllib
from dataclasses import replace

import numpy as np
import pytest

from drivers.base import Inputs
from drivers.rigconfig import DEFAULT_RIG, parse_rig
from drivers.sim.camera_model import camera_truth
from drivers.sim.build import build_sim_rig
from shakebot_tui.calibration.errors import CalibrationError, HomingError
from shakebot_tui.calibration.gamma import calibrate_gamma
from shakebot_tui.calibration.homing import home, measure_travel
from shakebot_tui.calibration.moves import move_to, run_trajectory, settle
from shakebot_tui.calibration.procedures import CalibrationSettings, run_calibration
from shakebot_tui.calibration.record import record_paths
from shakebot_tui.calibration.sigma import calibrate_sigma
from shakebot_tui.motion.pulses import point_to_point
from shakebot_tui.perception.intrinsics import CameraIntrinsics

with open(DEFAULT_RIG, "rb") as _fh:
    BASE = tomllib.load(_fh)


def make_cfg(seed: int, *, truth: dict | None = None, camera_truth_: dict | None = None,
             camera: dict | None = None, faults: dict | None = None, name: str = "Sim cal test"):
    """The shipped sim rig with random hidden truths (seeded) plus explicit overrides."""
    rng = np.random.default_rng(seed)
    data = copy.deepcopy(BASE)
    data["name"] = name
    sim = data.setdefault("sim", {})
    sim["realtime"] = False
    sim["seed"] = seed
    sim["start_position_m"] = float(rng.uniform(0.03, 0.3))
    t = sim.setdefault("truth", {})
    t["belt_factor"] = float(rng.uniform(0.97, 1.03))
    t["backlash_m"] = float(rng.uniform(0.0, 8e-5))
    t["switch_hysteresis_m"] = float(rng.uniform(2e-4, 1e-3))
    t.update(truth or {})
    ct = t.setdefault("camera", {})
    ct["tag_size_m"] = float(rng.uniform(0.0490, 0.0512))
    ct.update(camera_truth_ or {})
    data["accelerometer"]["enabled"] = False   # not used by calibration: keeps the tests fast
    data["camera"]["fps"] = 30.0                # fewer frames to render while the bed settles
    if camera:
        data["camera"].update(camera)
    if faults:
        sim["faults"] = faults
    return parse_rig(data, f"<test seed {seed}>")


def true_intrinsics(cfg) -> CameraIntrinsics:
    tr = camera_truth(cfg.camera, cfg.sim)
    return CameraIntrinsics(K=tr.K, dist=tr.dist, width=tr.width, height=tr.height)


def pipeline_sigma(world, res) -> float:
    """Independent truth of sigma for the tag pipeline: true bed displacement (world.true_position
    at the reading times) regressed on the raw tag displacement (the detector's sub-pixel bias is
    part of the scale that sigma calibrates)."""
    x = world.true_position(np.asarray(res.times_s)) - world.true_position(res.ref_time_s)
    r = res.tag_disp_m
    A = np.column_stack([r, np.ones_like(r)])
    return float(np.linalg.lstsq(A, x, rcond=None)[0][0])


@pytest.mark.parametrize("seed", [11, 12, 13])
def test_step_size_recovered(seed):
    cfg = make_cfg(seed, truth={"right_switch_offset_m": float(np.random.default_rng(seed).uniform(-0.004, 0.004))})
    rig = build_sim_rig(cfg, realtime=False)
    w = rig.sim
    # the operator measured the switch-to-switch distance by hand: the true one
    res = measure_travel(rig, travel_m=w.true_travel_m, speed_mps=0.08)
    assert abs(res.step_m / w.true_step_m - 1) < 0.002, (res.step_m, w.true_step_m)
    assert res.fit().rms_m < 2e-4
    # homed: once the bed has settled, the step count (at the true step) is the true bed position
    settle(rig, 0.3)
    x_true = float(w.true_position(rig.clock.now()))
    assert abs(rig.steps.position_steps() * w.true_step_m - x_true) < 3e-4
    rig.close()


@pytest.mark.parametrize("seed", [21, 22])
def test_sigma_recovered(seed):
    cfg = make_cfg(seed)
    rig = build_sim_rig(cfg, realtime=False)
    w = rig.sim
    res = calibrate_sigma(rig, step_m=w.true_step_m, samples=6, intrinsics=true_intrinsics(cfg), seed=seed,
                          frames=3)
    truth = pipeline_sigma(w, res)
    assert abs(res.sigma / truth - 1) < 0.002, (res.sigma, truth)
    # and the hidden printed-tag scale, within the detector's sub-pixel corner bias (< 0.6 %)
    ratio = camera_truth(cfg.camera, cfg.sim).tag_size_m / cfg.camera.tag_size_m
    assert abs(res.sigma / ratio - 1) < 0.006, (res.sigma, ratio)
    assert res.samples == 6 and res.rms_m < 1e-4
    rig.close()


def test_sigma_recovers_the_printed_tag_scale_with_apriltag_corners():
    """With AprilTag's edge refinement (no sub-pixel corner bias) sigma is the hidden printed tag
    size over the nominal one, within 0.2 %: an independent truth, not shared with the readings."""
    cfg = make_cfg(51)
    rig = build_sim_rig(cfg, realtime=False)
    res = calibrate_sigma(rig, step_m=rig.sim.true_step_m, samples=6, intrinsics=true_intrinsics(cfg), seed=51,
                          frames=2, refine="apriltag")
    ratio = camera_truth(cfg.camera, cfg.sim).tag_size_m / cfg.camera.tag_size_m
    assert abs(res.sigma / ratio - 1) < 0.002, (res.sigma, ratio)
    rig.close()


@pytest.mark.parametrize("seed", [31, 32])
def test_gamma_recovered_and_planner_lands_a_0p2_m_move(seed):
    """With a deliberately mis-set step size (the nominal one; the belt factor is hidden), gamma
    must be assumed / true step so that commanded = gamma x desired lands the desired move."""
    cfg = make_cfg(seed)
    rig = build_sim_rig(cfg, realtime=False)
    w = rig.sim
    intr = true_intrinsics(cfg)
    sig = calibrate_sigma(rig, step_m=w.true_step_m, samples=6, intrinsics=intr, seed=seed, frames=3)
    assumed = cfg.mechanics.step_m
    g = calibrate_gamma(rig, step_m=assumed, sigma=sig.sigma, samples=6, intrinsics=intr, seed=seed,
                        home_first=False, frames=3)
    truth = assumed / w.true_step_m
    assert abs(g.gamma / truth - 1) < 0.002, (g.gamma, truth)
    # the planner (stepgen with gamma) lands a 0.2 m move within 0.5 mm of the true position
    move_to(rig, 0.05 / g.gamma, assumed)
    settle(rig, 0.3)
    x0 = float(w.true_position(rig.clock.now()))
    run_trajectory(rig, point_to_point(0.2, 0.3, 3.0), assumed, gamma=g.gamma)
    settle(rig, 0.3)
    moved = float(w.true_position(rig.clock.now())) - x0
    assert abs(moved - 0.2) < 0.5e-3, moved
    # without gamma the same move misses by the belt factor (the test can fail)
    assert abs(0.2 / truth - 0.2) > 0.5e-3 or abs(truth - 1) < 0.0025
    rig.close()


class _DeadSwitch(Inputs):
    """Test double: the sim's inputs with one limit switch that never triggers (broken wire)."""

    def __init__(self, inner, name):
        self.inner, self.name = inner, name

    def state(self):
        from dataclasses import replace

        return replace(self.inner.state(), **{self.name: False})

    def add_callback(self, callback):
        self.inner.add_callback(callback)

    def remove_callback(self, callback):
        self.inner.remove_callback(callback)


def test_switch_that_never_triggers_is_a_clear_error(tmp_path):
    cfg = make_cfg(41)
    rig = build_sim_rig(cfg, realtime=False)
    rig.inputs = _DeadSwitch(rig.inputs, "left_limit")
    with pytest.raises(HomingError, match="left limit switch|hard end stop"):
        run_calibration(rig, "steps", data_dir=tmp_path, settings=CalibrationSettings(homing_speed_mps=0.08))
    assert record_paths(tmp_path, cfg.name) == []
    assert rig.steps.queued_until() <= rig.clock.now()


def test_stuck_switch_is_a_clear_error(tmp_path):
    cfg = make_cfg(42, faults={"left_limit_at_s": 0.0})
    rig = build_sim_rig(cfg, realtime=False)
    with pytest.raises(HomingError, match="stuck"):
        home(rig)
    assert record_paths(tmp_path, cfg.name) == []


def test_camera_that_sees_no_tags(tmp_path):
    cfg = make_cfg(43, camera={"tag_ids": [0]}, faults={"occluded_tag": 0})
    rig = build_sim_rig(cfg, realtime=False)
    with pytest.raises(CalibrationError, match="sees none of the bed's tags"):
        run_calibration(rig, "sigma", data_dir=tmp_path, settings=CalibrationSettings(samples=6, allow_nominal=True))
    assert record_paths(tmp_path, cfg.name) == []


def test_too_few_samples(tmp_path):
    cfg = make_cfg(44)
    rig = build_sim_rig(cfg, realtime=False)
    t0 = rig.clock.now()
    with pytest.raises(CalibrationError, match="at least 6"):
        run_calibration(rig, "sigma", data_dir=tmp_path, settings=CalibrationSettings(samples=3, allow_nominal=True))
    with pytest.raises(CalibrationError, match="at least 5"):
        run_calibration(rig, "gamma", data_dir=tmp_path, settings=CalibrationSettings(samples=3, allow_nominal=True))
    assert rig.clock.now() == t0  # refused before anything moved
    assert record_paths(tmp_path, cfg.name) == []


def test_partial_calibrations_chain_through_saved_records(tmp_path):
    """intrinsics, steps, then sigma alone: each record carries the earlier values over (based_on)."""
    cfg = make_cfg(45)
    rig = build_sim_rig(cfg, realtime=False)
    w = rig.sim
    st = CalibrationSettings(samples=6, frames=3, views=9, homing_speed_mps=0.08)
    # sigma on nominal intrinsics (distortion unmodelled) is refused, and says why
    with pytest.raises(CalibrationError, match="intrinsics are nominal"):
        run_calibration(rig, "sigma", data_dir=tmp_path, settings=replace(st, allow_nominal=True))
    first = run_calibration(rig, "intrinsics", data_dir=tmp_path, settings=st)
    second = run_calibration(rig, "steps", data_dir=tmp_path, settings=st)
    assert abs(second.record.step_m / w.true_step_m - 1) < 0.002
    third = run_calibration(rig, "sigma", data_dir=tmp_path, settings=st)
    rec = third.record
    assert rec.step_m == second.record.step_m and rec.based_on == second.record.id
    assert rec.intrinsics == first.record.intrinsics
    assert rec.measured == ("step_m", "sigma", "intrinsics") and rec.sigma == third.sigma.sigma
    assert record_paths(tmp_path, cfg.name) == [first.record.path, second.record.path, rec.path]


def _spin(seconds: float) -> None:
    import time

    end = time.monotonic() + seconds
    while time.monotonic() < end:
        pass


def test_sigma_on_the_real_time_sim_under_load():
    """Issue 13 item 14: sigma on the REAL-TIME sim with the machine busy (two processes spinning
    beside it, on top of the suite running in parallel). Every sample survives (a reading whose
    frames disagree is retaken, frames stamped before the bed was still are dropped) and sigma is
    the independent truth of the pipeline."""
    import multiprocessing as mp

    cfg = make_cfg(61)
    rig = build_sim_rig(cfg, realtime=True)
    hogs = [mp.get_context("spawn").Process(target=_spin, args=(120.0,), daemon=True) for _ in range(2)]
    for h in hogs:
        h.start()
    try:
        w = rig.sim
        res = calibrate_sigma(rig, step_m=w.true_step_m, samples=6, intrinsics=true_intrinsics(cfg), seed=61,
                              frames=3)
    finally:
        for h in hogs:
            h.terminate()
        rig.close()
    assert res.samples == 6 and res.rejected == 0, (res.residuals_m, res.kept)
    assert abs(res.sigma / pipeline_sigma(w, res) - 1) < 0.002
