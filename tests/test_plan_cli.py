"""`shakebot plan` in-process: exit codes (0 pass, 2 envelope fails, 1 bad input) and JSON keys."""

import json
from pathlib import Path

import numpy as np
import pytest

from shakebot_tui import cli

DATA = Path(__file__).parent / "data"
ELC = str(DATA / "RSN6_IMPVALL.I_I-ELC180-hor1.AT2")
PACOIMA = str(DATA / "RSN77_SFERN_PUL164-hor1.AT2")
KEYS = {"amplitude_m", "frequency_hz", "duration_s", "pga_mps2", "pgv_mps", "pgd_m", "peak_velocity_mps",
        "peak_acceleration_mps2", "step_m", "n_steps", "max_step_rate_hz", "max_step_error_m", "envelope"}
RECORD_KEYS = {"source_pga_mps2", "source_pgv_mps", "source_pgd_m", "commanded_pga_mps2",
               "commanded_pgv_mps", "commanded_pgd_m", "scale"}


def run(capsys, *argv):
    try:
        rc = cli.main(list(argv))
    except SystemExit as exc:  # argparse errors
        rc = exc.code
    out, err = capsys.readouterr()
    return rc, out, err


def test_pulse_json(capsys):
    rc, out, _ = run(capsys, "plan", "pulse", "--pga", "0.1", "--pgv-pga", "0.1", "--json")
    assert rc == 0
    d = json.loads(out)
    assert KEYS <= set(d)
    assert set(d["envelope"]) == {"ok", "violations", "max_scale"}
    assert d["amplitude_m"] == pytest.approx(9.807e-3, abs=5e-7)
    assert d["frequency_hz"] == pytest.approx(1.5915, abs=5e-5)
    assert d["pgv_mps"] == pytest.approx(0.09807, abs=5e-6)
    assert d["pgd_m"] == pytest.approx(19.61e-3, abs=5e-6)
    assert d["step_m"] == pytest.approx(2 * np.pi * 0.02591 / 2000)
    assert d["n_steps"] == 2 * round(19.6133e-3 / d["step_m"])
    assert d["max_step_error_m"] <= d["step_m"] / 2 + d["pgv_mps"] * 1e-6
    # default start centres the pulse in [10, 375] mm
    assert d["start_m"] + d["amplitude_m"] == pytest.approx(0.1925)
    assert d["envelope"]["ok"] is True and d["envelope"]["violations"] == []


def test_pulse_outside_envelope_exits_2_and_still_prints(capsys):
    rc, out, _ = run(capsys, "plan", "pulse", "--pga", "1.0", "--pgv-pga", "0.2", "--json")
    assert rc == 2
    d = json.loads(out)
    assert d["envelope"]["ok"] is False
    limits = {v["limit"] for v in d["envelope"]["violations"]}
    # PGV 1.96 m/s, 2A = 0.78 m: the start clips to the left limit, the pulse runs off the right
    assert limits == {"velocity", "travel_right"}
    assert d["start_m"] == pytest.approx(0.01)
    assert 0 < d["envelope"]["max_scale"] < 1
    assert all(v["message"] for v in d["envelope"]["violations"])


def test_specimen_mass_and_start_options(capsys):
    rc, out, _ = run(capsys, "plan", "pulse", "--pga", "0.9", "--pgv-pga", "0.02", "--json",
                     "--specimen-mass", "3", "--start", "0.1")
    assert rc == 2
    d = json.loads(out)
    assert {v["limit"] for v in d["envelope"]["violations"]} == {"specimen_mass"}
    assert d["start_m"] == 0.1
    rc, out, _ = run(capsys, "plan", "pulse", "--pga", "0.9", "--pgv-pga", "0.02", "--json",
                     "--specimen-mass", "2", "--start", "0.37")
    d = json.loads(out)
    assert rc == 2 and {v["limit"] for v in d["envelope"]["violations"]} == {"travel_right"}


def test_human_table(capsys):
    rc, out, _ = run(capsys, "plan", "pulse", "--pga", "0.1", "--pgv-pga", "0.1")
    assert rc == 0
    assert "envelope" in out and "OK" in out and "9.807 mm" in out


def test_record_json_and_steps_out(capsys, tmp_path):
    steps = tmp_path / "steps.csv"
    rc, out, _ = run(capsys, "plan", "record", ELC, "--json", "--steps-out", str(steps))
    assert rc == 0
    d = json.loads(out)
    assert KEYS | RECORD_KEYS <= set(d)
    assert d["source_pga_mps2"] == pytest.approx(0.2808 * 9.80665, rel=2e-3)
    assert d["scale"] == 1.0
    lines = steps.read_text().splitlines()
    assert lines[0] == "t_s,dir"
    rows = np.loadtxt(steps, delimiter=",", skiprows=1)
    assert rows.shape == (d["n_steps"], 2)
    assert set(np.unique(rows[:, 1])) == {-1.0, 1.0}
    assert rows[:, 1].sum() == 0  # back where it started
    assert np.all(np.diff(rows[:, 0]) >= 0)


def test_record_fit_and_fail(capsys):
    rc, out, _ = run(capsys, "plan", "record", PACOIMA, "--json")
    assert rc == 2  # 1.14 m/s, 0.6 m of travel at scale 1
    rc, out, _ = run(capsys, "plan", "record", PACOIMA, "--fit", "--json")
    assert rc == 0
    d = json.loads(out)
    assert 0.3 < d["scale"] < 0.5 and d["envelope"]["ok"]
    assert d["commanded_pgv_mps"] <= 0.5
    rc, out, _ = run(capsys, "plan", "record", PACOIMA, "--scale", "0.2", "--time-scale", "0.25", "--json")
    d = json.loads(out)
    assert rc == 0 and d["scale"] == 0.2 and d["time_scale"] == 0.25


@pytest.mark.parametrize("argv,what", [
    (["plan", "pulse", "--pga", "-1", "--pgv-pga", "0.1"], "--pga"),
    (["plan", "pulse", "--pga", "abc", "--pgv-pga", "0.1"], "--pga"),
    (["plan", "pulse", "--pga", "0.1"], "--pgv-pga"),
    (["plan", "pulse", "--pga", "0.1", "--pgv-pga", "0.1", "--rig", "/nonexistent/rig.toml"], "not found"),
    (["plan", "pulse", "--pga", "0.1", "--pgv-pga", "0.1", "--gamma", "0"], "--gamma"),
    (["plan", "record", str(DATA / "bad_token.AT2")], "line 8"),
    (["plan", "record", ELC, "--scale", "2", "--fit"], "not allowed"),
    (["plan", "record", ELC, "--units", "furlongs"], "--units"),
    (["plan", "record", ELC, "--time-scale", "-1"], "--time-scale"),
])
def test_bad_input_exits_1_with_one_line(capsys, argv, what):
    rc, out, err = run(capsys, *argv)
    assert rc == 1
    assert what in err
    assert len(err.strip().splitlines()) == 1


def test_bad_rig_value_is_a_config_error(capsys, tmp_path):
    rig = tmp_path / "rig.toml"
    rig.write_text('kind = "sim"\n[mechanics]\npulley_radius_m = -1.0\n')
    rc, _, err = run(capsys, "plan", "pulse", "--pga", "0.1", "--pgv-pga", "0.1", "--rig", str(rig))
    assert rc == 1 and "mechanics.pulley_radius_m" in err


def test_steps_out_unwritable(capsys, tmp_path):
    rc, _, err = run(capsys, "plan", "pulse", "--pga", "0.1", "--pgv-pga", "0.1",
                     "--steps-out", str(tmp_path / "no" / "such" / "dir.csv"))
    assert rc == 1 and "cannot write" in err


@pytest.mark.parametrize("argv, named", [
    (["pulse", "--pga", "1e300", "--pgv-pga", "0.1"], "pga_g"),
    (["pulse", "--pga", "0.1", "--pgv-pga", "1e-310"], "pgv_pga_s"),  # 1e-300 was an OverflowError
    (["pulse", "--pga", "0.1", "--pgv-pga", "1e300"], "pgv_pga_s"),
    (["pulse", "--pga", "0.1", "--pgv-pga", "0.1", "--gamma", "1e300"], "--gamma"),
    (["record", ELC, "--scale", "1e300"], "--scale"),
    (["record", ELC, "--time-scale", "1e-12"], "time_scale"),  # 0.5 s of rest on a 1e-8 s grid
    (["record", ELC, "--time-scale", "1e12"], "time_scale"),  # was 70 s and 9 GB, then MemoryError
    (["record", ELC, "--highpass", "1e-9"], "highpass_hz"),  # was a 14.6 TiB allocation
])
def test_absurd_numbers_are_one_line_errors(capsys, argv, named):
    rc, out, err = run(capsys, "plan", *argv)
    assert rc == 1
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and named in lines[0] and "must be" in lines[0], err


def test_far_outside_envelope_plans_without_a_huge_schedule(capsys, tmp_path):
    """PGV/PGA 100 s: A = 0.1 g x (100 s)^2 = 9.8 km, 4A / step = 4.8e8 steps (was: killed by
    the OOM killer). The plan is still printed with the step count estimated, exit 2."""
    steps = tmp_path / "s.csv"
    rc, out, err = run(capsys, "plan", "pulse", "--pga", "0.1", "--pgv-pga", "100", "--json",
                       "--steps-out", str(steps))
    assert rc == 2
    d = json.loads(out)
    amp = 0.1 * 9.80665 * 100.0 ** 2
    assert d["amplitude_m"] == pytest.approx(amp)
    assert d["steps_generated"] is False and d["max_step_error_m"] is None
    assert d["n_steps"] == pytest.approx(4 * amp / d["step_m"], rel=1e-6)
    assert not steps.exists() and "not written" in err


def test_max_scale_with_the_default_start_is_what_fit_uses(capsys):
    """Without --start the start is re-centred, so max_scale x scale is the largest scale that
    fits, and --fit plays FIT_MARGIN x it, as the engine does (max_scale was 0: the start clipped
    to the right limit for the over-scaled record; --fit was the unmargined scale)."""
    from shakebot_tui.motion.plan import FIT_MARGIN

    rc, out, _ = run(capsys, "plan", "record", ELC, "--scale", "20", "--json")  # start clips at >= 16x
    assert rc == 2
    over = json.loads(out)
    rc, out, _ = run(capsys, "plan", "record", ELC, "--fit", "--json")
    assert rc == 0
    fit = json.loads(out)
    assert FIT_MARGIN * over["envelope"]["max_scale"] * 20 == pytest.approx(fit["scale"], rel=1e-6)


def test_steps_out_is_all_or_nothing(tmp_path):
    """A write that fails part-way (here the file-size limit, as a full disk would) leaves the
    previous file as it was: it used to leave the first part of the schedule under its name."""
    import subprocess
    import sys

    out = tmp_path / "steps.csv"
    out.write_text("t_s,dir\n")
    code = ("import resource, sys; resource.setrlimit(resource.RLIMIT_FSIZE, (20000, 20000)); "
            "from shakebot_tui.cli import main; "
            f"sys.exit(main(['plan', 'record', {ELC!r}, '--steps-out', {str(out)!r}]))")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 1, p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and "cannot write" in p.stderr
    assert out.read_text() == "t_s,dir\n"
    assert [f.name for f in tmp_path.iterdir()] == ["steps.csv"]  # no temp file left behind



def test_envelope_is_checked_on_gamma_x_the_motion(capsys):
    """PGV = 0.5 g x 0.10177 s = 0.499 m/s fits 0.5 m/s, but the table plays gamma x it:
    with --gamma 1.01 that is 0.504 m/s (the engine refuses it; plan said OK)."""
    kappa = 0.499 / (0.5 * 9.80665)
    rc, out, _ = run(capsys, "plan", "pulse", "--pga", "0.5", "--pgv-pga", str(kappa), "--json")
    assert rc == 0
    rc, out, _ = run(capsys, "plan", "pulse", "--pga", "0.5", "--pgv-pga", str(kappa), "--gamma", "1.01", "--json")
    d = json.loads(out)
    assert rc == 2 and [v["limit"] for v in d["envelope"]["violations"]] == ["velocity"]
    assert d["envelope"]["violations"][0]["value"] == pytest.approx(1.01 * 0.499, rel=1e-4)
    assert d["envelope"]["max_scale"] == pytest.approx(0.5 / (1.01 * 0.499), rel=1e-4)


@pytest.mark.parametrize("motion", [["pulse", "--pga", "0.3", "--pgv-pga", "0.1"],
                                    ["pulse", "--pga", "1.2", "--pgv-pga", "0.03"],
                                    ["record", ELC, "--fit", "--time-scale", "0.25"]])
def test_steps_out_is_the_schedule_the_engine_plays(capsys, tmp_path, motion):
    """`plan --calibration FILE --steps-out` against the steps the engine hands the step output for
    the same motion and calibration (compensated, backlash-corrected): the same steps in the same
    directions at the same times from the first step, to the file's 1 ns resolution."""
    import dataclasses

    from shakebot_tui.calibration.record import CalibrationRecord, Fit, save
    from shakebot_tui.engine.api import Engine, Home, MotionRequest, RunTrial, SpecimenInfo, TrialCompleted
    from shakebot_tui.motion.dynamics import PlantModel
    from simrig import sim_rig

    rig = sim_rig(0.03)
    base = CalibrationRecord.nominal_for(rig.config)
    step = Fit(value=rig.sim.true_step_m, residuals=(0.0,) * 3, samples=3, tolerance_m=5e-4)
    cal = save(dataclasses.replace(base.updated(step=step), dynamics=PlantModel(30.0, 0.06, 0.004, backlash_m=3e-5)),
               tmp_path / "data")
    out = tmp_path / "steps.csv"
    assert cli.main(["plan", *motion, "--calibration", str(cal.path), "--steps-out", str(out)]) == 0
    capsys.readouterr()
    planned = np.loadtxt(out, delimiter=",", skiprows=1, ndmin=2)
    queued: list[tuple[np.ndarray, np.ndarray]] = []
    real_queue = rig.steps.queue

    def recording(times_s, dirs):
        queued.append((np.array(times_s, dtype=float), np.array(dirs, dtype=np.int8)))
        real_queue(times_s, dirs)

    rig.steps.queue = recording
    eng = Engine(rig, data_dir=tmp_path / "data", session_name="same", calibration=cal, use_camera=False)
    try:
        eng.start()
        eng.submit(Home())
        assert eng.wait_idle(60)
        queued.clear()
        if motion[0] == "pulse":
            req = MotionRequest("pulse", pga_g=float(motion[2]), pgv_pga_s=float(motion[4]))
        else:
            req = MotionRequest("record", record_path=ELC, fit=True, time_scale=0.25)
        eng.submit(RunTrial(req, SpecimenInfo("dummy", 0.0), accept_nominal=True))
        assert eng.wait_idle(120)
        rows = [e.row for e in eng.poll_events() if isinstance(e, TrialCompleted)]
    finally:
        eng.shutdown()
        rig.close()
    assert rows and rows[0]["outcome"] == "completed"
    t = np.concatenate([q[0] for q in queued])
    d = np.concatenate([q[1] for q in queued])
    n = planned.shape[0]
    # the trial's block among the queued steps (the moves to the start and back come around it)
    starts = [i for i in range(t.size - n + 1) if np.array_equal(d[i:i + n], planned[:, 1].astype(np.int8))
              and np.allclose(t[i:i + n] - t[i], planned[:, 0] - planned[0, 0], rtol=0.0, atol=1e-9)]
    assert len(starts) == 1, f"the planned {n} steps are not one block of the {t.size} queued"
