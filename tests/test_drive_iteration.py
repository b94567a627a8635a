"""Drive iteration on simulated tables with a mis-identified plant (26 Hz / 0.15 / 6 ms for a
true 30 Hz / 0.06 / 4 ms, and others; the steps rounded, [fidelity] shaping = false, so a first
pass misses as it did before shaping made most first passes land within): it converges (the true bed PGA, read from the simulator,
ends within the fidelity tolerance), stops (within tolerance or out of passes), keeps the best
pass last (never worse than the first), keeps every iterated drive in the session, and a kept
drive replays as it was played."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from shakebot_tui.calibration.record import CalibrationRecord, Fit
from shakebot_tui.engine.api import Engine, Home, MotionRequest, RunTrial, SpecimenInfo, TrialCompleted
from shakebot_tui.experiments.iterate import IterationError, iterate, within
from shakebot_tui.motion.dynamics import COMPARE_LOWPASS_HZ, PlantModel, target_acceleration_on, zero_phase_lowpass
from shakebot_tui.motion.pulses import cosine_pulse
from shakebot_tui.storage.session import read_timeseries
from simrig import sim_rig

MOTION = MotionRequest("pulse", pga_g=0.6, pgv_pga_s=0.03)
ROUNDED = {"shaping": False}


def true_pga_ratio(rig, t0: float, t1: float, motion: MotionRequest = MOTION) -> float:
    """The simulator's true bed PGA between rig times t0 and t1 over the target's, both through
    the same 25 Hz zero-phase low-pass."""
    ts, a = rig.sim.true_acceleration(t0, t1)
    fs = 1.0 / (ts[1] - ts[0])
    target = cosine_pulse(motion.pga_g, motion.pgv_pga_s)
    t = np.arange(-0.3, target.duration_s + 0.3, 1.0 / fs)
    want = np.max(np.abs(zero_phase_lowpass(target_acceleration_on(t, target), fs, COMPARE_LOWPASS_HZ)))
    return float(np.max(np.abs(zero_phase_lowpass(a, fs, COMPARE_LOWPASS_HZ))) / want)


def _table(tmp_path, rig, model: PlantModel, motion: MotionRequest = MOTION):
    """(engine, calibration with `model` as the identified plant, one(drive) -> row, truth list)."""
    base = CalibrationRecord.nominal_for(rig.config)
    step = Fit(value=rig.sim.true_step_m, residuals=(0.0,) * 3, samples=3, tolerance_m=5e-4)
    cal = dataclasses.replace(base.updated(step=step), dynamics=model)
    eng = Engine(rig, data_dir=tmp_path, session_name="it", calibration=cal, use_camera=False)
    eng.start()
    eng.submit(Home())
    assert eng.wait_idle(60)
    eng.poll_events()
    truth: list[float] = []

    def one(drive):
        t0 = rig.clock.now()
        eng.submit(RunTrial(motion, SpecimenInfo("dummy", 0.0), accept_nominal=True, drive=drive))
        assert eng.wait_idle(120)
        events = eng.poll_events()
        rows = [e.row for e in events if isinstance(e, TrialCompleted)]
        assert rows, f"the pass was refused: {events}"
        truth.append(true_pga_ratio(rig, t0, rig.clock.now(), motion))
        return dict(rows[0])

    return eng, cal, one, truth


@pytest.fixture
def setup(tmp_path):
    rig = sim_rig(0.03, fidelity=ROUNDED)
    eng, cal, one, truth = _table(tmp_path, rig, PlantModel(26.0, 0.15, 0.006, backlash_m=3e-5))
    yield rig, eng, cal, one, truth
    eng.shutdown()
    rig.close()


@pytest.mark.parametrize("plant, model, motion", [
    ((30.0, 0.06, 0.004), PlantModel(26.0, 0.3, 0.008, backlash_m=3e-5), MOTION),
    ((38.0, 0.2, 0.002), PlantModel(32.0, 0.45, 0.005, backlash_m=3e-5), MotionRequest("pulse", pga_g=0.6, pgv_pga_s=0.03)),
    ((22.0, 0.05, 0.006), PlantModel(25.0, 0.12, 0.008, backlash_m=3e-5), MotionRequest("pulse", pga_g=0.8, pgv_pga_s=0.03)),
])
def test_iteration_converges_on_a_table_the_model_misjudges(tmp_path, plant, model, motion):
    """Hidden plants the model is 10-16 % off in resonance (and far off in damping and lag): pass 1
    misses, the refitted model brings the pass within tolerance in at most 3 passes, and the
    simulator's true bed PGA is then within the bench's 3 % (and closer than pass 1's)."""
    from drivers.rig import build_rig
    from shakebot_tui.benchmarks.fidelity import rig_config

    cfg = rig_config(*plant)
    rig = build_rig(dataclasses.replace(cfg, fidelity=dataclasses.replace(cfg.fidelity, shaping=False)), realtime=False)
    eng, cal, one, truth = _table(tmp_path, rig, model, motion)
    try:
        res = iterate(one, motion, rig.config, cal, Path(eng.session.path), passes=3)
    finally:
        eng.shutdown()
        rig.close()
    print(f"\n{plant}: true PGA error {truth[0] - 1:+.1%} -> {truth[-1] - 1:+.1%} in {len(truth)} passes")
    assert not within(res.rows[0]), "pass 1 was already within: the case tests nothing"
    assert res.converged and len(res.rows) <= 3, res.reason
    assert abs(truth[-1] - 1.0) <= 0.03 and abs(truth[-1] - 1.0) < abs(truth[0] - 1.0)


def test_iteration_keeps_the_best_pass_and_its_drives(setup):
    from shakebot_tui.experiments.iterate import _score

    rig, eng, cal, one, truth = setup
    res = iterate(one, MOTION, rig.config, cal, Path(eng.session.path), passes=4)
    played = res.rows if res.converged else res.rows[:-1]
    assert 1 <= len(played) <= 4
    assert not within(res.rows[0])                       # the wrong model misses on pass 1
    best = res.rows[-1]
    assert _score(best) <= _score(res.rows[0]) and _score(best) == min(_score(r) for r in played)
    assert res.converged == within(best)
    for r in played[1:]:
        assert r["compensation"].startswith("identified, iterated x") and r["drive"]
        drive = read_timeseries(Path(eng.session.path) / r["drive"])
        assert drive["t_s"][0] < 0.0 and set(drive) == {"t_s", "x_m", "v_mps", "a_mps2"}
    assert all(abs(v - 1.0) < 0.1 for v in truth)         # the true bed stayed near the target


def test_iteration_stops_when_the_passes_run_out(setup):
    rig, eng, cal, one, _ = setup
    res = iterate(one, MOTION, rig.config, cal, Path(eng.session.path), passes=1)
    assert not res.converged and res.reason == "not within tolerance after 1 pass(es)"
    assert len(res.rows) == 1


def test_iteration_needs_an_identified_plant(setup):
    rig, eng, cal, one, _ = setup
    with pytest.raises(IterationError, match="calibrate identify"):
        iterate(one, MOTION, rig.config, dataclasses.replace(cal, dynamics=None), Path(eng.session.path), passes=3)
    with pytest.raises(IterationError, match=r"\[1, 20\]"):
        iterate(one, MOTION, rig.config, cal, Path(eng.session.path), passes=0)


def test_run_motion_iterate_reports_its_passes(tmp_path, capsys):
    import json

    from drivers.rigconfig import load_rig
    from shakebot_tui import cli
    from shakebot_tui.calibration.record import save

    cfg = load_rig(None)
    base = CalibrationRecord.nominal_for(cfg)
    step = Fit(value=cfg.mechanics.step_m * 1.0037, residuals=(0.0,) * 3, samples=3, tolerance_m=5e-4)
    save(dataclasses.replace(base.updated(step=step), dynamics=PlantModel(26.0, 0.15, 0.006, backlash_m=3e-5)),
         tmp_path)
    from drivers.rigconfig import DEFAULT_RIG

    rig_file = tmp_path / "rig.toml"          # rounded steps: the first pass misses (module doc)
    rig_file.write_text(DEFAULT_RIG.read_text().replace("shaping = true ", "shaping = false"))
    rc = cli.main(["run-motion", "pulse", "--pga", "0.6", "--pgv-pga", "0.03", "--iterate", "1", "--json",
                   "--data", str(tmp_path), "--no-camera", "--rig", str(rig_file)])
    out = json.loads(capsys.readouterr().out)
    assert rc == 3 and not out["converged"] and len(out["passes"]) == 1
    assert out["row"]["compensation"] == "identified"


def test_an_iterated_drive_replays_as_played_from_a_profile(setup, tmp_path):
    """The last pass's drive-NNNN.csv named in a profile's [[trials]] is stepped as it was played
    (run quality as that pass's), and the replay's own profile.toml keeps a drive of its own."""
    from shakebot_tui.experiments.profile import load_profile
    from shakebot_tui.experiments.runner import run_profile

    rig, eng, cal, one, truth = setup
    res = iterate(one, MOTION, rig.config, cal, Path(eng.session.path), passes=3)
    kept = [r for r in res.rows if r.get("drive")]
    assert kept, "no pass was played from an iterated drive"
    drive_file = Path(eng.session.path) / kept[-1]["drive"]
    prof = tmp_path / "replay.toml"
    prof.write_text(f'name = "replay"\n[specimen]\nname = "dummy"\n\n[[trials]]\npga_g = 0.6\n'
                    f'pgv_pga_s = 0.03\ndrive = "{drive_file}"\n')
    profile = load_profile(prof)
    assert profile.motions[0].drive_path == str(drive_file)
    t0 = rig.clock.now()
    out = run_profile(eng, rig.config, profile, responder=lambda row, rep: "unknown", accept_nominal=True,
                      gamma=cal.gamma, dynamics=cal.dynamics)
    row = out.rows[-1]
    assert row["compensation"].startswith("identified, iterated") and row["drive"]
    # the true bed repeats the kept pass (the accelerometer's own figure moves by about 1 % with
    # where its 200 Hz samples fall on the motion)
    kept_truth = truth[[r["trial"] for r in res.rows].index(kept[-1]["trial"])]
    assert true_pga_ratio(rig, t0, rig.clock.now()) == pytest.approx(kept_truth, abs=0.005)
    assert row["run_pga_ratio"] == pytest.approx(kept[-1]["run_pga_ratio"], abs=0.02)
    saved = load_profile(out.saved_profile)        # the replay's profile replays its own copy
    assert Path(saved.motions[0].drive_path).parent == out.session_dir
    assert "drive = \"drive-" in out.saved_profile.read_text()


def test_a_bad_drive_in_a_profile_names_the_key(tmp_path):
    from drivers.validate import ConfigError
    from shakebot_tui.experiments.profile import load_profile

    bad = tmp_path / "drive-0001.csv"
    bad.write_text("t_s,x_m\n0,0\n")
    prof = tmp_path / "p.toml"
    prof.write_text('name = "p"\n[[trials]]\npga_g = 0.3\npgv_pga_s = 0.1\ndrive = "drive-0001.csv"\n')
    with pytest.raises(ConfigError, match=r"trials\[0\]\.drive|drive"):
        load_profile(prof)


def test_a_profile_with_iterate_plays_each_motion_from_its_iterated_drive(setup, tmp_path):
    """`iterate = N`: each motion is iterated with a dummy specimen, then played once from the
    final drive for the record; the saved profile replays that drive."""
    from shakebot_tui.experiments.profile import load_profile
    from shakebot_tui.experiments.runner import run_profile

    rig, eng, cal, _, _ = setup
    prof = tmp_path / "it.toml"
    prof.write_text('name = "it"\niterate = 3\n[specimen]\nname = "rock"\n\n[[pulses]]\npga_g = 0.6\npgv_pga_s = 0.03\n')
    asked: list[int] = []

    def responder(row, report):
        asked.append(row["trial"])
        return "balanced"

    out = run_profile(eng, rig.config, load_profile(prof), responder=responder, accept_nominal=True,
                      gamma=cal.gamma, dynamics=cal.dynamics, calibration=cal)
    passes, final = out.rows[:-1], out.rows[-1]
    assert len(passes) >= 2 and all(r["specimen"] == "dummy (iteration)" for r in passes)
    assert final["specimen"] == "rock" and final["drive"]
    assert asked == [final["trial"]]                      # only the real trial is asked about
    assert load_profile(out.saved_profile).motions[0].drive_path.endswith(final["drive"])


def test_a_pass_without_accelerometer_data_ends_the_iteration_with_its_reason(tmp_path):
    """The stepper never raises mid-iteration (the console runs it on a worker thread): a pass
    whose row has no time series stops it, saying so."""
    from shakebot_tui.experiments.iterate import Iteration
    from simrig import sim_rig

    rig = sim_rig(0.03, fidelity=ROUNDED)
    try:
        cal = dataclasses.replace(CalibrationRecord.nominal_for(rig.config), dynamics=PlantModel(30.0, 0.06, 0.004))
        it = Iteration(MOTION, rig.config, cal, tmp_path, passes=3)
        assert it.next_drive() is None
        more = it.record({"trial": 1, "outcome": "completed", "run_pga_ratio": 1.2, "run_rms_error": 0.3,
                          "timeseries": None})
    finally:
        rig.close()
    res = it.finish()
    assert not more and not res.converged and "no time series" in res.reason and res.rows[-1]["trial"] == 1
