"""One schedule: the planner's step-rate limit is the step output's real minimum interval, and
`plan --calibration` steps with the record's step size and plant, as the engine does."""

import dataclasses
import json

import pytest

from drivers.pulses import check_steps, min_step_interval_s
from drivers.rigconfig import load_rig
from shakebot_tui import cli
from shakebot_tui.calibration.record import CalibrationRecord, Fit, save
from shakebot_tui.motion.dynamics import PlantModel
from shakebot_tui.motion.plan import plan_motion
from shakebot_tui.motion.request import MotionRequest


def test_the_step_rate_limit_is_what_the_step_output_accepts():
    cfg = load_rig(None)
    slow = dataclasses.replace(cfg, stepper=dataclasses.replace(cfg.stepper, pulse_width_s=200e-6))
    real = min_step_interval_s(200e-6)
    assert real == pytest.approx(202e-6)
    # PGV 0.45 m/s: within the 0.5 m/s limit and the config's 5 us, beyond the output's 202 us
    v = 0.45
    assert cfg.mechanics.step_m / real < v < cfg.mechanics.max_velocity_mps
    req = MotionRequest("pulse", pga_g=0.3, pgv_pga_s=v / (0.3 * 9.80665))
    assert "step_rate" not in [x.limit for x in plan_motion(req, cfg, gamma=1.0).violations]
    p = plan_motion(req, slow, gamma=1.0)
    assert any(x.limit == "step_rate" and "202 us" in x.message for x in p.violations), p.violations
    # and what the limit lets through the output accepts
    ok = plan_motion(MotionRequest("pulse", pga_g=0.3, pgv_pga_s=0.05), slow, gamma=1.0,
                     step_m=slow.mechanics.step_m)
    assert ok.ok
    check_steps(ok.schedule.times_s, ok.schedule.dirs, after_s=None, after_dir=1, pulse_width_s=200e-6,
                dir_setup_s=slow.mechanics.dir_setup_s)


def test_plan_with_a_calibration_uses_its_step_and_plant(tmp_path, capsys):
    cfg = load_rig(None)
    nominal = CalibrationRecord.nominal_for(cfg)
    step = cfg.mechanics.step_m * 1.004
    fit = Fit(value=step, residuals=(0.0,) * 3, samples=3, tolerance_m=5e-4)
    rec = save(dataclasses.replace(nominal.updated(step=fit), dynamics=PlantModel(28.0, 0.07, 0.004)), tmp_path)
    assert cli.main(["plan", "pulse", "--pga", "0.6", "--pgv-pga", "0.03", "--calibration", str(rec.path),
                     "--json"]) in (0, 2)
    out = json.loads(capsys.readouterr().out)
    assert out["step_m"] == pytest.approx(step)
    assert out["compensation"]["identified"] and out["compensation"]["lead_s"] > 0
    pred = out["compensation"]["predicted"]
    assert pred["pga_mps2"] == pytest.approx(pred["target_pga_mps2"], rel=0.02)


def test_the_console_preview_gives_the_engines_verdict():
    """With an identified plant the form's preview makes the engine's schedule: what the rig
    cannot make is refused in the form in the engine's words; what it is predicted to miss is
    shown as the miss the engine asks to be accepted, and played once it is."""
    from shakebot_tui.engine.trial import PreflightError, plan_trial
    from shakebot_tui.motion.plan import merge_window_s
    from shakebot_tui.motion.request import SpecimenInfo
    from shakebot_tui.ui.preview import pulse_preview

    import dataclasses

    cfg = load_rig(None)
    cfg = dataclasses.replace(cfg, fidelity=dataclasses.replace(cfg.fidelity, shaping=False))   # rounded: misses
    m = PlantModel(24.0, 0.06, 0.005, backlash_m=3e-5)
    seen = set()
    for pga, kappa in [("0.05", "0.1"), ("0.05", "0.01"), ("0.6", "0.02"), ("1.2", "0.03")]:
        p = pulse_preview(pga, kappa, cfg, gamma=1.0, dynamics=m, step_m=cfg.mechanics.step_m)
        for accept in (False, True):
            try:
                plan_trial(MotionRequest("pulse", pga_g=float(pga), pgv_pga_s=float(kappa)), SpecimenInfo("r", 0.0),
                           cfg, gamma=1.0, dynamics=m, step_m=cfg.mechanics.step_m, merge_s=merge_window_s(cfg),
                           accept_miss=accept)
                engine_ok, why = True, ""
            except PreflightError as exc:
                engine_ok, why = False, str(exc)
            assert engine_ok == (p.ok and (accept or p.miss is None)), (pga, kappa, accept, p.violations, why)
            if not engine_ok and p.ok:
                assert p.miss is not None and p.miss in why and "--accept-miss" in why
            elif not engine_ok:
                assert any(v in why for v in p.violations), (p.violations, why)
        seen.add("refused" if not p.ok else ("miss" if p.miss else "within"))
    assert seen == {"refused", "miss", "within"}      # the three verdicts are all exercised


