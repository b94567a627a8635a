"""`shakebot run-motion`: one motion on the simulated rig, the JSON is the trial row on disk."""

import json
import math
import tomllib
from pathlib import Path

import pytest
import tomli_w

from drivers.rigconfig import DEFAULT_RIG
from shakebot_tui.cli import main
from shakebot_tui.storage.session import read_trials

DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="module")
def rig_file(tmp_path_factory):
    with open(DEFAULT_RIG, "rb") as fh:
        data = tomllib.load(fh)
    data["sim"]["start_position_m"] = 0.03   # short homing
    p = tmp_path_factory.mktemp("rig") / "rig.toml"
    p.write_text(tomli_w.dumps(data))
    return p, data["sim"].get("specimen", {})


def _run(capsys, *argv):
    rc = main(["run-motion", *argv])
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_pulse_json_is_the_row_on_disk_and_the_sim_specimen_answers(rig_file, tmp_path, capsys):
    rig, spec = rig_file
    base = ["--rig", str(rig), "--data", str(tmp_path), "--session", "cli", "--json", "--accept-nominal",
            "--no-camera"]
    # 0.2 g is below this block's uplift acceleration g*b/h = 0.25 g: it cannot even rock
    b, h = spec.get("half_width_m", 0.02), spec.get("half_height_m", 0.08)
    assert 0.2 < b / h
    rc, out, err = _run(capsys, "pulse", "--pga", "0.2", "--pgv-pga", "0.1", "--specimen", "rock-A",
                        "--specimen-mass", "0.4", *base)
    assert rc == 0, err
    row = json.loads(out)
    assert row["trial"] == 1 and row["outcome"] == "completed" and row["response"] == "balanced"
    assert row["specimen"] == "rock-A" and row["specimen_mass_kg"] == 0.4
    sdir = next((tmp_path / "sessions").iterdir())
    assert read_trials(sdir) == [row]
    # same session name: resumed, numbering continues; 0.45 g, 0.1 s topples it (Housner, far from
    # the boundary)
    from drivers.physics.rocking import topples_cosine
    assert topples_cosine(0.45, 0.1, b, h) and topples_cosine(0.4, 0.1, b, h)
    rc, out, err = _run(capsys, "pulse", "--pga", "0.45", "--pgv-pga", "0.1", *base)
    assert rc == 0, err
    row2 = json.loads(out)
    assert row2["trial"] == 2 and row2["response"] == "toppled"
    assert list((tmp_path / "sessions").iterdir()) == [sdir]
    assert read_trials(sdir) == [row, row2]


def test_record_fit_runs(rig_file, tmp_path, capsys):
    rig, _ = rig_file
    rc, out, err = _run(capsys, "record", str(DATA / "RSN77_SFERN_PUL164-hor1.AT2"), "--fit", "--time-scale",
                        "0.04", "--rig", str(rig), "--data", str(tmp_path), "--json", "--accept-nominal",
                        "--no-camera")
    assert rc == 0, err
    row = json.loads(out)
    assert row["motion_kind"] == "record" and row["record"] == "RSN77_SFERN_PUL164-hor1.AT2"
    assert row["time_scale"] == 0.04
    # --fit chose (just under) the largest scale the rig's envelope allows
    from drivers.rigconfig import load_rig
    from shakebot_tui.motion.envelope import check_envelope, start_position_for
    from shakebot_tui.motion.processing import record_trajectory
    from shakebot_tui.motion.records import read_record
    mech = load_rig(rig).mechanics
    base = record_trajectory(read_record(DATA / "RSN77_SFERN_PUL164-hor1.AT2"), time_scale=0.04)
    for k, ok in ((row["scale"], True), (row["scale"] * 1.01, False)):
        tr = base.scaled(k)
        assert check_envelope(tr, mech, start_m=start_position_for(tr, mech)).ok is ok
    assert row["outcome"] == "completed"
    assert row["duration_s"] == pytest.approx(42.2 * math.sqrt(0.04), rel=0.05)


@pytest.mark.parametrize("argv, msg", [
    (["pulse", "--pga", "nan", "--pgv-pga", "0.1"], "pga_g"),
    (["pulse", "--pga", "-0.3", "--pgv-pga", "0.1"], "pga_g"),
    (["pulse", "--pga", "0.3", "--pgv-pga", "0"], "pgv_pga_s"),
    (["pulse", "--pga", "0.3", "--pgv-pga", "0.1", "--specimen-mass", "-1"], "mass_kg"),
    (["record", "nope.AT2"], "record file not found"),
    (["record", str(DATA / "RSN77_SFERN_PUL164-hor1.AT2"), "--scale", "2", "--fit"], "either scale or fit"),
    (["record", str(DATA / "RSN77_SFERN_PUL164-hor1.AT2"), "--time-scale", "-4"], "time_scale"),
])
def test_bad_input_exits_1_with_one_line(argv, msg, tmp_path, capsys):
    rc, out, err = _run(capsys, *argv, "--data", str(tmp_path))
    assert rc == 1
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("shakebot run-motion: error:") and msg in lines[0]
    assert not (tmp_path / "sessions").exists()     # refused before anything was built or moved


def test_refused_trial_exits_1(rig_file, tmp_path, capsys):
    rig, _ = rig_file
    rc, out, err = _run(capsys, "pulse", "--pga", "1.0", "--pgv-pga", "0.5", "--rig", str(rig), "--data",
                        str(tmp_path), "--accept-nominal")
    assert rc == 1
    assert "trial refused: the motion does not fit the rig" in err
    assert list((tmp_path / "sessions").iterdir()) == []  # nothing recorded: the empty session is gone
    rc, out, err = _run(capsys, "pulse", "--pga", "0.3", "--pgv-pga", "0.1", "--rig", str(rig), "--data",
                        str(tmp_path))
    assert rc == 1 and "no calibration" in err and "--accept-nominal" in err


def test_bad_rig_file_exits_1(tmp_path, capsys):
    bad = tmp_path / "rig.toml"
    bad.write_text('kind = "sim"\n[mechanics]\npulley_radius_m = -1\n')
    rc, out, err = _run(capsys, "pulse", "--pga", "0.3", "--pgv-pga", "0.1", "--rig", str(bad), "--data",
                        str(tmp_path))
    assert rc == 1 and "pulley_radius_m" in err


def test_sigterm_of_the_cli_in_real_time_stops_and_records(rig_file, tmp_path):
    """End to end: `shakebot run-motion --realtime` gets SIGTERM while the trial runs; the CLI's
    handler (engine.signals) stops the motion, the row says why, the exit status is 128 + 15."""
    import os
    import signal
    import subprocess
    import sys
    import time

    rig, _ = rig_file
    root = Path(__file__).resolve().parent.parent
    proc = subprocess.Popen(
        [sys.executable, "-m", "shakebot_tui", "run-motion", "pulse", "--pga", "0.3", "--pgv-pga", "0.1",
         "--rig", str(rig), "--data", str(tmp_path), "--session", "rt", "--accept-nominal", "--no-camera",
         "--realtime", "--json"],
        cwd=root, env=dict(os.environ, PYTHONPATH=str(root)), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True)
    try:
        end = time.monotonic() + 60
        line = ""
        while "trial 1 started" not in line and time.monotonic() < end:
            line = proc.stderr.readline()
            assert line or proc.poll() is None, "run-motion ended before the trial started"
        time.sleep(0.5)   # real time: the bed is moving to the start position now
        proc.send_signal(signal.SIGTERM)
        proc.wait(30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 128 + signal.SIGTERM
    sdir = next((tmp_path / "sessions").iterdir())
    rows = read_trials(sdir)
    assert len(rows) == 1 and rows[0]["outcome"] == "aborted"
    assert rows[0]["reason"].startswith("signal: SIGTERM")


def test_the_row_keeps_the_specimen_geometry_and_the_simulated_specimens_own_answer(rig_file, tmp_path, capsys):
    """Issue 14 item 15: b and h go into trials.csv (what rocking theory needs), and so does what the
    simulated specimen itself did, beside the operator's response."""
    rig, spec = rig_file
    b, h = spec.get("half_width_m", 0.02), spec.get("half_height_m", 0.08)
    rc, out, err = _run(capsys, "pulse", "--pga", "0.45", "--pgv-pga", "0.1", "--half-width", str(b),
                        "--half-height", str(h), "--rig", str(rig), "--data", str(tmp_path), "--json",
                        "--accept-nominal", "--no-camera")
    assert rc == 0, err
    row = json.loads(out)
    assert row["half_width_m"] == b and row["half_height_m"] == h
    assert row["sim_response"] == "toppled" == row["response"]
    assert read_trials(next((tmp_path / "sessions").iterdir()))[0]["sim_response"] == "toppled"
