"""Drive iteration on the simulated table: with a mis-identified plant (26 Hz / 0.15 / 6 ms for
a true 30 Hz / 0.06 / 4 ms) the first pass misses; correcting the drive by the measured error
brings the run quality and the TRUE bed within tolerance, the iterated drives are kept in the
session, and the loop stops (converged, out of passes, or refused input)."""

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


@pytest.fixture
def setup(tmp_path):
    rig = sim_rig(0.03)
    wrong = PlantModel(26.0, 0.15, 0.006, backlash_m=3e-5)
    base = CalibrationRecord.nominal_for(rig.config)
    step = Fit(value=rig.sim.true_step_m, residuals=(0.0,) * 3, samples=3, tolerance_m=5e-4)
    cal = dataclasses.replace(base.updated(step=step), dynamics=wrong)
    eng = Engine(rig, data_dir=tmp_path, session_name="it", calibration=cal, use_camera=False)
    eng.start()
    eng.submit(Home())
    assert eng.wait_idle(60)
    eng.poll_events()
    truth: list[float] = []

    def one(drive):
        t0 = rig.clock.now()
        eng.submit(RunTrial(MOTION, SpecimenInfo("dummy", 0.0), accept_nominal=True, drive=drive))
        assert eng.wait_idle(120)
        rows = [e.row for e in eng.poll_events() if isinstance(e, TrialCompleted)]
        assert rows, "the pass was refused"
        ts, a = rig.sim.true_acceleration(t0, rig.clock.now())
        fs = 1.0 / (ts[1] - ts[0])
        target = cosine_pulse(0.6, 0.03)
        t = np.arange(-0.3, target.duration_s + 0.3, 1.0 / fs)
        want = np.max(np.abs(zero_phase_lowpass(target_acceleration_on(t, target), fs, COMPARE_LOWPASS_HZ)))
        truth.append(float(np.max(np.abs(zero_phase_lowpass(a, fs, COMPARE_LOWPASS_HZ))) / want))
        return dict(rows[0])

    yield rig, eng, cal, one, truth
    eng.shutdown()
    rig.close()


def test_iteration_converges_on_the_true_bed_and_keeps_its_drives(setup):
    rig, eng, cal, one, truth = setup
    res = iterate(one, MOTION, rig.config, cal, Path(eng.session.path), passes=6)
    assert res.converged, res.summary()
    assert not within(res.rows[0]) and within(res.rows[-1])
    assert abs(truth[0] - 1.0) > abs(truth[-1] - 1.0)          # the true bed got closer
    assert truth[-1] == pytest.approx(1.0, abs=0.03)
    assert res.rows[-1]["compensation"] == f"identified, iterated x{len(res.rows) - 1}"
    drive = read_timeseries(Path(eng.session.path) / res.rows[-1]["drive"])
    assert drive["t_s"][0] < 0.0 and set(drive) == {"t_s", "x_m", "v_mps", "a_mps2"}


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
    rc = cli.main(["run-motion", "pulse", "--pga", "0.6", "--pgv-pga", "0.03", "--iterate", "1", "--json",
                   "--data", str(tmp_path), "--no-camera"])
    out = json.loads(capsys.readouterr().out)
    assert rc == 3 and not out["converged"] and len(out["passes"]) == 1
    assert out["row"]["compensation"] == "identified"


def test_an_iterated_drive_replays_as_played_from_a_profile(setup, tmp_path):
    """The last pass's drive-NNNN.csv named in a profile's [[trials]] is stepped as it was played
    (run quality as that pass's), and the replay's own profile.toml keeps a drive of its own."""
    from shakebot_tui.experiments.profile import load_profile
    from shakebot_tui.experiments.runner import run_profile

    rig, eng, cal, one, truth = setup
    res = iterate(one, MOTION, rig.config, cal, Path(eng.session.path), passes=6)
    assert res.converged and res.rows[-1]["drive"]
    drive_file = Path(eng.session.path) / res.rows[-1]["drive"]
    prof = tmp_path / "replay.toml"
    prof.write_text(f'name = "replay"\n[specimen]\nname = "dummy"\n\n[[trials]]\npga_g = 0.6\n'
                    f'pgv_pga_s = 0.03\ndrive = "{drive_file}"\n')
    profile = load_profile(prof)
    assert profile.motions[0].drive_path == str(drive_file)
    out = run_profile(eng, rig.config, profile, responder=lambda row, rep: "unknown", accept_nominal=True,
                      gamma=cal.gamma, dynamics=cal.dynamics)
    row = out.rows[-1]
    assert row["compensation"].startswith("identified, iterated") and row["drive"]
    assert row["run_pga_ratio"] == pytest.approx(res.rows[-1]["run_pga_ratio"], abs=0.01)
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
