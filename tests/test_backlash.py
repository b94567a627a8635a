"""Backlash compensation and achievability (pure): the corrected schedule through a dead band
steps the drive's own staircase; tiny wiggles are no reversal; too few steps are refused."""

import numpy as np
import pytest

from shakebot_tui.motion.achievable import (
    FidelityLimits, check_achievable, through_backlash,
)
from shakebot_tui.motion.backlash import backlash_corrected, first_direction, reversals
from shakebot_tui.motion.dynamics import PlantModel, compensate
from shakebot_tui.motion.pulses import cosine_pulse
from shakebot_tui.motion.stepgen import generate_steps
from shakebot_tui.motion.trajectory import Trajectory

STEP = 8.14e-5


def test_reversals_ignore_wiggles_inside_the_dead_band():
    t = np.linspace(0.0, 1.0, 1001)
    x = 0.01 * np.sin(2 * np.pi * t) + 2e-6 * np.sin(2 * np.pi * 50 * t)
    first, turns = reversals(x, 3e-5)
    assert first == 1
    assert [round(t[i], 2) for i in turns] == [0.25, 0.75]


@pytest.mark.parametrize("b", [2e-5, 3e-5, 1.2e-4])
def test_the_corrected_steps_through_the_dead_band_are_the_drives_steps(b):
    drive = compensate(cosine_pulse(0.3, 0.1), PlantModel(25.0, 0.06, 0.005), step_m=STEP)
    plain = generate_steps(drive, STEP)
    fixed = generate_steps(backlash_corrected(drive, b), STEP)
    bed = np.cumsum(through_backlash(fixed.dirs, STEP, b))
    want = np.cumsum(plain.dirs.astype(float)) * STEP
    grid = np.linspace(0.0, drive.duration_s, 4000)
    bed_at = np.concatenate([[0.0], bed])[np.searchsorted(fixed.times_s, grid, side="right")]
    want_at = np.concatenate([[0.0], want])[np.searchsorted(plain.times_s, grid, side="right")]
    assert np.max(np.abs(bed_at - want_at)) <= STEP + 1e-12      # within one step at every instant
    uncorrected = np.cumsum(through_backlash(plain.dirs, STEP, b))
    assert abs(uncorrected[-1]) >= b - 1e-9                       # without it the gap is lost


def test_first_direction_of_a_negative_motion():
    tr = cosine_pulse(0.3, 0.1).scaled(-1.0)
    assert first_direction(tr) == -1


def test_too_few_steps_are_refused_by_the_envelope_and_a_few_are_predicted_not_refused():
    from drivers.rigconfig import Mechanics
    from shakebot_tui.motion.envelope import MIN_PEAK_STEPS, check_envelope

    mech = Mechanics()
    tr = cosine_pulse(1.2, 0.001)            # 24 um: 0.3 steps - physically impossible
    env = check_envelope(tr, mech, start_m=0.19)
    res = [v for v in env.violations if v.limit == "resolution"]
    assert res and "fewer than 2 steps" in res[0].message and env.min_scale == pytest.approx(
        MIN_PEAK_STEPS * mech.step_m / tr.peak_displacement_m)
    m = PlantModel(30.0, 0.08, 0.004)
    few = cosine_pulse(0.1, 0.02)            # ~8 steps: playable, its shape predicted (and said)
    assert not [v for v in check_envelope(few, mech, start_m=0.19).violations if v.limit == "resolution"]
    drive = compensate(few, m, step_m=STEP)
    ach = check_achievable(few, generate_steps(drive, STEP), m, gamma=1.0, lead_s=drive.meta["lead_s"],
                           duration_s=drive.duration_s, limits=FidelityLimits(pga=0.5, pgv=0.5, pgd=0.001))
    assert 5 < ach.peak_steps < 12 and not ach.within and ach.misses[0].startswith("PGD")


def test_a_resolvable_motion_is_predicted_within_tolerance():
    m = PlantModel(30.0, 0.08, 0.004)
    tr = cosine_pulse(0.6, 0.03)
    drive = compensate(tr, m, step_m=STEP)
    ach = check_achievable(tr, generate_steps(drive, STEP), m, gamma=1.0, lead_s=drive.meta["lead_s"],
                           duration_s=drive.duration_s)
    assert ach.within, ach.misses
    assert abs(ach.pga_error) < 0.03 and abs(ach.pgv_error) < 0.02 and 0 < ach.rms_error < 0.2


def test_no_backlash_no_correction():
    tr = Trajectory(np.linspace(0, 1, 11), np.zeros(11), np.zeros(11), np.zeros(11), "move")
    assert backlash_corrected(tr, 0.0) is tr


def test_content_beyond_the_compensated_band_is_warned_not_hidden():
    from pathlib import Path

    from shakebot_tui.motion.achievable import bandwidth_warnings
    from shakebot_tui.motion.processing import record_trajectory
    from shakebot_tui.motion.records import read_record

    m = PlantModel(30.0, 0.06, 0.004, band_hz=(2.0, 67.0))
    assert bandwidth_warnings(cosine_pulse(0.3, 0.1), m) == ()
    acc = read_record(Path(__file__).parents[1] / "profiles" / "records" / "RSN6_IMPVALL.I_I-ELC180-hor1.AT2")
    assert bandwidth_warnings(record_trajectory(acc, time_scale=0.079), m) == ()      # 20 Hz low-pass
    wide = record_trajectory(acc, time_scale=0.01, lowpass_hz=150.0)                 # content moved up
    (w,) = bandwidth_warnings(wide, m)
    assert "above 30 Hz" in w and "--lowpass" in w
