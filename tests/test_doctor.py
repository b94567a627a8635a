"""`shakebot doctor` on the simulated rig (healthy, then with injected faults: the truth) and on a
Pi rig whose devices are all missing (clear failures with fixes, exit 1, no traceback)."""

from __future__ import annotations

import json
import sys

from drivers.rig import build_rig
from drivers.rigconfig import PROFILES_DIR, load_rig
from shakebot_tui.cli import main
from shakebot_tui.commands.doctor import FAIL, PASS, SKIP, _split_fix, diagnose


def _json(capsys):
    return json.loads(capsys.readouterr().out)


def test_healthy_sim_rig_passes(capsys):
    rc = main(["doctor", "--json", "--seconds", "0.6"])
    out = _json(capsys)
    assert rc == 0 and out["ok"]
    rows = {(c["device"], c["check"]): c for c in out["checks"]}
    assert rows[("camera", "bed tags visible")]["detail"] == "seen [0, 1, 2, 3]"
    assert rows[("accelerometer", "checksum errors")]["status"] == PASS
    assert {c["status"] for c in out["checks"]} <= {PASS}


def _sim_rig_with(fault):
    def build(cfg):
        rig = build_rig(cfg, realtime=False)
        fault(rig.sim.faults)
        return rig
    return build


def _rows(checks):
    return {(c.device, c.check): c for c in checks}


def test_sim_faults_are_caught_with_fixes():
    cfg = load_rig(PROFILES_DIR / "rig-sim.toml")

    def faults(f):
        f.press_estop()
        f.set_alarm(True)
        f.occlude_tag(2)

    rows = _rows(diagnose(cfg, seconds=0.4, build=_sim_rig_with(faults)))
    assert rows[("inputs", "e-stop")].status == FAIL and "release" in rows[("inputs", "e-stop")].fix
    assert rows[("inputs", "driver alarm")].status == FAIL
    tags = rows[("camera", "bed tags visible")]
    assert tags.status == FAIL and "missing [2]" in tags.detail and tags.fix


def test_unplugged_and_garbage_accelerometer():
    cfg = load_rig(PROFILES_DIR / "rig-sim.toml")
    rows = _rows(diagnose(cfg, seconds=0.4, build=_sim_rig_with(lambda f: f.unplug_accelerometer())))
    r = rows[("accelerometer", "frames arriving")]
    assert r.status == FAIL and "configure-accelerometer" in r.fix
    rows = _rows(diagnose(cfg, seconds=0.4, build=_sim_rig_with(lambda f: f.accelerometer_garbage(True))))
    bad = [c for c in rows.values() if c.device == "accelerometer" and c.status == FAIL]
    assert bad  # garbage on the line never passes as a healthy sensor


def test_both_switches_active_is_a_wiring_fault():
    cfg = load_rig(PROFILES_DIR / "rig-sim.toml")

    def faults(f):
        f.trip_limit("left")
        f.trip_limit("right")

    rows = _rows(diagnose(cfg, seconds=0.2, build=_sim_rig_with(faults)))
    assert rows[("inputs", "limit switches")].status == FAIL
    assert "wiring" in rows[("inputs", "limit switches")].fix


def _missing_pi_rig(tmp_path):
    text = (PROFILES_DIR / "rig-pi.toml").read_text()
    text = text.replace('"/dev/ttyUSB0"', '"/dev/ttyUSB-shakebot-missing"')
    text = text.replace('source = "0"', 'source = "/dev/video-shakebot-missing"')
    p = tmp_path / "rig-pi-missing.toml"
    p.write_text(text)
    return p


def test_pi_rig_with_everything_missing_fails_clearly(tmp_path, capsys):
    rc = main(["doctor", "--rig", str(_missing_pi_rig(tmp_path)), "--json", "--seconds", "0.2"])
    captured = capsys.readouterr()
    out = json.loads(captured.out)
    assert rc == 1 and not out["ok"]
    assert "Traceback" not in captured.err
    by_dev = {c["device"]: c for c in out["checks"]}
    assert set(by_dev) == {"step output", "inputs", "accelerometer", "camera"}
    assert all(c["status"] == FAIL and c["fix"] for c in out["checks"])
    assert "ttyUSB-shakebot-missing" in by_dev["accelerometer"]["detail"]
    assert "video-shakebot-missing" in by_dev["camera"]["detail"]


def test_table_output_and_configure_on_the_pi_rig(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "300")  # one row per line
    monkeypatch.setitem(sys.modules, "pigpio", None)   # the library missing: its fix holds [brackets]
    rc = main(["doctor", "--rig", str(_missing_pi_rig(tmp_path)), "--configure-accelerometer",
               "--seconds", "0.2"])
    text = capsys.readouterr().out
    assert rc == 1
    assert "configure 115200" in text and "FAIL" in text and '".[pi]"' in text  # markup kept literal


def test_configure_is_skipped_on_the_sim_rig(capsys):
    rc = main(["doctor", "--configure-accelerometer", "--json", "--seconds", "0.3"])
    out = _json(capsys)
    assert out["checks"][0]["status"] == SKIP and rc == 0


def test_bad_rig_file_is_a_one_line_error(tmp_path, capsys):
    rc = main(["doctor", "--rig", str(tmp_path / "nope.toml")])
    err = capsys.readouterr().err
    assert rc == 1 and "file not found" in err and len(err.strip().splitlines()) == 1


def test_fix_extraction():
    assert _split_fix("x: missing (fix: do a (b) thing)") == ("x: missing", "do a (b) thing")
    assert _split_fix("x failed; fix: restart it") == ("x failed", "restart it")
    assert _split_fix("no hint") == ("no hint", "")


def test_pi_rig_without_estop_or_alarm_inputs_warns_instead_of_passing():
    """On a real rig an unconfigured e-stop/alarm input reads 'released' forever: not a PASS."""
    import dataclasses
    from types import SimpleNamespace

    from drivers.base import InputState
    from shakebot_tui.commands.doctor import WARN, check_inputs

    cfg = load_rig(PROFILES_DIR / "rig-pi.toml")
    assert cfg.inputs.estop_pin is None and cfg.inputs.alarm_pin is None  # as shipped
    rig = SimpleNamespace(simulated=False, config=cfg, inputs=SimpleNamespace(state=InputState))
    rows = _rows(check_inputs(rig))
    assert rows[("inputs", "e-stop")].status == WARN and "inputs.estop_pin" in rows[("inputs", "e-stop")].fix
    assert rows[("inputs", "driver alarm")].status == WARN
    wired = dataclasses.replace(cfg, inputs=dataclasses.replace(cfg.inputs, estop_pin=22, alarm_pin=23))
    rig = SimpleNamespace(simulated=False, config=wired, inputs=SimpleNamespace(state=lambda: InputState(estop=True)))
    rows = _rows(check_inputs(rig))
    assert rows[("inputs", "e-stop")].status == FAIL and rows[("inputs", "driver alarm")].status == PASS
