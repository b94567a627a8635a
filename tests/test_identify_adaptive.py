"""Identification that does not give up (issue 23 item 4), against the simulator's hidden truths:
tables that a single constant-acceleration sweep could not identify (stiff and lightly damped, a
0.1 mm dead band, a weak motor) are identified by the adaptive sweep; the watchdog keeps the bed's
own acceleration near the rig's limit through the resonance (the old sweep drove the shipped 30 Hz
table to 3.6 g, a 12 Hz / 0.02 one to 8 g); a failed identification keeps every other calibration
result, saved with the plant marked unidentified and why."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

from drivers.rig import build_rig
from drivers.rigconfig import DEFAULT_RIG, parse_rig
from shakebot_tui.calibration.errors import CalibrationError
from shakebot_tui.calibration.identify import identify_plant
from shakebot_tui.calibration.procedures import CalibrationSettings, run_calibration
from shakebot_tui.calibration.record import load
from shakebot_tui.motion.dynamics import zero_phase_lowpass


def _rig(fn, zeta, lag, backlash=3e-5, torque=1.0, camera=False):
    with open(DEFAULT_RIG, "rb") as fh:
        data = tomllib.load(fh)
    data["sim"]["start_position_m"] = 0.03
    data["sim"]["truth"].update(natural_freq_hz=fn, damping_ratio=zeta, driver_lag_s=lag, backlash_m=backlash,
                                torque_capacity=torque)
    data["camera"]["enabled"] = camera
    return build_rig(parse_rig(data, DEFAULT_RIG), realtime=False)


# the plants one 12 s sweep failed on (coherence 0.83-0.89, or a band that ended at 12 Hz), and the shipped one
@pytest.mark.parametrize("fn,zeta,lag,backlash,torque", [
    (12.0, 0.02, 0.002, 1e-4, 0.8), (15.0, 0.05, 0.003, 1e-4, 1.0), (45.0, 0.03, 0.001, 1e-4, 0.9),
    (60.0, 0.02, 0.0005, 3e-5, 1.0), (30.0, 0.06, 0.004, 3e-5, 1.0)])
def test_hard_tables_are_identified_and_the_bed_is_held_near_its_limit(fn, zeta, lag, backlash, torque):
    rig = _rig(fn, zeta, lag, backlash, torque)
    messages = []
    try:
        t0 = rig.clock.now()
        m = identify_plant(rig, step_m=rig.sim.true_step_m, gamma=1.0, progress=lambda f, s: messages.append(s)).model
        ts, a = rig.sim.true_acceleration(t0, rig.clock.now())
    finally:
        rig.close()
    assert m.natural_freq_hz == pytest.approx(fn, rel=0.02)
    assert m.damping_ratio == pytest.approx(zeta, rel=0.2)
    assert m.backlash_m == pytest.approx(backlash, rel=0.15)
    assert m.coherence >= 0.9 and m.band_hz[1] >= 25.0
    a_max = rig.config.mechanics.max_acceleration_mps2
    # the bed's motion in the band the sweep drives (below 50 Hz: the single steps' ringing of a
    # stiff table above it is every rounded motion's, not the sweep's resonance)
    bed = np.max(np.abs(zero_phase_lowpass(a, 1.0 / (ts[1] - ts[0]), 50.0)))
    if fn < 40.0:
        assert bed <= 1.15 * a_max, (bed, messages)
    if fn != 30.0:     # these all needed the second, shaped sweep
        assert any("sweeping again" in s for s in messages), messages


def test_no_accelerometer_data_at_rest_means_no_sweep(tmp_path):
    rig = _rig(30.0, 0.06, 0.004)
    try:
        rig.sim.faults.unplug_accelerometer()
        steps0 = rig.steps.steps_emitted()
        with pytest.raises(CalibrationError, match="the sweep was not played"):
            identify_plant(rig, step_m=rig.sim.true_step_m, gamma=1.0, home_first=False)
        moved = rig.steps.steps_emitted() - steps0
    finally:
        rig.close()
    assert moved < 3000          # the move to the centre, not a sweep (which is ~30000 steps)


def test_an_accelerometer_lost_during_identify_keeps_the_rest_of_calibrate_all(tmp_path):
    rig = _rig(30.0, 0.06, 0.004, camera=True)
    said = []

    def progress(f, m):
        said.append(m)
        if m.startswith("identify:") and not any(s.startswith("identify:") for s in said[:-1]):
            rig.sim.faults.unplug_accelerometer()     # unplugged as identification begins

    try:
        run = run_calibration(rig, "all", data_dir=tmp_path, settings=CalibrationSettings(views=9, samples=6),
                              progress=progress)
    finally:
        rig.close()
    rec = load(run.record.path)
    assert rec.dynamics is None and rec.unidentified and "accelerometer" in rec.unidentified
    assert {"step_m", "sigma", "gamma", "intrinsics"} <= set(rec.measured)
    assert rec.step_fit is not None and rec.sigma_fit is not None and rec.gamma_fit is not None
    assert any("the plant was not identified" in w for w in run.warnings)
