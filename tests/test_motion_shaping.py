"""Step shaping against the identified plant (motion.shaping; issue 23 item 3), judged independently
of the shaper's own arithmetic: the bed-side reference is rebuilt from the schedule with
achievable.through_backlash (the prediction's play operator, not the shaper's), the figures come
from the staircase through the model (achievable.staircase_response) and from the simulator's
true bed (drivers.sim), and plain rounding is the baseline in the same run.

The bounds the module states: the bed-side reference within MAX_ERROR_STEPS of the drive at every
tick, the schedule ends exactly where the drive does (with the gap taken up in the take-up
direction), at most 2 steps per tick (steps at least half a tick apart)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drivers.rigconfig import load_rig
from shakebot_tui.motion.achievable import check_achievable, through_backlash
from shakebot_tui.motion.backlash import backlash_corrected, first_direction
from shakebot_tui.motion.dynamics import PlantModel, compensate
from shakebot_tui.motion.plan import merge_window_s, plan_motion
from shakebot_tui.motion.pulses import cosine_pulse
from shakebot_tui.motion.request import MotionRequest
from shakebot_tui.motion.shaping import MAX_ERROR_STEPS, TICK_S, shaped_steps
from shakebot_tui.motion.stepgen import generate_steps

CFG = load_rig()
STEP = CFG.mechanics.step_m

plants = st.builds(PlantModel, natural_freq_hz=st.floats(12.0, 60.0), damping_ratio=st.floats(0.02, 0.3),
                   lag_s=st.floats(0.0005, 0.01), backlash_m=st.floats(0.0, 1e-4))


def _bed_side(sched, drive, backlash_m, first, gamma=1.0):
    """(tick times, bed-side reference in steps, drive in steps) from the schedule alone."""
    t = np.arange(0.0, drive.duration_s, TICK_S)
    du = through_backlash(sched.dirs, sched.step_m / gamma, backlash_m, first)
    u = np.concatenate([[0.0], np.cumsum(du)])[np.searchsorted(sched.times_s, t + 1e-9, side="right")]
    step_bed = sched.step_m / gamma
    return t, u / step_bed, drive.position(t) / step_bed


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(model=plants, pga=st.floats(0.05, 1.2), kappa=st.floats(0.01, 0.4), gamma=st.floats(0.97, 1.03))
def test_the_bed_side_reference_stays_within_the_bound_and_ends_where_the_drive_does(model, pga, kappa, gamma):
    target = cosine_pulse(pga, kappa)
    if target.peak_displacement_m > 0.3 or target.peak_velocity_mps > 0.5:
        return
    drive = compensate(target, model, step_m=STEP)
    first = first_direction(drive, model.backlash_m) or 1
    sched = shaped_steps(drive, STEP, model, gamma=gamma, first_dir=first)
    _, u, r = _bed_side(sched, drive, model.backlash_m, first, gamma)
    assert np.max(np.abs(u - r)) <= MAX_ERROR_STEPS
    assert sched.net_steps == 0                                    # a pulse ends where it began
    du = through_backlash(sched.dirs, STEP / gamma, model.backlash_m, first)
    assert abs(float(np.sum(du))) <= 1e-12 + 1e-9 * STEP           # and so does the bed side
    assert np.all(np.diff(sched.times_s) >= 0.5 * TICK_S - 1e-12)  # at most 2 steps a tick


@pytest.mark.parametrize("fn,zeta,lag,backlash", [(30.0, 0.06, 0.004, 3e-5), (17.0, 0.03, 0.004, 1e-4),
                                                  (45.0, 0.05, 0.002, 1e-4), (60.0, 0.3, 0.008, 3e-5)])
def test_shaping_beats_rounding_through_the_model_on_slow_small_pulses(fn, zeta, lag, backlash):
    """The ringing of single steps, predicted through the model (the figures the engine shows):
    plain rounding misses 3 % PGA on some of these on every plant; the shaped schedule of the same
    drive is within 3 % on every one, with less than a third of rounding's total error."""
    model = PlantModel(fn, zeta, lag, backlash_m=backlash)
    plain_misses, plain_err, shaped = 0, [], []
    for pga, kappa in [(0.05, 0.1), (0.05, 0.3), (0.1, 0.1), (0.1, 0.3), (0.2, 0.1)]:
        p = plan_motion(MotionRequest("pulse", pga_g=pga, pgv_pga_s=kappa), CFG, gamma=1.0, dynamics=model,
                        step_m=STEP, merge_s=merge_window_s(CFG), shaping=False)
        first = first_direction(p.drive, backlash) or 1
        plain = check_achievable(p.desired, generate_steps(backlash_corrected(p.drive, backlash), STEP,
                                                           merge_s=merge_window_s(CFG)),
                                 model, gamma=1.0, lead_s=p.lead_s, duration_s=p.drive.duration_s, first_dir=first)
        assert plain.pga_error == pytest.approx(p.achievability.pga_error)   # what shaping=False plans
        s = shaped_steps(p.drive, STEP, model, first_dir=first)
        a = check_achievable(p.desired, s, model, gamma=1.0, lead_s=p.lead_s, duration_s=p.drive.duration_s,
                             first_dir=first)
        plain_misses += abs(plain.pga_error) > 0.03
        plain_err.append(abs(plain.pga_error))
        shaped.append(abs(a.pga_error))
    assert plain_misses >= 1 and max(shaped) <= 0.03, (plain_err, shaped)
    assert sum(shaped) < 0.3 * sum(plain_err), (plain_err, shaped)


def test_the_planner_shapes_by_default_and_the_rig_file_can_turn_it_off():
    import dataclasses

    model = PlantModel(30.0, 0.06, 0.004, backlash_m=3e-5)
    req = MotionRequest("pulse", pga_g=0.1, pgv_pga_s=0.1)
    on = plan_motion(req, CFG, gamma=1.0, dynamics=model, step_m=STEP, merge_s=merge_window_s(CFG))
    off_cfg = dataclasses.replace(CFG, fidelity=dataclasses.replace(CFG.fidelity, shaping=False))
    off = plan_motion(req, off_cfg, gamma=1.0, dynamics=model, step_m=STEP, merge_s=merge_window_s(CFG))
    assert on.shaped and not off.shaped
    assert on.achievability.within and not off.achievability.within    # 0.1 g / 0.1 s: the paper's demo
    none = plan_motion(req, CFG, gamma=1.0, step_m=STEP, merge_s=merge_window_s(CFG))
    assert not none.shaped                                               # no plant: nothing to shape against
