"""Issue 16 item 1: the switch distance is cross-checked by the camera, and the switch-to-switch
count has its trip leads (lag, backlash) removed. Hidden truths vary: the sim's true right trip
point differs from the rig file's travel_between_switches_m by several amounts."""

from __future__ import annotations

import numpy as np
import pytest

from drivers.sim.build import build_sim_rig
from shakebot_tui.calibration.crosscheck import camera_travel
from shakebot_tui.calibration.homing import measure_travel
from shakebot_tui.calibration.procedures import CalibrationSettings, run_calibration
from shakebot_tui.calibration.record import CalibrationRecord, IntrinsicsFit, load_latest
from shakebot_tui.calibration.switch_trips import SwitchTrip, TravelCheck, corrected_counts
from test_calibration_sim import make_cfg, true_intrinsics


def test_trip_correction_is_the_analytic_lead():
    """A switch at 1000.0 steps, lag 5 ms, dead band 2 steps: the fast (0.05 m/s) and slow (5 mm/s)
    counts carry d (tau v + b/2) / step; the correction gives 1000 and the lag back."""
    step, tau, b = 80e-6, 0.005, 160e-6
    def trip(d, x):
        return SwitchTrip(d, x + d * (tau * 0.05 + b / 2) / step, x + d * (tau * 0.005 + b / 2) / step, 0.05, 0.005)
    trips = [trip(-1, 0.0), trip(+1, 4800.0), trip(-1, 0.0)]
    assert trips[1].lag_s(step) == pytest.approx(tau)
    counts, lag = corrected_counts(trips, step, b)
    assert lag == pytest.approx(tau) and counts == pytest.approx((4800.0, 4800.0))
    raw = trips[1].slow_pos - trips[0].slow_pos
    assert raw - 4800.0 == pytest.approx((2 * tau * 0.005 + b) / step)   # what the old count carried


@pytest.mark.parametrize("seed", [81, 82, 83])
def test_step_count_matches_the_sims_truth(seed):
    """The corrected count is the true switch distance over the true step within 0.2 step (it was
    0.7-2 steps high at the 5 mm/s final approach); without the backlash it is high by b/step."""
    rng = np.random.default_rng(seed)
    cfg = make_cfg(seed, truth={"right_switch_offset_m": float(rng.uniform(-0.003, 0.003)),
                                "backlash_m": float(rng.uniform(1e-5, 9e-5)),
                                "driver_lag_s": float(rng.uniform(0.002, 0.008)),
                                "input_latency_s": float(rng.uniform(0.0, 8e-4))})
    rig = build_sim_rig(cfg, realtime=False)
    w = rig.sim
    ideal = w.true_travel_m / w.true_step_m
    b = w.truth.backlash_m
    res = measure_travel(rig, travel_m=w.true_travel_m, speed_mps=0.08, backlash_m=b)
    assert np.all(np.abs(np.array(res.corrected) - ideal) < 0.2), (res.corrected, ideal)
    assert abs(res.step_m / w.true_step_m - 1) < 5e-5
    # the lag removed is the hidden driver lag + input latency (+ under 1.5 ms of belt response)
    hidden = w.truth.driver_lag_s + w.truth.input_latency_s
    assert 0.0 <= res.lag_s - hidden < 1.5e-3, (res.lag_s, hidden)
    plain = measure_travel(rig, travel_m=w.true_travel_m, speed_mps=0.08)
    assert abs(plain.steps - ideal - b / w.true_step_m) < 0.2
    rig.close()


@pytest.mark.parametrize("seed,offset_m", [(91, 0.0012), (92, -0.0012), (93, 0.0015), (94, 0.0), (95, 0.0002),
                                           (96, -0.0003)])
def test_camera_cross_checks_the_switch_distance(seed, offset_m):
    """The camera (true intrinsics, a correctly printed tag) measures the TRUE switch distance within
    0.1 %; beyond 0.2 % from the rig file it warns and names what to measure."""
    cfg = make_cfg(seed, truth={"right_switch_offset_m": offset_m}, camera_truth_={"tag_size_m": 0.05})
    rig = build_sim_rig(cfg, realtime=False)
    w = rig.sim
    res = measure_travel(rig, speed_mps=0.08)            # the rig file's travel: off by offset_m
    check = camera_travel(rig, res, true_intrinsics(cfg))
    assert abs(check.camera_m / w.true_travel_m - 1) < 0.001, (check.camera_m, w.true_travel_m)
    assert check.file_m == cfg.mechanics.travel_between_switches_m
    assert check.tags == tuple(sorted(cfg.camera.tag_ids))
    if abs(offset_m) / check.file_m > 0.0025:
        assert check.warning is not None and "travel_between_switches_m" in check.warning
        assert "measure the distance between the two switch trip points" in check.warning
    elif abs(offset_m) / check.file_m < 0.001:
        assert check.warning is None, check.warning
    rig.close()


def test_travel_check_threshold_is_0p2_percent():
    assert TravelCheck(file_m=0.385, camera_m=0.385 * 1.0019, span_m=0.3, tags=(0,)).warning is None
    assert TravelCheck(file_m=0.385, camera_m=0.385 * 0.9979, span_m=0.3, tags=(0,)).warning is not None


def test_calibration_warns_and_records_both_distances(tmp_path):
    """run_calibration("steps") with calibrated intrinsics: the record is saved with both switch
    distances in its inputs, and the run carries the warning (a 1.2 mm error in the rig file)."""
    cfg = make_cfg(97, truth={"right_switch_offset_m": -0.0012}, camera_truth_={"tag_size_m": 0.05})
    rig = build_sim_rig(cfg, realtime=False)
    t = true_intrinsics(cfg)
    fit = IntrinsicsFit.from_arrays(t.K, t.dist, 0.1, t.width, t.height, 12)
    base = CalibrationRecord.nominal_for(cfg).updated(intrinsics=fit)
    run = run_calibration(rig, "steps", data_dir=tmp_path, base=base,
                          settings=CalibrationSettings(homing_speed_mps=0.08))
    assert len(run.warnings) == 1 and "travel_between_switches_m" in run.warnings[0]
    rec = load_latest(tmp_path, cfg.name)
    assert rec is not None and rec.step_fit is not None
    inputs = rec.step_fit.inputs
    assert inputs["travel_between_switches_m"] == cfg.mechanics.travel_between_switches_m
    assert abs(inputs["travel_camera_m"] / rig.sim.true_travel_m - 1) < 0.001
    assert inputs["travel_camera_tags"] == sorted(cfg.camera.tag_ids)
    rig.close()
