"""Compensated drive (motion.dynamics) against analytic truth and against the simulator's own
plant (drivers.sim.plant, independent code holding the hidden truth)."""

import numpy as np
import pytest

from drivers.sim.config import PlantTruth
from drivers.sim.plant import Plant
from shakebot_tui.motion.dynamics import (
    COMPARE_LOWPASS_HZ, Compensation, PlantModel, compensate, predict, target_acceleration_on,
    uncompensated, zero_phase_lowpass,
)
from shakebot_tui.motion.pulses import cosine_pulse
from shakebot_tui.motion.stepgen import generate_steps

STEP = 2 * np.pi * 0.02591 / 2000
PLANTS = [(20.0, 0.05, 0.008), (30.0, 0.62, 0.0056), (40.0, 0.1, 0.002), (25.0, 0.3, 0.006)]
PULSES = [(0.3, 0.1), (0.6, 0.02), (1.0, 0.03), (0.5, 0.05)]


def _lp_peak(a, fs):
    return float(np.max(np.abs(zero_phase_lowpass(a, fs, COMPARE_LOWPASS_HZ))))


def _true_bed(drive, truth, lead):
    """The simulator's true bed motion for the drive's steps (t = 0 at the target's start)."""
    p = Plant(truth, step_m=STEP, travel_m=0.385, start_m=0.19, rate_hz=5000.0, history_s=60.0,
              torque_force_n=1e6, carriage_mass_kg=2.0)
    sch = generate_steps(drive, STEP, t0=0.1)
    r = p.simulate(0.1 + drive.duration_s + 0.5, sch.times_s, sch.dirs)
    p.commit(r)
    return r.k * p.dt - 0.1 - lead, r.x - 0.19, r.v, r.a


@pytest.mark.parametrize("fn,zeta,lag", PLANTS)
def test_the_model_predicts_the_target_through_the_compensated_drive(fn, zeta, lag):
    m = PlantModel(fn, zeta, lag)
    for pga, kappa in PULSES:
        target = cosine_pulse(pga, kappa)
        drive = compensate(target, m, step_m=STEP)
        assert drive.x[0] == 0.0 and abs(drive.x[-1] - target.x[-1]) < 1e-6
        assert 0.0 < drive.meta["lead_s"] < 0.3
        p = predict(drive, m)
        fs = 1.0 / (p.t[1] - p.t[0])
        want = _lp_peak(target_acceleration_on(p.t, target), fs)
        assert _lp_peak(p.a, fs) == pytest.approx(want, rel=0.012), (pga, kappa)
        assert np.max(np.abs(p.v)) == pytest.approx(target.peak_velocity_mps, rel=0.015)
        assert np.max(np.abs(p.x)) == pytest.approx(target.peak_displacement_m, rel=0.005)


def test_without_compensation_a_lightly_damped_table_overshoots():
    m = PlantModel(20.0, 0.05, 0.008)
    target = cosine_pulse(0.3, 0.1)
    p = predict(uncompensated(target), m)
    fs = 1.0 / (p.t[1] - p.t[0])
    ratio = _lp_peak(p.a, fs) / _lp_peak(target_acceleration_on(p.t, target), fs)
    assert ratio > 1.25   # what compensation is for (the measure can fail)


@pytest.mark.parametrize("fn,zeta,lag", PLANTS[:3])
def test_the_simulators_true_bed_follows_the_target(fn, zeta, lag):
    truth = PlantTruth(natural_freq_hz=fn, damping_ratio=zeta, driver_lag_s=lag, belt_factor=1.0, lost_steps=False)
    m = PlantModel(fn, zeta, lag)
    for pga, kappa in [(0.3, 0.1), (0.6, 0.02), (1.0, 0.03)]:
        target = cosine_pulse(pga, kappa)
        drive = compensate(target, m, step_m=STEP)
        t, x, v, a = _true_bed(drive, truth, drive.meta["lead_s"])
        want = _lp_peak(target_acceleration_on(t, target), 5000.0)
        assert _lp_peak(a, 5000.0) == pytest.approx(want, rel=0.03), (fn, pga, kappa)
        assert np.max(np.abs(v)) == pytest.approx(target.peak_velocity_mps, rel=0.02)
        assert np.max(np.abs(x)) == pytest.approx(target.peak_displacement_m, rel=0.02)
        raw_t, _, _, raw_a = _true_bed(uncompensated(target), truth, 0.0)
        if fn <= 30 and zeta < 0.2:  # uncompensated, the same plant misses by far more than that
            assert abs(_lp_peak(raw_a, 5000.0) / want - 1.0) > 0.1


def test_a_compensation_band_must_be_ordered():
    with pytest.raises(ValueError, match="pass < stop"):
        compensate(cosine_pulse(0.3, 0.1), PlantModel(30, 0.1, 0.004), Compensation(50.0, 40.0))


def test_model_round_trips_through_its_toml_table():
    m = PlantModel(31.5, 0.07, 0.004, delay_s=0.001, gain=0.99, band_hz=(2.0, 70.0), coherence=0.95,
                   coherence_min=0.3, residual=0.05, samples=2000, method="sweep")
    assert PlantModel.from_mapping(m.to_toml_dict()) == m
