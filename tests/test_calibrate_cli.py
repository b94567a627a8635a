"""`shakebot calibrate`: the whole sequence on a simulated rig with random hidden truths (JSON output,
record written), the planner landing a 0.2 m move with the saved record, and one-line errors with
nothing written on the bad paths."""

from __future__ import annotations

import copy
import json
import tomllib

import numpy as np
import pytest
import tomli_w

from drivers.rigconfig import DEFAULT_RIG, load_rig
from drivers.sim.camera_model import camera_truth
from drivers.sim.build import build_sim_rig
from shakebot_tui.calibration.homing import home
from shakebot_tui.calibration.moves import move_to, run_trajectory, settle
from shakebot_tui.calibration.record import calibrations_dir, load, load_latest
from shakebot_tui.cli import main
from shakebot_tui.motion.pulses import point_to_point

with open(DEFAULT_RIG, "rb") as _fh:
    BASE = tomllib.load(_fh)


def write_rig(tmp_path, seed, *, camera=None, faults=None):
    rng = np.random.default_rng(seed)
    data = copy.deepcopy(BASE)
    data["name"] = f"CLI rig {seed}"
    data["accelerometer"]["enabled"] = False
    data["camera"]["fps"] = 30.0
    data["camera"].update(camera or {})
    sim = data["sim"]
    sim["realtime"] = False
    sim["seed"] = seed
    sim["start_position_m"] = float(rng.uniform(0.05, 0.3))
    t = sim["truth"]
    t["belt_factor"] = float(rng.uniform(0.97, 1.03))
    t["backlash_m"] = float(rng.uniform(0.0, 6e-5))
    f = float(rng.uniform(950, 1150))
    t["camera"] = {"tag_size_m": float(rng.uniform(0.049, 0.0512)), "fx": f, "fy": f * float(rng.uniform(0.998, 1.002)),
                   "k1": float(rng.uniform(-0.12, 0.02))}
    if faults:
        sim["faults"] = faults
    path = tmp_path / f"rig-{seed}.toml"
    path.write_text(tomli_w.dumps(data))
    return path, data


def test_calibrate_all_json_recovers_hidden_truths_and_planner_lands(tmp_path, capsys):
    rig_path, data = write_rig(tmp_path, 7)
    data_dir = tmp_path / "data"
    # a corrupt newest record (a crash mid-copy, a bad edit) must not block a whole calibration,
    # which replaces it (it used to refuse: 'is not valid TOML'); a partial one names the way out
    cal_dir = calibrations_dir(data_dir, load_rig(rig_path).name)
    cal_dir.mkdir(parents=True)
    (cal_dir / "20000101-000000.toml").write_bytes(b"\xa1\x00 not toml")
    _fails(["calibrate", "steps", "--rig", str(rig_path), "--data", str(data_dir)], capsys,
           "run the whole calibration, which replaces it")
    code = main(["calibrate", "all", "--rig", str(rig_path), "--data", str(data_dir), "--samples", "6",
                 "--views", "9", "--seed", "3", "--json"])
    out = capsys.readouterr()
    assert code == 0, out.err
    res = json.loads(out.out)
    cfg = load_rig(rig_path)
    truth = data["sim"]["truth"]
    true_step = cfg.mechanics.step_m * truth["belt_factor"]
    assert abs(res["step_m"]["value"] / true_step - 1) < 0.002
    ratio = truth["camera"]["tag_size_m"] / cfg.camera.tag_size_m
    assert abs(res["sigma"]["value"] / ratio - 1) < 0.006          # (sub-pixel corner bias < 0.6 %)
    # with step_m and sigma calibrated on the same rig the sim's linear plant has gamma = 1 exactly
    assert abs(res["gamma"]["value"] - 1) < 0.002
    ct = camera_truth(cfg.camera, cfg.sim)
    assert abs(res["intrinsics"]["fx"] / ct.K[0, 0] - 1) < 0.01
    assert abs(res["intrinsics"]["fy"] / ct.K[1, 1] - 1) < 0.01
    for k in ("sigma", "gamma"):
        assert len(res[k]["residuals_m"]) == res[k]["samples"] >= 6 - res[k]["rejected"]
    rec = load(res["record"])
    assert rec == load_latest(data_dir, cfg.name)
    assert rec.step_m == res["step_m"]["value"] and rec.gamma == res["gamma"]["value"]
    assert rec.measured == ("step_m", "sigma", "gamma", "intrinsics")

    # the planner with the saved calibration lands a 0.2 m move within 0.5 mm (true position)
    rig = build_sim_rig(cfg, realtime=False)
    w = rig.sim
    home(rig, step_m=rec.step_m, speed_mps=0.08)
    move_to(rig, 0.06, rec.step_m)
    settle(rig, 0.3)
    x0 = float(w.true_position(rig.clock.now()))
    run_trajectory(rig, point_to_point(0.2, 0.3, 3.0), rec.step_m, gamma=rec.gamma)
    settle(rig, 0.3)
    assert abs(float(w.true_position(rig.clock.now())) - x0 - 0.2) < 0.5e-3
    rig.close()


def _fails(argv, capsys, match, code=1):
    got = main(argv)
    lines = capsys.readouterr().err.strip().splitlines()
    assert got == code
    # progress lines may precede it; the error is exactly one line, the last
    errors = [ln for ln in lines if ln.startswith("shakebot calibrate: error: ")]
    assert len(errors) == 1 and lines[-1] == errors[0]
    assert match in errors[0], errors[0]
    return errors[0]


def test_stuck_switch_is_a_fault_exit_2_and_writes_nothing(tmp_path, capsys):
    rig_path, _ = write_rig(tmp_path, 8, faults={"left_limit_at_s": 0.0})
    _fails(["calibrate", "steps", "--rig", str(rig_path), "--data", str(tmp_path / "d")], capsys, "stuck", code=2)
    assert not (tmp_path / "d").exists()


def test_no_tags_exits_1_and_writes_nothing(tmp_path, capsys):
    rig_path, _ = write_rig(tmp_path, 9, camera={"tag_ids": [0]}, faults={"occluded_tag": 0})
    _fails(["calibrate", "sigma", "--allow-nominal", "--rig", str(rig_path), "--data", str(tmp_path / "d"),
            "--samples", "6"], capsys, "sees none of the bed's tags")
    assert not (tmp_path / "d").exists()


@pytest.mark.parametrize("argv,match", [
    (["calibrate", "sigma", "--samples", "3", "--allow-nominal"], "at least 6"),
    (["calibrate", "gamma", "--samples", "2", "--allow-nominal"], "at least 5"),
    (["calibrate", "sigma"], "needs a calibrated step size"),
    (["calibrate", "gamma"], "needs a calibrated sigma"),
    (["calibrate", "steps", "--rig", "/nonexistent/rig.toml"], "file not found"),
    (["calibrate", "intrinsics", "--images", "/nonexistent/folder"], "not a folder"),
    (["calibrate", "sigma", "--samples", "100000000", "--allow-nominal"], "[1, 500]"),  # ran for ever
    (["calibrate", "intrinsics", "--views", "100000"], "[1, 200]"),
    (["calibrate", "steps", "--samples", "x"], "invalid int value"),  # argparse: was exit 2 + usage
])
def test_bad_input_exits_1(tmp_path, capsys, argv, match):
    try:
        _fails(argv + ["--data", str(tmp_path / "d")], capsys, match)
    except SystemExit as exc:  # argparse errors
        assert exc.code == 1
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and match in err[0], err
    assert not (tmp_path / "d").exists()


def test_data_folder_that_is_a_file_is_refused_before_homing(tmp_path, capsys):
    """Was: the whole calibration ran, then '[Errno 20] Not a directory' at the save."""
    f = tmp_path / "data.txt"
    f.write_text("keep me")
    err = _fails(["calibrate", "steps", "--data", str(f)], capsys, "is a file; give a folder")
    assert "homing" not in capsys.readouterr().err + err
    assert f.read_text() == "keep me"
