"""Issue 16 item 4: sensors and payload as mounted. The engine tells the rig the specimen mass, so
the simulator's lost-step model (hidden true torque) carries the payload."""

from __future__ import annotations

import numpy as np
import pytest

from shakebot_tui.engine.api import Engine, Home, MotionRequest, RunTrial, SpecimenInfo, TrialCompleted
from simrig import sim_rig


def _trial(tmp_path, mass_kg: float, torque_capacity: float, pga_g: float):
    rig = sim_rig(truth={"torque_capacity": torque_capacity, "lost_steps": True})
    eng = Engine(rig, data_dir=tmp_path / f"m{mass_kg}", session_name="payload", use_camera=False)
    eng.start()
    try:
        for cmd in (Home(), RunTrial(MotionRequest("pulse", pga_g=pga_g, pgv_pga_s=0.05),
                                     SpecimenInfo("rock", mass_kg, 0.0), accept_nominal=True)):
            eng.submit(cmd)
            assert eng.wait_idle(90.0)
        evs = eng.poll_events()
        assert any(isinstance(e, TrialCompleted) for e in evs), evs
        return rig.sim.plant.payload_kg, rig.sim.plant.lost_steps, rig.sim.plant.a_max_true()
    finally:
        eng.shutdown()
        rig.close()


@pytest.mark.parametrize("capacity,pga_g", [(0.5, 0.9), (0.6, 1.0)])
def test_a_heavy_specimen_changes_the_sims_lost_steps(tmp_path, capacity, pga_g):
    """A hidden weak motor (torque_capacity < 1): the pulse the planner accepts for 2 kg (its limit
    uses the nominal torque) loses steps in the sim only when the sim knows the 2 kg are there."""
    light = _trial(tmp_path, 0.0, capacity, pga_g)
    heavy = _trial(tmp_path, 2.0, capacity, pga_g)
    assert light[0] == 0.0 and heavy[0] == 2.0
    g = 9.80665
    assert light[2] > pga_g * g * 1.2 > pga_g * g > heavy[2]   # the hidden truth the outcome rests on
    assert light[1] == 0, light
    assert heavy[1] > 0, heavy


def test_calibration_records_the_tags_it_used_and_warns_on_a_missing_one(tmp_path):
    """Sigma with one of the four tags covered (hidden: which one varies) still fits, but the record
    names the three tags it used and the run warns; with all four seen it is silent."""
    from shakebot_tui.calibration.procedures import CalibrationSettings, run_calibration
    from shakebot_tui.calibration.record import CalibrationRecord, IntrinsicsFit
    from test_calibration_sim import make_cfg, true_intrinsics
    from drivers.sim.build import build_sim_rig

    for seed, hidden in ((101, 2), (102, None)):
        cfg = make_cfg(seed, faults=None if hidden is None else {"occluded_tag": hidden})
        rig = build_sim_rig(cfg, realtime=False)
        t = true_intrinsics(cfg)
        base = CalibrationRecord.nominal_for(cfg).updated(
            intrinsics=IntrinsicsFit.from_arrays(t.K, t.dist, 0.1, t.width, t.height, 12))
        base = base.updated(step=None)
        run = run_calibration(rig, "sigma", data_dir=tmp_path / str(seed), base=base,
                              settings=CalibrationSettings(samples=6, frames=2, allow_nominal=True))
        expect = [i for i in cfg.camera.tag_ids if i != hidden]
        assert run.record.sigma_fit is not None
        assert run.record.sigma_fit.inputs["tags_used"] == expect
        if hidden is None:
            assert run.warnings == ()
        else:
            assert len(run.warnings) == 1 and f"[{hidden}]" in run.warnings[0], run.warnings
        rig.close()


@pytest.mark.parametrize("mis_deg", [(0.0, 0.0, 28.0), (4.0, -3.0, -21.0)])
def test_the_accelerometer_bed_axis_comes_from_calibration(tmp_path, mis_deg):
    """A sensor mounted yawed (hidden misalignment varies): identify records the bed axis in the
    sensor frame (the hidden mount's first column), and a trial's accelerations (live telemetry and
    the recorded series) then follow the true bed, not the sensor's x (cos 28 deg = 0.88 of it)."""
    import tomllib

    from drivers.rig import build_rig
    from drivers.rigconfig import DEFAULT_RIG, parse_rig
    from drivers.sim.accelerometer import misalignment_matrix
    from shakebot_tui.calibration.identify import identify_plant
    from shakebot_tui.calibration.record import CalibrationRecord
    from shakebot_tui.engine.sensors import accel_axis

    with open(DEFAULT_RIG, "rb") as fh:
        data = tomllib.load(fh)
    data["sim"]["start_position_m"] = 0.03
    data["sim"]["truth"]["accelerometer"]["misalignment_deg"] = list(mis_deg)
    data["camera"]["enabled"] = False
    cfg = parse_rig(data, DEFAULT_RIG)
    rig = build_rig(cfg, realtime=False)
    try:
        ident = identify_plant(rig, step_m=rig.sim.true_step_m, gamma=1.0)
        true_axis = misalignment_matrix(*mis_deg)[:, 0]
        rec = CalibrationRecord.nominal_for(cfg).updated(dynamics=ident.model)
        axis = accel_axis(rec)
        assert float(axis @ true_axis) > np.cos(np.radians(0.5)), (axis, true_axis)
        traces: list[dict] = []
        eng = Engine(rig, data_dir=tmp_path, session_name="axis", use_camera=False, calibration=rec, homed=True)
        eng.add_chunk_hook(lambda info: traces.append(eng.telemetry.traces()) if info.phase == "settle" else None)
        eng.start()
        try:
            eng.submit(RunTrial(MotionRequest("pulse", pga_g=0.4, pgv_pga_s=0.08), SpecimenInfo("r", 0.2, 0.0),
                                accept_nominal=True))
            assert eng.wait_idle(90.0)
            done = [e for e in eng.poll_events() if isinstance(e, TrialCompleted)]
        finally:
            eng.shutdown()
        assert done and traces
        # live telemetry against the true bed at the same instants: slope 1 (x alone: cos of the mount)
        tr = traces[0]
        t, a = tr["t"], tr["acceleration"]
        ok = np.isfinite(t) & np.isfinite(a)
        t, a = t[ok], a[ok]
        tt, at = rig.sim.true_acceleration(float(t.min()), float(t.max()))
        truth = np.interp(t, tt, at)
        slope = float(np.dot(truth, a) / np.dot(truth, truth))
        assert abs(slope - 1) < 0.03, slope
        # and the recorded trial's PGA (through the 25 Hz zero-phase low-pass) against the true bed's
        from scipy.signal import butter, sosfiltfilt

        tt, at = rig.sim.true_acceleration(float(t.min()), float(t.max()))
        sos = butter(4, 25.0, fs=1.0 / float(tt[1] - tt[0]), output="sos")
        true_pga_g = float(np.max(np.abs(sosfiltfilt(sos, at)))) / 9.80665
        assert abs(done[-1].row["achieved_pga_g"] / true_pga_g - 1) < 0.03, (done[-1].row["achieved_pga_g"], true_pga_g)
    finally:
        rig.close()
