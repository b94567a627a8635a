"""Profile replay headless on the simulated rig, checked against Housner rocking theory."""

import json
from pathlib import Path

import numpy as np
import pytest

from drivers.rigconfig import load_rig
from shakebot_tui.cli import main
from shakebot_tui.analysis.prediction import rocking_prediction
from shakebot_tui.experiments.plan import ProfilePlan
from shakebot_tui.experiments.profile import load_profile, parse_profile
from shakebot_tui.storage.session import read_trials

ROOT = Path(__file__).resolve().parent.parent
B, H = 0.02, 0.08  # the shipped sim specimen geometry (profiles/rig-sim.toml [sim.specimen])


@pytest.fixture(scope="module")
def rig(tmp_path_factory) -> str:
    """The shipped sim rig with its camera off: the specimen, the accelerometer and the engine are
    what these replays exercise; rendering 100 frames/s of tags was 80 % of their time."""
    import tomllib

    import tomli_w

    with open(ROOT / "profiles" / "rig-sim.toml", "rb") as fh:
        cfg = tomllib.load(fh)
    cfg["camera"]["enabled"] = False
    path = tmp_path_factory.mktemp("rig") / "rig-sim-nocam.toml"
    path.write_text(tomli_w.dumps(cfg))
    return str(path)


def _write(tmp_path, text: str) -> Path:
    p = tmp_path / "profile.toml"
    p.write_text(text)
    return p


GRID = """
name = "grid test"
[specimen]
name = "block"
mass_kg = 0.3
half_width_m = 0.02
half_height_m = 0.08
[grid]
pga_g = {start = 0.2, stop = 0.5, step = 0.05}
pgv_pga_s = [0.05, 0.1]
"""


def test_grid_replay_matches_rocking_theory_and_saved_profile_reproduces(tmp_path, capsys, rig):
    prof = _write(tmp_path, GRID)
    data = tmp_path / "data"
    rc = main(["run", str(prof), "--headless", "--accept-nominal", "--data", str(data), "--rig", rig, "--json"])
    out = json.loads(capsys.readouterr().out)
    assert rc == 0
    rows = out["trials"]
    assert len(rows) == 14 and all(r["outcome"] == "completed" for r in rows)
    session = Path(out["session_dir"])
    on_disk = read_trials(session / "trials.csv")
    assert [r["response"] for r in on_disk] == [r["response"] for r in rows]
    assert {r["response"] for r in rows} == {"toppled", "balanced"}

    # Each line's observed boundary (between the highest balanced and lowest toppled PGA) must
    # bracket the Housner prediction band for this specimen (grid step 0.05 g).
    band = rocking_prediction(B, H, [0.05, 0.1])
    for k, lo, hi in zip(band.pgv_pga_s, band.lower_g, band.upper_g):
        line = [r for r in rows if abs(r["pgv_pga_s"] - k) < 1e-9]
        top = [r["pga_g"] for r in line if r["response"] == "toppled"]
        bal = [r["pga_g"] for r in line if r["response"] == "balanced"]
        assert min(top) >= lo - 0.05 - 1e-9 and max(bal) <= hi + 0.05 + 1e-9, (k, lo, hi, top, bal)

    # shakebot analyze on the session: its fitted boundary lies within the rocking band (+ grid step)
    rc = main(["analyze", str(session), "--json"])
    res = json.loads(capsys.readouterr().out)
    assert rc == 0
    fitted = res["specimens"][0]["boundary"]
    ks = np.array([p["pgv_pga_s"] for p in fitted])
    pga = np.array([p["pga_g"] for p in fitted])
    assert np.all(band.contains(ks, pga, slack_g=0.05)), (ks, pga, band.lower_g, band.upper_g)

    # the saved profile replays the same motions with the same outcomes
    saved = Path(out["saved_profile"])
    assert saved.parent == session
    again = load_profile(saved).planned_trials()
    assert [(m.pga_g, m.pgv_pga_s) for m in again] == [(r["pga_g"], r["pgv_pga_s"]) for r in rows]
    rc = main(["run", str(saved), "--headless", "--accept-nominal", "--data", str(data), "--rig", rig, "--json"])
    out2 = json.loads(capsys.readouterr().out)
    assert rc == 0
    assert [r["response"] for r in out2["trials"]] == [r["response"] for r in rows]


def test_responses_file_supplies_answers_in_order(tmp_path, capsys, rig):
    prof = _write(tmp_path, """
name = "answers"
[[pulses]]
pga_g = 0.1
pgv_pga_s = 0.05
[[pulses]]
pga_g = 0.15
pgv_pga_s = 0.05
[[pulses]]
pga_g = 0.2
pgv_pga_s = 0.05
""")
    answers = tmp_path / "answers.txt"
    answers.write_text("yes\n0\n\n")
    rc = main(["run", str(prof), "--headless", "--accept-nominal", "--data", str(tmp_path / "d"),
               "--rig", rig, "--responses", str(answers), "--json"])
    out = json.loads(capsys.readouterr().out)
    assert rc == 0
    assert [r["response"] for r in out["trials"]] == ["toppled", "balanced", "unknown"]
    bad = tmp_path / "bad.txt"
    bad.write_text("toppled\nmaybe\n")
    rc = main(["run", str(prof), "--headless", "--data", str(tmp_path / "d"), "--responses", str(bad)])
    assert rc == 1
    assert "bad.txt:2" in capsys.readouterr().err


def test_bad_profile_is_one_line_error(tmp_path, capsys):
    prof = _write(tmp_path, 'name = "x"\n[[pulses]]\npga_g = "big"\npgv_pga_s = 0.1\n')
    assert main(["run", str(prof), "--headless", "--data", str(tmp_path)]) == 1
    err = capsys.readouterr().err
    assert "pulses[0].pga_g = 'big'" in err and "Traceback" not in err


def test_classroom_envelope_skips_what_the_rig_would_allow(tmp_path, capsys, rig):
    # 0.6 g fits the rig (11.8 m/s^2) but not this classroom cap (3 m/s^2): skipped, never played
    prof = _write(tmp_path, """
kind = "lesson"
name = "caps"
[classroom]
max_acceleration_mps2 = 3.0
[[steps]]
title = "too strong for class"
[steps.pulse]
pga_g = 0.6
pgv_pga_s = 0.05
[[steps]]
title = "gentle"
[steps.pulse]
pga_g = 0.2
pgv_pga_s = 0.05
""")
    rc = main(["run", str(prof), "--headless", "--accept-nominal", "--data", str(tmp_path / "d"), "--rig", rig,
               "--json"])
    out = json.loads(capsys.readouterr().out)
    assert rc == 0
    assert [r["pga_g"] for r in out["trials"]] == [0.2]
    assert len(out["refused"]) == 1 and "acceleration" in out["refused"][0]["reason"]


def test_adaptive_plan_stays_inside_the_envelope():
    mech = load_rig().mechanics
    prof = parse_profile({"name": "a", "adaptive": [{"pgv_pga_s": 0.2, "pga_max_g": 5.0}]}, "a.toml")
    plan = ProfilePlan(prof, mech)
    m = plan.next_motion()
    # PGV = 9.80665 * pga * 0.2 <= 0.5 m/s  ->  pga <= 0.255 g; the search never proposes more
    seen = []
    while m is not None and len(seen) < 20:
        seen.append(m.pga_g)
        assert m.pga_g * 9.80665 * 0.2 <= mech.max_velocity_mps
        plan.observe(m, "balanced")
        m = plan.next_motion()
    assert seen and len(seen) <= 8


def test_data_folder_that_is_a_file_is_one_line_exit_1(tmp_path, capsys):
    """Was a NotADirectoryError traceback from the session folder."""
    prof = _write(tmp_path, GRID)
    f = tmp_path / "data.txt"
    f.write_text("keep me")
    rc = main(["run", str(prof), "--headless", "--data", str(f)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1
    assert len(err) == 1 and "is a file; give a folder" in err[0], err
    assert f.read_text() == "keep me"


def test_bad_arguments_exit_1_not_2(capsys):
    """2 means 'a fault stopped the run'; argparse used it for a missing PROFILE."""
    with pytest.raises(SystemExit) as exc:
        main(["run", "--headless"])
    assert exc.value.code == 1
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_table_shows_a_records_planned_pga_not_zero(tmp_path, capsys, rig):
    """A record row has no pga_g / pgv_pga_s (those are pulse inputs): the table printed 0.000 for
    both. It now shows the planned (desired) PGA and '-'."""
    prof = _write(tmp_path, f"""
name = "one record"
[[records]]
path = "{ROOT / 'tests' / 'data' / 'RSN6_IMPVALL.I_I-ELC180-hor1.AT2'}"
scale = 0.5
time_scale = 0.25
""")
    rc = main(["run", str(prof), "--headless", "--accept-nominal", "--data", str(tmp_path / "d"), "--rig", rig])
    out = capsys.readouterr().out
    assert rc == 0
    row = next(ln for ln in out.splitlines() if ln.strip("│ ").startswith("1 "))
    cells = [c.strip() for c in row.strip("│").split("│")]
    # El Centro PGA 0.2808 g x 0.5 (the filters keep it within a few %)
    assert abs(float(cells[2]) - 0.5 * 0.2808) < 0.01 and cells[3] == "-", cells


def test_a_stuck_switch_is_a_fault_exit_2(tmp_path, capsys, rig):
    """Homing fails on the stuck left switch: exit 2 (a fault stopped the run), was 1 (bad input)."""
    import tomllib

    import tomli_w

    cfg = tomllib.loads(Path(rig).read_text())
    cfg["sim"].setdefault("faults", {})["left_limit_at_s"] = 0.0
    stuck = tmp_path / "rig-stuck.toml"
    stuck.write_text(tomli_w.dumps(cfg))
    prof = _write(tmp_path, "name = \"x\"\n[[pulses]]\npga_g = 0.1\npgv_pga_s = 0.05\n")
    rc = main(["run", str(prof), "--headless", "--accept-nominal", "--data", str(tmp_path / "d"), "--rig", str(stuck)])
    err = capsys.readouterr().err
    assert rc == 2
    assert "homing failed" in err and "stuck" in err


def test_fewer_responses_than_trials_is_warned(tmp_path, capsys, rig):
    """Answers are taken in order by the trials played; a count that differs (a refused motion, a
    missing line) shifts every later answer silently. Now it is warned about."""
    prof = _write(tmp_path, "name = \"w\"\n" + "".join(
        f"[[pulses]]\npga_g = {a}\npgv_pga_s = 0.05\n" for a in (0.1, 0.15)))
    answers = tmp_path / "answers.txt"
    answers.write_text("balanced\n")
    rc = main(["run", str(prof), "--headless", "--accept-nominal", "--data", str(tmp_path / "d"), "--rig", rig,
               "--responses", str(answers), "--json"])
    captured = capsys.readouterr()
    assert rc == 0
    assert [r["response"] for r in json.loads(captured.out)["trials"]] == ["balanced", "unknown"]
    assert "holds 1 answers for 2 trials" in captured.err


def test_uncalibrated_rig_without_accept_nominal_is_refused_up_front(tmp_path, capsys, rig):
    """Every trial was refused one by one ('the rig has no calibration') and the run exited 0 with
    nothing played. Now: one line, exit 1, no session folder."""
    prof = _write(tmp_path, GRID)
    rc = main(["run", str(prof), "--headless", "--data", str(tmp_path / "d"), "--rig", rig])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1
    assert len(err) == 1 and "no calibration" in err[0] and "--accept-nominal" in err[0]
    assert not (tmp_path / "d" / "sessions").exists()


def test_every_motion_refused_exits_2(tmp_path, capsys, rig):
    """PGA 3 g fits no rig (11.8 m/s^2): nothing is played, which is not success."""
    prof = _write(tmp_path, 'name = "too strong"\n[[pulses]]\npga_g = 3.0\npgv_pga_s = 0.02\n')
    rc = main(["run", str(prof), "--headless", "--accept-nominal", "--data", str(tmp_path / "d"), "--rig", rig])
    assert rc == 2
    assert "every motion was refused" in capsys.readouterr().err


def test_a_sensor_lost_between_trials_stops_the_run_as_a_fault(tmp_path):
    """The accelerometer is unplugged after trial 1 (while the operator answers): the next trial is
    refused for the rig's state (or faults in its first moments), and the run stops there with a
    fault (exit 2), instead of skipping every later motion as 'refused' and ending 0 (issue 13 item 7)."""
    from shakebot_tui.engine.api import Engine
    from shakebot_tui.experiments.runner import run_profile
    from simrig import sim_rig

    rig = sim_rig(0.03)
    prof = parse_profile({"name": "lost", "pulses": [{"pga_g": 0.2, "pgv_pga_s": 0.1}, {"pga_g": 0.25, "pgv_pga_s": 0.1},
                                                      {"pga_g": 0.3, "pgv_pga_s": 0.1}]}, "p.toml")
    eng = Engine(rig, data_dir=tmp_path, session_name="lost", use_camera=False)
    eng.start()

    def responder(row, report):
        rig.sim.faults.unplug_accelerometer()
        rig.clock.sleep(0.5)                     # long past the sensor-lost limit before trial 2
        return "balanced"

    try:
        out = run_profile(eng, rig.config, prof, responder=responder, accept_nominal=True)
    finally:
        eng.shutdown()
        rig.close()
    assert [r["outcome"] for r in out.rows] in (["completed"], ["completed", "aborted"])
    assert out.fault is not None and "accelerometer" in out.fault, out.fault
    assert len(read_trials(out.session_dir)) == len(out.rows)
