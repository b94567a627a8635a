"""Trials with an identified plant on a lightly damped simulated table (hidden 24 Hz / 0.06 / 5 ms
with 30 um of backlash): the engine plays the compensated drive, the true bed (rig.sim) follows
the target, the row says so, and what the rig cannot make is refused before anything moves; a
motion it is predicted to miss is played only once accepted, with the prediction in the row."""

import numpy as np
import pytest

from shakebot_tui.calibration.procedures import run_calibration
from shakebot_tui.engine.api import (
    Engine, Home, HomingDone, MotionRequest, Refused, RunTrial, SpecimenInfo, TrialCompleted,
)
from shakebot_tui.motion.dynamics import COMPARE_LOWPASS_HZ, target_acceleration_on, zero_phase_lowpass
from shakebot_tui.motion.pulses import cosine_pulse
from shakebot_tui.storage.session import read_trials
from simrig import sim_rig

TRUTH = dict(natural_freq_hz=24.0, damping_ratio=0.06, driver_lag_s=0.005, belt_factor=1.0, backlash_m=3e-5)


def _rig(**kw):
    return sim_rig(0.03, truth=TRUTH, camera=False, **kw)


@pytest.fixture(scope="module")
def identified(tmp_path_factory):
    d = tmp_path_factory.mktemp("cal")
    rig = _rig()
    try:
        return run_calibration(rig, "identify", data_dir=d).record
    finally:
        rig.close()


def _run(eng, cmd, timeout=120.0):
    eng.submit(cmd)
    assert eng.wait_idle(timeout)
    return eng.poll_events()


def _trial(tmp_path, calibration, pga, kappa, rig_kw=None, **cmd):
    rig = _rig(**(rig_kw or {}))
    eng = Engine(rig, data_dir=tmp_path, session_name="c", calibration=calibration, use_camera=False)
    eng.start()
    try:
        assert [e for e in _run(eng, Home()) if isinstance(e, HomingDone)][-1].ok
        steps0 = rig.steps.steps_emitted()
        t_before = rig.clock.now()
        evs = _run(eng, RunTrial(MotionRequest("pulse", pga_g=pga, pgv_pga_s=kappa),
                                 SpecimenInfo("glued", 0.0, 0.0), accept_nominal=True, **cmd))
        t_after = rig.clock.now()
        ts, a = rig.sim.true_acceleration(t_before, t_after)
        return evs, ts, a, rig.steps.steps_emitted() - steps0, read_trials(eng.session.path)
    finally:
        eng.shutdown()
        rig.close()


def _true_pga_ratio(ts, a, pga, kappa):
    """True LP PGA over the target's, the target aligned at the true motion's onset is not needed:
    peaks of zero-phase low-passed signals compare whatever the alignment."""
    target = cosine_pulse(pga, kappa)
    fs = 1.0 / (ts[1] - ts[0])
    t = np.arange(-0.3, target.duration_s + 0.3, 1.0 / fs)
    want = np.max(np.abs(zero_phase_lowpass(target_acceleration_on(t, target), fs, COMPARE_LOWPASS_HZ)))
    return float(np.max(np.abs(zero_phase_lowpass(a, fs, COMPARE_LOWPASS_HZ))) / want)


def test_identified_trial_delivers_the_target_on_the_true_bed(tmp_path, identified):
    assert identified.dynamics.natural_freq_hz == pytest.approx(24.0, rel=0.03)
    assert identified.dynamics.backlash_m == pytest.approx(3e-5, rel=0.2)
    evs, ts, a, _, rows = _trial(tmp_path / "a", identified, 0.6, 0.02)
    assert [e for e in evs if isinstance(e, TrialCompleted)], evs
    assert rows[-1]["compensation"] == "identified"
    assert _true_pga_ratio(ts, a, 0.6, 0.02) == pytest.approx(1.0, abs=0.03)
    # the console's own run quality (accelerometer) agrees
    assert rows[-1]["run_quality"] == "ok", rows[-1]
    assert rows[-1]["run_pga_ratio"] == pytest.approx(1.0, abs=0.06) and rows[-1]["run_trac"] > 0.95


def test_uncompensated_trial_overshoots_and_says_why(tmp_path):
    evs, ts, a, _, rows = _trial(tmp_path / "b", None, 0.6, 0.02)
    assert rows[-1]["compensation"] == "none (plant not identified)"
    true_ratio = _true_pga_ratio(ts, a, 0.6, 0.02)
    assert true_ratio > 1.15     # what the compensation removes
    assert rows[-1]["run_quality"].startswith("flagged: PGA ratio"), rows[-1]
    assert rows[-1]["run_pga_ratio"] == pytest.approx(true_ratio, abs=0.08)   # measured as it is


def test_a_motion_the_rig_cannot_resolve_is_refused_before_it_moves(tmp_path, identified):
    evs, ts, a, steps, rows = _trial(tmp_path / "c", identified, 0.05, 0.01)
    refused = [e for e in evs if isinstance(e, Refused)]
    assert refused and "resolution" in refused[0].reason and "steps of" in refused[0].reason
    assert steps == 0 and rows == []


MISSED = (0.05, 0.1)   # 120 steps of 81 um at 0.05 g: rounded, each step rings the 24 Hz table past 3 %
ROUNDED = {"fidelity": {"shaping": False}}   # a rig file that turns step shaping off


def _true_pga_error(evs, ts, a, pga, kappa):
    """The true bed's PGA error over the motion's own window (not the positioning moves)."""
    t0 = [e for e in evs if isinstance(e, TrialCompleted)][0].report["stream"]["t_start"]
    during = (ts > t0 - 0.05) & (ts < t0 + 0.5 + cosine_pulse(pga, kappa).duration_s + 0.6)
    return _true_pga_ratio(ts[during], a[during], pga, kappa) - 1.0


def test_a_predicted_miss_is_refused_unasked_and_played_once_accepted_with_the_prediction_recorded(
        tmp_path, identified):
    evs, _, _, steps, rows = _trial(tmp_path / "d", identified, *MISSED, rig_kw=ROUNDED)
    refused = [e for e in evs if isinstance(e, Refused)]
    assert refused and "predicted to miss: PGA" in refused[0].reason and "--accept-miss" in refused[0].reason
    assert steps == 0 and rows == []                      # nothing moved, nothing written
    evs, ts, a, steps, rows = _trial(tmp_path / "e", identified, *MISSED, rig_kw=ROUNDED, accept_miss=True)
    assert [e for e in evs if isinstance(e, TrialCompleted)] and steps > 0
    row = rows[-1]
    assert row["predicted_fidelity"].startswith("miss accepted: PGA") and row["stepping"] == "rounded"
    # the prediction recorded before the shake agrees with the simulator's truth after it
    true_err = _true_pga_error(evs, ts, a, *MISSED)
    assert true_err > 0.03 and row["predicted_pga_error"] == pytest.approx(true_err, abs=0.02)
    assert row["predicted_rms_error"] > 0


def test_shaped_steps_deliver_what_rounded_steps_miss_on_the_true_bed(tmp_path, identified):
    evs, ts, a, _, rows = _trial(tmp_path / "s", identified, *MISSED)     # the rig's default: shaped
    row = rows[-1]
    assert row["stepping"] == "shaped" and row["predicted_fidelity"] == "within"
    true_err = _true_pga_error(evs, ts, a, *MISSED)
    assert abs(true_err) <= 0.03 and row["predicted_pga_error"] == pytest.approx(true_err, abs=0.01)


def test_strict_refuses_a_predicted_miss_even_when_accepted_and_within_is_recorded(tmp_path, identified):
    evs, _, _, steps, _ = _trial(tmp_path / "f", identified, *MISSED, rig_kw=ROUNDED, accept_miss=True, strict=True)
    refused = [e for e in evs if isinstance(e, Refused)]
    assert refused and refused[0].reason.startswith("strict fidelity") and steps == 0
    _, _, _, _, rows = _trial(tmp_path / "g", identified, 0.6, 0.02, strict=True)
    assert rows[-1]["predicted_fidelity"] == "within" and abs(rows[-1]["predicted_pga_error"]) <= 0.03
