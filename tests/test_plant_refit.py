"""The drive iteration's model update (calibration.plant_refit) against constructed passes with a
known plant: the staircase of a real step schedule through the true model, sampled like the
200 Hz accelerometer with noise, refitted from a model that is well off."""

import numpy as np
import pytest

from shakebot_tui.calibration.errors import CalibrationError
from shakebot_tui.calibration.plant_refit import PassRecord, refit_plant
from shakebot_tui.motion.achievable import staircase_response
from shakebot_tui.motion.dynamics import PlantModel, compensate, lead_s
from shakebot_tui.motion.pulses import cosine_pulse
from shakebot_tui.motion.stepgen import generate_steps

STEP_M = 8.14e-5


def _pass(true: PlantModel, drive_model: PlantModel, pga: float, kappa: float, *, noise: float = 0.02,
          seed: int = 0, phase_s: float = 0.0) -> PassRecord:
    target = cosine_pulse(pga, kappa)
    drive = compensate(target, drive_model, step_m=STEP_M)
    sched = generate_steps(drive, STEP_M)
    lead = lead_s(drive)
    tg, _, _, a = staircase_response(sched, true, gamma=1.0, duration_s=drive.duration_s + 0.4)
    t = np.arange(-lead - 0.1, target.duration_s + 0.4, 1 / 200.0) + phase_s
    meas = true.gain * np.interp(t + lead - true.delay_s, tg, a)
    meas = meas + np.random.default_rng(seed).normal(0.0, noise, t.size)
    return PassRecord(np.asarray(sched.times_s) - lead, np.asarray(sched.dirs), STEP_M, t, meas)


@pytest.mark.parametrize("true", [PlantModel(30.0, 0.06, 0.004, 0.0005, 1.02, backlash_m=3e-5),
                                  PlantModel(22.0, 0.05, 0.006, backlash_m=3e-5),
                                  PlantModel(38.0, 0.2, 0.002, -0.0003, 0.98, backlash_m=3e-5)])
def test_one_pass_recovers_the_table_from_a_model_well_off(true):
    wrong = PlantModel(true.natural_freq_hz * 0.85, min(0.7, true.damping_ratio * 2.5), true.lag_s + 0.003,
                       backlash_m=true.backlash_m)
    got = refit_plant(wrong, [_pass(true, wrong, 0.6, 0.03)])
    assert got.natural_freq_hz == pytest.approx(true.natural_freq_hz, rel=0.03)
    assert got.damping_ratio == pytest.approx(true.damping_ratio, rel=0.2)
    assert got.gain == pytest.approx(true.gain, abs=0.01)
    assert got.lag_s + got.delay_s == pytest.approx(true.lag_s + true.delay_s, abs=0.0007)
    assert got.backlash_m == true.backlash_m and got.residual < 0.1
    assert got.method == "refitted to 1 played pass(es)"


def test_passes_are_fitted_together_and_nonsense_is_refused_with_its_cause():
    true = PlantModel(30.0, 0.06, 0.004, backlash_m=3e-5)
    start = PlantModel(26.0, 0.15, 0.006, backlash_m=3e-5)
    two = [_pass(true, start, 0.6, 0.03, seed=1), _pass(true, start, 0.3, 0.1, seed=2, phase_s=0.0021)]
    got = refit_plant(start, two)
    assert got.natural_freq_hz == pytest.approx(30.0, rel=0.02) and got.method.startswith("refitted to 2")
    junk = _pass(true, start, 0.6, 0.03)
    junk = PassRecord(junk.times_s, junk.dirs, junk.bed_step_m, junk.t_s,
                      np.random.default_rng(3).normal(0.0, 3.0, junk.t_s.size))
    with pytest.raises(CalibrationError, match=r"misses the identified model by \d+% RMS.*calibrate identify"):
        refit_plant(start, [junk])
    with pytest.raises(ValueError, match="at least 16"):
        refit_plant(start, [PassRecord(junk.times_s, junk.dirs, STEP_M, junk.t_s[:5], junk.a_mps2[:5])])
