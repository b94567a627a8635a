"""Plant identification on the simulated rig against its hidden truths, and the refusals that
save nothing (accelerometer unplugged or too noisy, a bad [dynamics] table)."""

import tomllib

import numpy as np
import pytest

from drivers.rig import build_rig
from drivers.rigconfig import DEFAULT_RIG, parse_rig
from drivers.validate import ConfigError
from shakebot_tui.calibration.errors import CalibrationError
from shakebot_tui.calibration.identify import excitation_for, identify_plant
from shakebot_tui.calibration.procedures import run_calibration
from shakebot_tui.calibration.record import CalibrationRecord, load, save
from shakebot_tui.motion.dynamics import PlantModel
from shakebot_tui.motion.envelope import check_envelope


def rig_with(fn=30.0, zeta=0.06, lag=0.004, *, noise=None, faults=None, accel=True):
    with open(DEFAULT_RIG, "rb") as fh:
        data = tomllib.load(fh)
    data["sim"]["start_position_m"] = 0.03
    data["sim"]["truth"].update(natural_freq_hz=fn, damping_ratio=zeta, driver_lag_s=lag)
    if noise is not None:
        data["sim"]["truth"]["accelerometer"]["noise_mps2"] = noise
    data["sim"]["faults"] = faults or {}
    data["camera"]["enabled"] = False
    data["accelerometer"]["enabled"] = accel
    return build_rig(parse_rig(data, DEFAULT_RIG), realtime=False)


# hidden plants across the range the issue names: resonance 15-60 Hz, damping 0.02-0.8
@pytest.mark.parametrize("fn,zeta,lag", [(20.0, 0.05, 0.008), (45.0, 0.1, 0.005), (35.0, 0.03, 0.003),
                                         (25.0, 0.3, 0.006), (58.0, 0.02, 0.002)])
def test_identification_recovers_the_hidden_resonance_and_damping(fn, zeta, lag):
    rig = rig_with(fn, zeta, lag)
    try:
        m = identify_plant(rig, step_m=rig.sim.true_step_m, gamma=1.0).model
    finally:
        rig.close()
    assert m.natural_freq_hz == pytest.approx(fn, rel=0.03)
    assert m.damping_ratio == pytest.approx(zeta, rel=0.2)
    assert m.lag_s == pytest.approx(lag, abs=0.002)
    assert m.gain == pytest.approx(1.0, abs=0.1)   # backlash lowers it at the sweep's small high-frequency amplitudes
    assert m.coherence >= 0.9 and m.band_hz[1] >= 25.0


def test_a_heavily_damped_table_is_identified_by_its_response():
    """At damping 0.7 resonance and lag trade off (and the belt's backlash at every reversal of the
    sweep biases both); the response they give must still be close where motions have content."""
    rig = rig_with(30.0, 0.7, 0.004)
    try:
        m = identify_plant(rig, step_m=rig.sim.true_step_m, gamma=1.0).model
    finally:
        rig.close()
    truth = PlantModel(30.0, 0.7, 0.004)
    f = np.linspace(1.0, 30.0, 59)
    # magnitudes: the accelerometer's time stamps carry their own offset (a delay shifts, it does
    # not change a peak)
    err = np.abs(np.abs(m.response(f)) / m.gain - np.abs(truth.response(f)))
    assert np.max(err[f <= 15.0]) < 0.03 and np.max(err) < 0.1
    assert m.damping_ratio == pytest.approx(0.7, rel=0.2)


def test_the_sweep_is_inside_the_envelope():
    rig = rig_with()
    try:
        mech = rig.config.mechanics
        sweep = excitation_for(mech)
        env = check_envelope(sweep, mech, start_m=0.5 * mech.travel_between_switches_m)
        assert env.ok, env.violations
        assert sweep.x[0] == 0.0 and abs(sweep.x[-1]) < 1e-9
    finally:
        rig.close()


def test_unplugged_accelerometer_is_a_clear_error_and_nothing_is_saved(tmp_path):
    rig = rig_with(faults={"accel_unplug_at_s": 0.0})
    try:
        with pytest.raises(CalibrationError, match="accelerometer"):
            run_calibration(rig, "identify", data_dir=tmp_path)
    finally:
        rig.close()
    assert not list(tmp_path.rglob("*.toml"))


def test_a_rig_without_accelerometer_cannot_be_identified(tmp_path):
    rig = rig_with(accel=False)
    try:
        with pytest.raises(CalibrationError, match="no accelerometer"):
            run_calibration(rig, "identify", data_dir=tmp_path)
    finally:
        rig.close()
    assert not list(tmp_path.rglob("*.toml"))


def test_too_little_coherence_is_refused_with_nothing_saved(tmp_path):
    rig = rig_with(noise=5.0)
    try:
        with pytest.raises(CalibrationError, match="coherence"):
            run_calibration(rig, "identify", data_dir=tmp_path)
    finally:
        rig.close()
    assert not list(tmp_path.rglob("*.toml"))


def test_the_record_keeps_the_model_and_refuses_a_bad_one(tmp_path):
    rig = rig_with()
    try:
        run = run_calibration(rig, "identify", data_dir=tmp_path)
    finally:
        rig.close()
    rec = load(run.record.path)
    assert rec.dynamics == run.record.dynamics and "dynamics" in rec.measured
    assert rec.dynamics.natural_freq_hz == pytest.approx(30.0, rel=0.03)
    text = run.record.path.read_text().replace(f"natural_freq_hz = {rec.dynamics.natural_freq_hz!r}",
                                               "natural_freq_hz = 900.0")
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    with pytest.raises(ConfigError, match="dynamics.natural_freq_hz"):
        load(bad)


def test_a_record_without_dynamics_still_loads(tmp_path, ):
    rig = rig_with()
    try:
        base = CalibrationRecord.nominal_for(rig.config)
    finally:
        rig.close()
    from shakebot_tui.calibration.record import Fit
    rec = save(base.updated(gamma=Fit(value=1.01, residuals=(0.0,) * 5, samples=5, tolerance_m=5e-4)), tmp_path)
    assert load(rec.path).dynamics is None
