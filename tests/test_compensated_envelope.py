"""The compensated command never leaves the envelope: for random pulses and records on random
identified plants (resonance 15-60 Hz, damping 0.02-0.8, lag 1-8 ms, a dead band), every motion
the planner accepts has a drive (what is stepped) within the rig's raw limits, computed here from
the arrays and the mechanics: travel from its start, velocity, step rate, the drive's acceleration
within what the motor's torque gives, and the bed's (the desired motion's) within the design
limit; and its step schedule is the drive's, backlash correction included. A refused motion names
a limit."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from drivers.rigconfig import load_rig
from shakebot_tui.motion.backlash import backlash_corrected
from shakebot_tui.motion.dynamics import PlantModel
from shakebot_tui.motion.plan import merge_window_s, plan_motion
from shakebot_tui.motion.request import MotionRequest
from shakebot_tui.motion.stepgen import generate_steps

CFG = load_rig()
MECH = CFG.mechanics
RECORDS = sorted(str(p) for p in (Path(__file__).parent / "data").glob("RSN*.AT2"))

plants = st.builds(PlantModel, natural_freq_hz=st.floats(15.0, 60.0), damping_ratio=st.floats(0.02, 0.8),
                   lag_s=st.floats(0.001, 0.008), backlash_m=st.floats(0.0, 6e-5))
pulses = st.builds(lambda a, k: MotionRequest("pulse", pga_g=a, pgv_pga_s=k), st.floats(0.05, 1.4), st.floats(0.01, 0.4))
records = st.builds(lambda p, lam: MotionRequest("record", record_path=p, fit=True, time_scale=lam),
                    st.sampled_from(RECORDS[:3]), st.just(0.25))   # (a record plans in ~0.5-3 s)


def _torque_limit(mass: float) -> float:
    return MECH.motor_torque_nm / MECH.pulley_radius_m / (MECH.carriage_mass_kg + mass) / MECH.torque_margin


ACCEPTED = [(MotionRequest("pulse", pga_g=1.2, pgv_pga_s=0.03), PlantModel(30.0, 0.06, 0.004, backlash_m=3e-5)),
            (MotionRequest("pulse", pga_g=0.3, pgv_pga_s=0.1), PlantModel(38.0, 0.2, 0.002, backlash_m=3e-5)),
            (MotionRequest("record", record_path=RECORDS[0], fit=True, time_scale=0.25),
             PlantModel(27.0, 0.7, 0.008, backlash_m=3e-5))]


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(req=st.one_of(*[pulses] * 7, records), model=plants, gamma=st.floats(0.97, 1.03),
       mass=st.floats(0.0, 2.0))
@example(req=ACCEPTED[0][0], model=ACCEPTED[0][1], gamma=1.0, mass=0.0)
@example(req=ACCEPTED[1][0], model=ACCEPTED[1][1], gamma=1.03, mass=0.5)
@example(req=ACCEPTED[2][0], model=ACCEPTED[2][1], gamma=0.97, mass=1.0)
def test_an_accepted_compensated_motion_is_within_the_rigs_raw_limits(req, model, gamma, mass):
    p = plan_motion(req, CFG, gamma=gamma, mass_kg=mass, dynamics=model, step_m=MECH.step_m,
                    merge_s=merge_window_s(CFG))
    if (req, model) in ACCEPTED:
        assert p.ok, p.refusal                    # the cases that must exercise the checks below
    if not p.ok:
        assert p.refusal
        return
    drive, bed = p.commanded, p.desired
    assert drive is not bed and p.drive is not None
    fine = np.linspace(0.0, drive.duration_s, 4 * drive.n)
    x = p.start_m + np.concatenate([drive.x, drive.position(fine)])
    assert MECH.travel_margin_m <= x.min() and x.max() <= MECH.travel_between_switches_m - MECH.travel_margin_m
    v = np.max(np.abs(drive.v))
    assert v <= MECH.max_velocity_mps and v / MECH.step_m <= 1.0 / MECH.min_step_interval_s
    assert np.max(np.abs(drive.a)) <= _torque_limit(mass)
    assert np.max(np.abs(bed.a)) <= min(_torque_limit(mass), MECH.max_acceleration_mps2)
    if p.shaped:   # shaped against the plant: the bed-side reference within its bound, back at the end
        from shakebot_tui.motion.backlash import first_direction
        from shakebot_tui.motion.shaping import TORQUE_SHARE, shaped_steps

        sched = shaped_steps(p.drive, MECH.step_m, model, gamma=gamma,
                             first_dir=first_direction(p.drive, model.backlash_m) or 1,
                             accel_limit_mps2=gamma * TORQUE_SHARE * MECH.torque_acceleration_for(mass))
    else:
        sched = generate_steps(backlash_corrected(p.drive, model.backlash_m), MECH.step_m, gamma=gamma,
                               merge_s=merge_window_s(CFG))
    assert np.array_equal(sched.times_s, p.schedule.times_s) and np.array_equal(sched.dirs, p.schedule.dirs)
