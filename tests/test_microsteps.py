"""The driver's pulses-per-revolution setting as a first-class rig setting (issue 23 item 2): the
simulator honours it, a calibration remembers the setting its step was measured at (and a record
is scaled, and says so, when the rig file's setting changes), doctor reports it, and a predicted
miss names the finer setting that would bring it within the tolerance, with the numbers - which the
simulator's true bed then confirms."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from drivers.rigconfig import load_rig
from shakebot_tui.calibration.record import CalibrationRecord, Fit, for_rig, load_latest, rescale_note, save
from shakebot_tui.motion.dynamics import PlantModel
from shakebot_tui.motion.plan import merge_window_s, plan_motion
from shakebot_tui.motion.remedies import MICROSTEP_SETTINGS, finer_microstep, remedies
from shakebot_tui.motion.request import MotionRequest
from simrig import sim_rig

CFG = load_rig()


def _at(cfg, ppr):
    return dataclasses.replace(cfg, mechanics=dataclasses.replace(cfg.mechanics, pulses_per_rev=ppr))


def test_the_sim_moves_the_bed_by_its_setting_s_step():
    for ppr in (2000, 5000):
        rig = sim_rig(0.1)
        try:
            cfg = _at(rig.config, ppr)
            from drivers.rig import build_rig

            r2 = build_rig(cfg, realtime=False)
            x0 = float(r2.sim.true_position(np.array([r2.clock.now()]))[0])
            n = 400
            t = r2.clock.now() + 0.01 + np.arange(n) * 5e-4
            r2.steps.queue(t, np.ones(n, dtype=np.int8))
            r2.clock.sleep_until(t[-1] + 0.5)
            moved = float(r2.sim.true_position(np.array([r2.clock.now()]))[0]) - x0
            r2.close()
        finally:
            rig.close()
        belt = 1.0037          # the shipped sim's hidden belt factor
        assert moved == pytest.approx(n * cfg.mechanics.step_m * belt, abs=0.6 * cfg.mechanics.step_m)


def test_a_record_measured_at_one_setting_is_scaled_to_the_rig_s_and_says_so(tmp_path):
    base = CalibrationRecord.nominal_for(CFG)
    step = Fit(value=CFG.mechanics.step_m * 1.004, residuals=(0.0,) * 3, samples=3, tolerance_m=5e-4)
    rec = save(dataclasses.replace(base.updated(step=step), pulses_per_rev=2000), tmp_path)
    assert rescale_note(load_latest(tmp_path, CFG.name, CFG)) is None          # same setting: as saved
    cfg4 = _at(CFG, 4000)
    scaled = load_latest(tmp_path, CFG.name, cfg4)
    assert scaled.step_m == pytest.approx(rec.step_m / 2) and scaled.step_fit.value == scaled.step_m
    assert scaled.pulses_per_rev == 4000 and scaled.rescaled_from == 2000
    assert "measured at 2000 pulses/rev" in rescale_note(scaled) and "calibrate steps" in rescale_note(scaled)
    assert for_rig(scaled, cfg4) is scaled                                     # idempotent


def test_doctor_reports_the_setting_and_what_its_step_rate_needs():
    from shakebot_tui.commands.doctor import PASS, WARN, check_microsteps

    c = check_microsteps(CFG)
    assert c.status == PASS and "2000 pulses/rev" in c.detail and "81.4 um" in c.detail
    odd = check_microsteps(_at(CFG, 2100))
    assert odd.status == WARN and "not a CL86T setting" in odd.detail and "51200" in odd.fix


def test_a_predicted_miss_names_the_finer_setting_and_the_true_bed_confirms_it():
    """Rounded steps (a rig that turned shaping off): 0.1 g / 0.1 s rings the shipped 30 Hz table
    past 3 %; the planner names the smallest finer CL86T setting predicted within, and played at
    that setting on the simulator the true bed is within 3 % too."""
    from shakebot_tui.benchmarks.coverage import _play
    from shakebot_tui.benchmarks.fidelity import true_errors  # noqa: F401 - _play reports through it

    rounded = dataclasses.replace(CFG, fidelity=dataclasses.replace(CFG.fidelity, shaping=False))
    model = PlantModel(30.0, 0.06, 0.004, backlash_m=3e-5)
    req = MotionRequest("pulse", pga_g=0.1, pgv_pga_s=0.1)
    step = CFG.mechanics.step_m
    p = plan_motion(req, rounded, gamma=1.0, dynamics=model, step_m=step, merge_s=merge_window_s(rounded))
    assert p.needs_acceptance
    fine = finer_microstep(p, rounded, step_m=step)
    assert fine is not None and fine.pulses_per_rev in MICROSTEP_SETTINGS and fine.pulses_per_rev > 2000
    assert fine.step_m == pytest.approx(step * 2000 / fine.pulses_per_rev)
    assert remedies(p, rounded, step_m=step)[0].startswith(f"set the driver to {fine.pulses_per_rev} pulses/rev")
    # played at that setting on a sim whose truths are the model's (belt factor 1: the step is exact)
    import tomllib

    from drivers.rig import build_rig
    from drivers.rigconfig import DEFAULT_RIG, parse_rig

    with open(DEFAULT_RIG, "rb") as fh:
        data = tomllib.load(fh)
    data["sim"]["truth"]["belt_factor"] = 1.0
    data["sim"]["start_position_m"] = 0.03
    data["camera"]["enabled"] = False
    data["mechanics"]["pulses_per_rev"] = fine.pulses_per_rev
    data.setdefault("fidelity", {})["shaping"] = False
    cfg = parse_rig(data, DEFAULT_RIG)
    rig = build_rig(cfg, realtime=False)
    try:
        p2 = plan_motion(req, cfg, gamma=1.0, dynamics=model, step_m=cfg.mechanics.step_m, merge_s=merge_window_s(cfg))
        assert p2.achievability.within
        errors = _play(rig, p2, cfg.mechanics.step_m)
    finally:
        rig.close()
    assert abs(errors["pga"]) <= 0.03 and abs(errors["pgv"]) <= 0.02 and abs(errors["pgd"]) <= 0.02, errors
