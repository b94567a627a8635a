"""Run quality (perception.quality) against constructed signals with known answers, and on the
simulated table: identified trials pass, uncompensated ones on a lightly damped plant are flagged."""

import numpy as np
import pytest

from shakebot_tui.motion.dynamics import zero_phase_lowpass
from shakebot_tui.motion.pulses import cosine_pulse
from shakebot_tui.perception.quality import QualityTolerance, run_quality


def _sampled(target, t0, rate=200.0, scale=1.0, delay=0.0, noise=0.0, seed=0, smooth_hz=None):
    """The target as a sensor at `rate` Hz sees it from rig time t0 (+ delay); smooth_hz: as a
    real bed moves it, without the pulse's end jumps (zero-phase low-pass at that frequency)."""
    t = np.arange(t0 - 0.5, t0 + target.duration_s + 0.5, 1.0 / rate)
    tt, ta = target.t, target.a
    if smooth_hz is not None:
        tt = np.arange(-0.5, target.duration_s + 0.5, 1e-4)
        ta = zero_phase_lowpass(np.interp(tt, target.t, target.a, left=0.0, right=0.0), 1e4, smooth_hz)
    a = scale * np.interp(t - t0 - delay, tt, ta, left=0.0, right=0.0)
    return t, a + np.random.default_rng(seed).normal(0.0, noise, t.size)


def test_a_perfect_copy_scores_perfectly_and_a_delay_is_only_reported():
    tr = cosine_pulse(0.3, 0.1)
    t, a = _sampled(tr, 10.0, delay=0.015)
    q = run_quality(tr.t, tr.a, 10.0, t, a)
    assert q.ok and q.verdict() == "ok"
    assert q.pga_ratio == pytest.approx(1.0, abs=0.01)
    assert q.trac == pytest.approx(1.0, abs=1e-3) and q.rms_error < 0.02 and q.sa_outside == 0.0
    assert q.lag_s == pytest.approx(0.015, abs=0.006)


@pytest.mark.parametrize("delay", [0.0, 0.0025, 0.0113, -0.0071])
def test_a_delay_between_samples_is_found_to_a_fraction_of_one(delay):
    """Half a 200 Hz sample off is 9 degrees at 10 Hz: aligned to the nearest sample only, a
    perfect copy would read several per cent of RMS error (and its peak up to 1.2 % low)."""
    tr = cosine_pulse(0.6, 0.03)
    for t0 in (5.0, 5.0021, 5.0037):                 # where the samples fall on the motion
        t, a = _sampled(tr, t0, delay=delay, smooth_hz=60.0)
        q = run_quality(tr.t, tr.a, t0, t, a)
        assert q.lag_s == pytest.approx(delay, abs=0.0005)
        assert q.rms_error < 0.01 and q.pga_ratio == pytest.approx(1.0, abs=0.003)


def test_a_scaled_copy_has_its_ratio_and_is_flagged_beyond_tolerance():
    tr = cosine_pulse(0.3, 0.1)
    t, a = _sampled(tr, 3.0, scale=1.2)
    q = run_quality(tr.t, tr.a, 3.0, t, a)
    assert q.pga_ratio == pytest.approx(1.2, abs=0.01)
    assert q.trac == pytest.approx(1.0, abs=1e-3)          # the shape is right
    assert q.rms_error == pytest.approx(0.2, abs=0.01)
    assert not q.ok and "PGA ratio 1.2" in q.verdict()
    assert run_quality(tr.t, tr.a, 3.0, t, a, tolerance=QualityTolerance(pga=0.25, rms=0.3, sa=1.0)).ok


def test_noise_lowers_trac_and_no_samples_in_the_motion_is_an_error():
    tr = cosine_pulse(0.3, 0.1)
    t, a = _sampled(tr, 0.0, noise=2.0)
    q = run_quality(tr.t, tr.a, 0.0, t, a)
    assert q.trac < 0.9 and q.rms_error > 0.2
    with pytest.raises(ValueError, match="no samples during the motion"):
        run_quality(tr.t, tr.a, 100.0, t, a)


def test_a_weak_motor_losing_steps_is_flagged_without_a_camera(tmp_path):
    """Issue 13 item 2: a motor with 15 % of its rated torque loses steps on a 0.6 g pulse; with no
    camera the accelerometer's run quality still shows it (the row is flagged with the figures),
    and the simulator confirms steps were lost."""
    import tomllib

    from drivers.rig import build_rig
    from drivers.rigconfig import DEFAULT_RIG, parse_rig
    from shakebot_tui.engine.api import Engine, Home, MotionRequest, RunTrial, SpecimenInfo, TrialCompleted

    with open(DEFAULT_RIG, "rb") as fh:
        data = tomllib.load(fh)
    data["sim"]["start_position_m"] = 0.03
    data["sim"]["truth"]["torque_capacity"] = 0.15
    data["camera"]["enabled"] = False
    rig = build_rig(parse_rig(data, DEFAULT_RIG), realtime=False)
    eng = Engine(rig, data_dir=tmp_path, session_name="weak", use_camera=False)
    try:
        eng.start()
        eng.submit(Home())
        assert eng.wait_idle(60)
        eng.submit(RunTrial(MotionRequest("pulse", pga_g=0.6, pgv_pga_s=0.03), SpecimenInfo("x"), accept_nominal=True))
        assert eng.wait_idle(120)
        rows = [e.row for e in eng.poll_events() if isinstance(e, TrialCompleted)]
        lost = rig.sim.plant.lost_steps
    finally:
        eng.shutdown()
        rig.close()
    assert lost > 0 and rows
    q = rows[0]["run_quality"]
    assert q.startswith("flagged: PGA ratio") and "TRAC" in q and rows[0]["run_pga_ratio"] > 1.5


def test_a_step_output_underrun_flags_the_trial(tmp_path):
    """Issue 13 items 1-2: a refill that comes back a hair after the queued horizon (inside the
    stall tolerance, so the trial goes on) queues steps a little late; the simulated output counts
    the underrun, and the row's run quality says the motion was not played as planned."""
    from shakebot_tui.engine.api import Engine, Home, MotionRequest, RunTrial, TrialCompleted
    from simrig import sim_rig

    rig = sim_rig(0.03)
    eng = Engine(rig, data_dir=tmp_path, session_name="late", use_camera=False)
    late = []

    def hook(info):
        if info.phase == "motion" and info.progress > 0.3 and not late:
            late.append(rig.steps.underruns())
            rig.clock.sleep(rig.config.stepper.lookahead_s + 0.0015)
    try:
        eng.start()
        eng.submit(Home())
        assert eng.wait_idle(60)
        eng.add_chunk_hook(hook)
        eng.submit(RunTrial(MotionRequest("pulse", pga_g=0.3, pgv_pga_s=0.1), accept_nominal=True))
        assert eng.wait_idle(120)
        row = [e.row for e in eng.poll_events() if isinstance(e, TrialCompleted)][0]
        counted = rig.steps.underruns() - late[0]
    finally:
        eng.shutdown()
        rig.close()
    assert counted >= 1 and row["outcome"] == "completed" and row["underruns"] >= 1
    assert "the step output underran" in row["run_quality"] and row["run_quality"].startswith("flagged")
