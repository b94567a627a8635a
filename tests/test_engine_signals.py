"""Process-level safety, in subprocesses on the simulated rig (fast clock):

- SIGTERM / SIGHUP / SIGINT (Ctrl-C) in the middle of a trial (an SSH drop): engine.signals' handler stops the motor
  at once, the interrupted trial is recorded as aborted with the signal as reason, the process exits
  128 + signum, and the earlier trial is intact on disk.
- kill -9 in the middle of a session: every completed trial is on disk, the files parse, and a new
  engine on the same session resumes the numbering without touching the earlier rows.
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from shakebot_tui.storage.session import Session, read_timeseries, read_trials

ROOT = Path(__file__).resolve().parent.parent

CHILD = r'''
import json, os, signal, sys, time, tomllib
from drivers.rig import build_rig
from drivers.rigconfig import DEFAULT_RIG, parse_rig
from shakebot_tui.engine import signals
from shakebot_tui.engine.api import Engine, Home, MotionRequest, RunTrial, SpecimenInfo, TrialCompleted

mode, data_dir, signame = sys.argv[1], sys.argv[2], sys.argv[3]
with open(DEFAULT_RIG, "rb") as fh:
    cfg = tomllib.load(fh)
cfg["sim"]["start_position_m"] = 0.03
rig = build_rig(parse_rig(cfg, DEFAULT_RIG), realtime=False)
eng = Engine(rig, data_dir=data_dir, session_name="crash", use_camera=False)
signals.install(eng)
eng.start()

def out(**kw):
    print(json.dumps(kw), flush=True)

import atexit
atexit.register(lambda: out(event="exit", steps=rig.steps.steps_emitted(), state=eng.state.value))
eng.submit(Home())
eng.wait_idle(60)
pulse = RunTrial(MotionRequest("pulse", pga_g=0.3, pgv_pga_s=0.1), SpecimenInfo("r", 0.5), accept_nominal=True)
state = {"trial": 0, "shot": False}

def hook(info):
    if info.phase == "motion" and info.progress >= 0.4 and not state["shot"]:
        state["shot"] = True
        out(event="mid", trial=info.trial, steps=info.steps_emitted)
        if mode == "signal" and info.trial == 2:
            os.kill(os.getpid(), getattr(signal, signame))
        time.sleep(0.3)   # wall time: let the main thread's handler / the parent's kill act
eng.add_chunk_hook(hook)
for n in range(1, 20):
    state["shot"] = n == 1   # no injection in the first trial
    eng.submit(pulse)
    eng.wait_idle(60)
    rows = [e.row for e in eng.poll_events() if isinstance(e, TrialCompleted)]
    out(event="done", trial=rows[-1]["trial"], outcome=rows[-1]["outcome"])
'''


def _child(tmp_path, mode, signame="SIGTERM"):
    script = tmp_path / "child.py"
    script.write_text(CHILD)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.Popen([sys.executable, str(script), mode, str(tmp_path / "data"), signame],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT, env=env)


def _events(proc, until, timeout=60.0):
    """Read JSON lines until `until(ev)` is true; returns the events read."""
    evs = []
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        line = proc.stdout.readline()
        if not line:
            break
        ev = json.loads(line)
        evs.append(ev)
        if until(ev):
            return evs
    raise AssertionError(f"child did not reach the expected point; events {evs}; stderr "
                         f"{proc.stderr.read() if proc.poll() is not None else ''}")


def _session_dir(tmp_path):
    dirs = list((tmp_path / "data" / "sessions").iterdir())
    assert len(dirs) == 1
    return dirs[0]


@pytest.mark.parametrize("signame", ["SIGTERM", "SIGHUP", "SIGINT"])   # SIGINT: Ctrl-C, exit 130
def test_signal_stops_motion_records_and_exits(tmp_path, signame):
    proc = _child(tmp_path, "signal", signame)
    try:
        evs = _events(proc, lambda e: e["event"] == "exit", timeout=90)
        proc.wait(30)
    finally:
        if proc.poll() is None:
            proc.kill()
    signum = getattr(signal, signame)
    assert proc.returncode == 128 + signum, (proc.returncode, proc.stderr.read())
    mid = [e for e in evs if e["event"] == "mid" and e["trial"] == 2][0]
    ex = evs[-1]
    assert ex["steps"] == mid["steps"], "steps continued after the signal"
    assert ex["state"] == "faulted"
    rows = read_trials(_session_dir(tmp_path))
    assert [r["trial"] for r in rows] == [1, 2]
    assert rows[0]["outcome"] == "completed" and rows[0]["reason"] is None
    assert rows[1]["outcome"] == "aborted"
    assert rows[1]["reason"].startswith("signal") and signame in rows[1]["reason"]
    for r in rows:
        ts = read_timeseries(_session_dir(tmp_path) / r["timeseries"])
        assert ts["t_s"].size > 100


def test_kill_9_mid_session_keeps_completed_trials_and_resumes(tmp_path):
    proc = _child(tmp_path, "loop")
    try:
        _events(proc, lambda e: e["event"] == "mid" and e["trial"] == 3, timeout=90)
        proc.send_signal(signal.SIGKILL)   # in the middle of trial 3's motion
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == -signal.SIGKILL
    sdir = _session_dir(tmp_path)
    rows = read_trials(sdir)
    assert [r["trial"] for r in rows] == [1, 2]
    assert all(r["outcome"] == "completed" for r in rows)
    for r in rows:
        ts = read_timeseries(sdir / r["timeseries"])
        assert ts["t_s"].size > 100 and set(ts) >= {"t_s", "commanded_m", "measured_m", "accel_mps2"}
    before = (sdir / "trials.csv").read_bytes()
    # the trial in flight left its trace (issue 13 item 6): trial 3, in its motion
    assert (sdir / "in-flight.toml").is_file() and "trial = 3" in (sdir / "in-flight.toml").read_text()
    # resume: reopening records trial 3 as interrupted, and a new engine continues the numbering
    s = Session.open_or_create(tmp_path / "data", "crash")
    assert s.path == sdir and s.next_trial == 4
    third = read_trials(sdir)[2]
    assert third["trial"] == 3 and third["outcome"] == "aborted" and not (sdir / "in-flight.toml").exists()
    assert third["reason"].startswith("interrupted: the process ended during the trial (")
    assert "s into the motion of" in third["reason"] and third["pga_g"] == rows[0]["pga_g"]
    proc2 = _child(tmp_path, "loop")
    try:
        _events(proc2, lambda e: e["event"] == "done", timeout=90)
    finally:
        proc2.kill()
        proc2.wait(10)
    rows2 = read_trials(sdir)
    assert rows2[:2] == rows and rows2[2] == third and rows2[3]["trial"] == 4 and rows2[3]["outcome"] == "completed"
    assert (sdir / "trials.csv").read_bytes().startswith(before)
