"""The engine on the simulated rig (fast virtual clock): state machine, trials checked against the
simulator's hidden truth, refusals that move nothing, and the fault-injection matrix.

Faults are injected from a chunk hook (runs in the worker thread between streamed chunks) at 40 %
of the motion, through the simulator's own fault API (switch, e-stop, alarm, sensors), so the
engine must detect them the way it would on hardware: input callbacks, polling, sensor health.
"""

import tomllib
from pathlib import Path

import numpy as np
import pytest

from drivers.rig import build_rig
from shakebot_tui.engine.api import (
    Abort, Acknowledge, Engine, Faulted, Home, HomingDone, InterlockPolicy, MotionRequest, MoveTo, Refused,
    RunTrial, SetResponse, SpecimenInfo, State, StateChanged, TrialCompleted,
)
from shakebot_tui.motion.pulses import cosine_parameters, cosine_pulse
from shakebot_tui.storage.session import read_timeseries, read_trials
from simrig import sim_rig

DATA = Path(__file__).parent / "data"
PGA, KAPPA = 0.3, 0.1
PULSE = RunTrial(MotionRequest("pulse", pga_g=PGA, pgv_pga_s=KAPPA), SpecimenInfo("rock-1", 0.5, 15.0),
                 accept_nominal=True)


@pytest.fixture
def rig():
    r = sim_rig()
    yield r
    r.close()


def _engine(rig, tmp_path, **kw):
    kw.setdefault("use_camera", False)  # tag perception is slow on the fast clock: its own tests
    eng = Engine(rig, data_dir=tmp_path, session_name=kw.pop("session_name", "t"), **kw)
    eng.start()
    return eng


@pytest.fixture
def engine(rig, tmp_path):
    eng = _engine(rig, tmp_path)
    yield eng
    eng.shutdown()


def _do(eng, cmd, timeout=60.0):
    eng.submit(cmd)
    assert eng.wait_idle(timeout), "engine did not finish the command"
    return eng.poll_events()


def _home(eng):
    evs = _do(eng, Home())
    done = [e for e in evs if isinstance(e, HomingDone)]
    assert done and done[-1].ok, evs
    assert eng.state is State.READY
    return evs


def _completed(evs):
    rows = [e for e in evs if isinstance(e, TrialCompleted)]
    assert len(rows) == 1, evs
    return rows[0]


# ------------------------------------------------------------------------------------------ trials

def test_trial_follows_the_state_machine_and_moves_the_true_bed(rig, engine):
    evs = _home(engine)
    assert [(e.old, e.new) for e in evs if isinstance(e, StateChanged)] == [
        (State.IDLE, State.HOMING), (State.HOMING, State.READY)]
    t_before = rig.clock.now()
    evs = _do(engine, PULSE)
    assert [(e.old, e.new) for e in evs if isinstance(e, StateChanged)] == [
        (State.READY, State.RUNNING), (State.RUNNING, State.READY)]
    done = _completed(evs)
    row = done.row
    p = cosine_parameters(PGA, KAPPA)
    assert row["trial"] == 1 and row["outcome"] == "completed" and row["reason"] is None
    assert row["amplitude_m"] == pytest.approx(p["amplitude_m"], rel=1e-6)
    assert row["frequency_hz"] == pytest.approx(p["frequency_hz"], rel=1e-6)
    assert row["specimen"] == "rock-1" and row["yaw_deg"] == 15.0 and row["nominal_calibration"] is True
    assert row["underruns"] == 0
    # Independent truth: the simulated bed really made the pulse (2A peak-to-peak, within the hidden
    # belt factor and dynamics), from the start the engine chose, and came back to rest there.
    t = np.arange(t_before, rig.clock.now(), 1e-3)
    x = rig.sim.true_position(t)
    start = row["start_m"]
    lo, hi = rig.config.mechanics.travel_margin_m, rig.config.mechanics.travel_between_switches_m
    assert lo < start < hi - lo
    # bed coordinate = step count x nominal step; the truth moves by the hidden belt factor per step
    belt = rig.sim.true_step_m / rig.config.mechanics.step_m
    true_start = float(rig.sim.plant.limits.left_trip_m) + start * belt
    assert np.max(x) - true_start == pytest.approx(2 * p["amplitude_m"] * belt, rel=0.01)
    assert x[-1] == pytest.approx(true_start, abs=2e-4)
    # the time series on disk agrees with the trajectory the engine meant to play
    ts = read_timeseries(Path(engine.session.path) / row["timeseries"])
    m = ts["t_s"] >= 0
    want = start + cosine_pulse(PGA, KAPPA).position(ts["t_s"][m])
    assert np.max(np.abs(ts["commanded_m"][m] - want)) < 1e-9
    assert np.max(np.abs(ts["stepped_m"][m] - want)) <= 0.5 * rig.config.mechanics.step_m + 1e-12
    assert ts["t_s"][0] < -0.4  # the still baseline (0.5 s) precedes the motion
    # the row on disk is the event's row; session.toml names the rig, calibration and specimen
    assert read_trials(engine.session.path) == [row]
    meta = tomllib.loads((Path(engine.session.path) / "session.toml").read_text())
    assert meta["rig"]["name"] == rig.config.name and meta["rig"]["mechanics"]["pulley_radius_m"] == 0.02591
    assert meta["calibration"]["nominal"] is True
    assert meta["specimen"] == {"name": "rock-1", "mass_kg": 0.5, "yaw_deg": 15.0}
    assert done.report["specimen_response"] in ("toppled", "balanced")


def test_set_response_and_telemetry(engine):
    _home(engine)
    row = _completed(_do(engine, PULSE)).row
    _do(engine, SetResponse(row["trial"], "toppled"))
    assert read_trials(engine.session.path)[0]["response"] == "toppled"
    evs = _do(engine, SetResponse(7, "balanced"))
    assert any(isinstance(e, Refused) and "not recorded" in e.reason for e in evs)
    snap = engine.telemetry.snapshot()
    assert snap.state is State.READY and snap.homed and snap.trial_number == 1
    assert snap.position_m == pytest.approx(row["start_m"], abs=1e-3)
    tr = engine.telemetry.traces()
    assert set(tr) == {"t", "commanded", "measured", "velocity", "acceleration"}
    assert tr["t"].size > 10 and np.all(np.diff(tr["t"]) >= 0)
    peak_v = 2 * np.pi * cosine_parameters(PGA, KAPPA)["frequency_hz"] * cosine_parameters(PGA, KAPPA)["amplitude_m"]
    assert np.nanmax(np.abs(tr["velocity"])) == pytest.approx(peak_v, rel=0.05)


def _refused(evs, text):
    r = [e for e in evs if isinstance(e, Refused)]
    assert r, f"expected a refusal containing {text!r}, got {evs}"
    assert text in r[-1].reason, r[-1].reason


def test_bad_requests_are_refused_and_nothing_moves(rig, engine, tmp_path):
    e0 = rig.steps.steps_emitted()
    _refused(_do(engine, PULSE), "not possible while the engine is idle")
    assert rig.steps.steps_emitted() == e0
    _home(engine)
    e0 = rig.steps.steps_emitted()
    x0 = float(rig.sim.true_position(rig.clock.now()))
    no_cal = RunTrial(PULSE.motion, PULSE.specimen, accept_nominal=False)
    _refused(_do(engine, no_cal), "no calibration")
    too_big = RunTrial(MotionRequest("pulse", pga_g=1.0, pgv_pga_s=0.5), accept_nominal=True)
    _refused(_do(engine, too_big), "does not fit the rig")
    heavy = RunTrial(PULSE.motion, SpecimenInfo("lead", 3.0), accept_nominal=True)
    _refused(_do(engine, heavy), "exceeds this rig's maximum")
    missing = RunTrial(MotionRequest("record", record_path=str(tmp_path / "nope.AT2")), accept_nominal=True)
    _refused(_do(engine, missing), "record file not found")
    bad = tmp_path / "bad.AT2"
    bad.write_text("not an accelerogram\n")
    _refused(_do(engine, RunTrial(MotionRequest("record", record_path=str(bad)), accept_nominal=True)),
             "cannot read record")
    _refused(_do(engine, MoveTo(0.5)), "outside the usable travel")
    _refused(_do(engine, Acknowledge()), "no fault to acknowledge")
    with pytest.raises(ValueError, match="not an engine command"):
        engine.submit("run please")
    with pytest.raises(ValueError, match="pga_g"):
        engine.submit(RunTrial(MotionRequest("pulse", pga_g=float("nan"), pgv_pga_s=0.1)))
    assert rig.steps.steps_emitted() == e0
    assert float(rig.sim.true_position(rig.clock.now())) == pytest.approx(x0, abs=1e-9)
    assert read_trials(engine.session.path) == []
    assert engine.state is State.READY


def test_operator_abort_records_and_keeps_ready(rig, engine):
    _home(engine)
    fired = []

    def hook(info):
        if info.phase == "motion" and info.progress >= 0.3 and not fired:
            fired.append(info.steps_emitted)
            engine.submit(Abort())
    engine.add_chunk_hook(hook)
    evs = _do(engine, PULSE)
    row = _completed(evs).row
    assert row["outcome"] == "aborted" and row["reason"].startswith("operator abort (brought to rest over ")
    assert (State.RUNNING, State.STOPPING) in [(e.old, e.new) for e in evs if isinstance(e, StateChanged)]
    assert engine.state is State.READY
    # the planned steps up to the abort (at most one chunk after the hook, at the pulse's peak
    # step rate), then the ramp's own steps: no more
    st = engine._worker.mover.motion_stats
    peak_rate = cosine_parameters(PGA, KAPPA)["pgv_mps"] / rig.config.mechanics.step_m
    after = rig.steps.steps_emitted() - fired[0]
    assert st.ramp_steps > 0 and st.ramp_steps < after <= st.ramp_steps + peak_rate * (engine._worker.policy.chunk_s + 0.002)


def test_move_to_reaches_the_true_position(rig, engine):
    _home(engine)
    _do(engine, MoveTo(0.2))
    assert engine.state is State.READY
    true_x = float(rig.sim.true_position(rig.clock.now()))
    # the bed coordinate is the step count x nominal step; the hidden belt factor scales the truth
    belt = rig.sim.true_step_m / rig.config.mechanics.step_m
    x_left = float(rig.sim.plant.limits.left_trip_m)
    assert true_x - x_left == pytest.approx(0.2 * belt, abs=1e-3)


# ------------------------------------------------------------------- camera / perception

def test_trial_with_tag_perception_measures_the_bed(rig, tmp_path):
    """The camera path: tags tracked during the trial, measured position in the time series and
    telemetry, achieved peaks from perception close to the simulator's truth."""
    eng = _engine(rig, tmp_path, use_camera=True)
    try:
        _home(eng)
        done = _completed(_do(eng, PULSE))
    finally:
        eng.shutdown()
    row = done.row
    assert row["outcome"] == "completed"
    rep = done.report["perception"]
    assert rep is not None and rep.n_camera > 100
    p = cosine_parameters(PGA, KAPPA)
    belt = rig.sim.true_step_m / rig.config.mechanics.step_m   # the truth the camera sees
    assert row["achieved_pgd_m"] == pytest.approx(2 * p["amplitude_m"] * belt, rel=0.02)
    assert row["achieved_pgv_mps"] == pytest.approx(p["pgv_mps"] * belt, rel=0.03)
    ts = read_timeseries(Path(eng.session.path) / row["timeseries"])
    m = np.isfinite(ts["measured_m"])
    assert m.sum() > 100
    # measured (camera: latency, nominal calibration) vs commanded: well inside the deviation
    # tolerance (no false trips) and close on average
    err = ts["measured_m"][m] - ts["commanded_m"][m]
    assert np.max(np.abs(err)) < 0.8 * InterlockPolicy().position_tolerance_m
    assert 0.0 < rep.latency_s < 0.05   # frames show the bed one camera latency earlier
    assert np.sqrt(np.mean(err ** 2)) < 3e-3


def test_position_deviation_faults_when_the_bed_cannot_follow(rig, tmp_path):
    """A hidden overload (200 kg on the bed: the motor loses steps) is only visible to the camera:
    the position-deviation interlock must stop the trial."""
    eng = _engine(rig, tmp_path, use_camera=True)
    shot = {}

    def hook(info):
        if info.phase == "motion" and info.progress >= 0.2 and not shot:
            shot.update(steps=info.steps_emitted)
            rig.sim.set_payload_mass(200.0)
    try:
        _home(eng)
        eng.add_chunk_hook(hook)
        evs = _do(eng, PULSE)
        assert shot
        row = _completed(evs).row
        assert row["outcome"] == "aborted" and row["reason"].startswith("position_deviation"), row["reason"]
        assert eng.state is State.FAULTED
        la = rig.config.stepper.lookahead_s
        peak_rate = cosine_parameters(PGA, KAPPA)["pgv_mps"] / rig.config.mechanics.step_m
        assert rig.steps.steps_emitted() - shot["steps"] <= peak_rate * (la + 0.1)
    finally:
        eng.shutdown()



def test_calibration_step_and_gamma_drive_the_steps(rig, tmp_path):
    """A (non-nominal) calibration is used without accept_nominal, and its step size and gamma are
    what the step schedule is made of: with step_m = the simulator's hidden true step and gamma =
    1.02, the TRUE bed excursion is 1.02 x the desired one (the nominal step would add the hidden
    belt factor instead)."""
    from shakebot_tui.calibration.record import CalibrationRecord, Fit

    true_step = rig.sim.true_step_m
    cal = CalibrationRecord.nominal_for(rig.config).updated(
        step=Fit(true_step, (0.0, 0.0), 2, 5e-4), gamma=Fit(1.02, (0.0,), 1, 5e-4))
    assert not cal.nominal
    eng = _engine(rig, tmp_path, calibration=cal)
    try:
        _home(eng)
        cmd = RunTrial(PULSE.motion, PULSE.specimen, accept_nominal=False)
        t_before = rig.clock.now()
        row = _completed(_do(eng, cmd)).row
    finally:
        eng.shutdown()
    assert row["outcome"] == "completed" and row["nominal_calibration"] is False
    assert row["calibration_id"] == cal.id
    t = np.arange(t_before, rig.clock.now(), 1e-3)
    x = rig.sim.true_position(t)
    true_start = float(rig.sim.plant.limits.left_trip_m) + row["start_m"]
    p = cosine_parameters(PGA, KAPPA)
    assert np.max(x) - true_start == pytest.approx(1.02 * 2 * p["amplitude_m"], rel=0.003)
    meta = tomllib.loads((Path(eng.session.path) / "session.toml").read_text())
    assert meta["calibration"]["id"] == cal.id and meta["calibration"]["gamma"] == 1.02


def test_abort_during_homing_leaves_idle_without_fault(rig, engine):
    import time

    engine.submit(Home())
    deadline = time.monotonic() + 10
    while engine.state is not State.HOMING and time.monotonic() < deadline:
        time.sleep(0.001)
    assert engine.state is State.HOMING
    engine.submit(Abort())
    assert engine.wait_idle(30)
    evs = engine.poll_events()
    done = [e for e in evs if isinstance(e, HomingDone)]
    assert done and not done[-1].ok and "aborted" in done[-1].message
    assert engine.state is State.IDLE and not engine.telemetry.snapshot().homed
    assert not [e for e in evs if isinstance(e, Faulted)]
    _home(engine)   # and it can be homed again


def test_jogs(rig, engine):
    from shakebot_tui.engine.api import JOG_UNHOMED_MAX_M, Jog

    e0 = rig.steps.steps_emitted()
    _refused(_do(engine, Jog(0.05)), "not homed")
    assert rig.steps.steps_emitted() == e0
    x0 = float(rig.sim.true_position(rig.clock.now()))
    _do(engine, Jog(JOG_UNHOMED_MAX_M))          # a short jog is allowed before homing
    assert engine.state is State.IDLE
    belt = rig.sim.true_step_m / rig.config.mechanics.step_m
    assert float(rig.sim.true_position(rig.clock.now())) - x0 == pytest.approx(JOG_UNHOMED_MAX_M * belt, abs=2e-4)
    _home(engine)
    _do(engine, Jog(0.05))
    snap = engine.telemetry.snapshot()
    assert engine.state is State.READY
    assert snap.position_m == pytest.approx(rig.config.mechanics.travel_margin_m + 0.05, abs=1e-4)
    # a jog past the usable travel stops at its end, in whole steps (issue 14 item 5: h, ->, <- was
    # refused as 'x = 10.0 mm outside [10.0, 375.0] mm': 5 mm is 61 steps = 4.97 mm)
    lo = rig.config.mechanics.travel_margin_m
    _do(engine, Jog(-0.2))
    assert engine.state is State.READY
    step = rig.config.mechanics.step_m
    assert lo - 1e-9 <= engine.telemetry.snapshot().position_m < lo + step
    _refused(_do(engine, Jog(-0.005)), "at the left end of the usable travel")
    _do(engine, Jog(0.005))
    _do(engine, Jog(-0.005))
    assert engine.state is State.READY and engine.telemetry.snapshot().position_m >= lo - 1e-9


def test_a_new_engine_on_a_rig_homed_at_rest_starts_ready_and_lands_where_the_old_one_would(tmp_path):
    """New session, same rig: no re-homing when the old engine stopped at rest without a fault;
    the step count is still the bed coordinate (checked against the simulator's true position)."""
    rig = build_rig(None, realtime=False)
    try:
        old = Engine(rig, data_dir=tmp_path, session_name="first", use_camera=False)
        old.start()
        old.submit(Home())
        assert old.wait_idle(60)
        old.submit(MoveTo(0.1))
        assert old.wait_idle(60)
        old.shutdown()
        assert old.homed_at_rest
        new = Engine(rig, data_dir=tmp_path, session_name="second", use_camera=False, homed=True)
        new.start()
        try:
            assert new.state is State.READY
            snap = new.telemetry.snapshot()  # what the UI shows before anything happens
            assert snap.state is State.READY and snap.homed and snap.position_m == pytest.approx(0.1, abs=1e-4)
            new.submit(MoveTo(0.25))
            assert new.wait_idle(60)
            assert new.state is State.READY
            x_true = float(rig.sim.true_position(np.array([rig.clock.now()]))[0])
            # the true bed is where the left switch (x = 0) + 0.25 m puts it, to a step and the belt
            assert x_true == pytest.approx(0.25 * rig.sim.true_step_m / rig.config.mechanics.step_m, abs=2e-4)
            new.estop("test")
            assert new.wait_idle(10)
        finally:
            new.shutdown()
        assert not new.homed_at_rest  # faulted: the next engine must home again
    finally:
        rig.close()
