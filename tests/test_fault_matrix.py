"""The fault matrix (issue 13, Done when), with test_engine_faults.test_fault_matrix: every fault
the engine knows, injected a third of the way into a trial's motion on the simulated rig (virtual
clock), after a first trial completed. Each row checks the same four things against the simulator:

- the step output stopped within one lookahead of the fault (its detection delay added where the
  fault is a silence, such as a lost sensor), counted from the sim's emitted steps;
- the trial is recorded `aborted` with the fault's reason;
- the first trial's line of trials.csv is byte-identical;
- the engine ends in the state the fault calls for (FAULTED, or READY after an abort's ramp).

At the CLI (test_scheduled_faults_at_the_cli below) the scheduled faults exit 2 with the reason and
no traceback; Ctrl-C (exit 130) is in test_engine_signals, a full disk (exit 2, the row's `lost`) in
test_disk_faults, kill -9 (the in-flight record) in test_engine_signals."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import pytest

from drivers.rig import build_rig
from shakebot_tui.engine.api import Abort, Engine, Home, MotionRequest, RunTrial, TrialCompleted
from shakebot_tui.engine.states import State
from shakebot_tui.motion.pulses import cosine_parameters
from simrig import sim_rig

PGA, KAPPA = 0.3, 0.1
TRIAL = RunTrial(MotionRequest("pulse", pga_g=PGA, pgv_pga_s=KAPPA), accept_nominal=True)


@dataclass(frozen=True)
class Case:
    inject: Callable[[Engine, object], None]   # (engine, rig), in the worker between chunks
    reason: str                                 # the row's reason starts with this
    state: State
    delay_s: float = 0.0                        # detection delay of a silence (sensor lost)
    camera: bool = False


# test_engine_faults.test_fault_matrix covers the input and sensor faults (e-stop, software
# e-stop, alarm, limit switch, accelerometer lost or garbage, camera lost, worker and driver
# exceptions) with their acknowledge and recovery; these are the faults issue 13 added or changed.
CASES = {
    "position deviation": Case(lambda e, r: r.sim.set_payload_mass(200.0), "position_deviation",
                               State.FAULTED, delay_s=0.2, camera=True),
    "stall (frozen host)": Case(lambda e, r: r.clock.sleep(2.0), "step_stall", State.FAULTED),
    "signal (SIGTERM/SIGINT)": Case(lambda e, r: e.trip("signal", "SIGTERM"), "signal", State.FAULTED),
    "operator abort (ramped)": Case(lambda e, r: e.submit(Abort()), "operator abort", State.READY),
}


@pytest.mark.parametrize("name", list(CASES))
def test_fault_matrix(name, tmp_path):
    case = CASES[name]
    rig = sim_rig(0.03, camera=case.camera)
    eng = Engine(rig, data_dir=tmp_path, session_name="matrix", use_camera=case.camera)
    eng.start()
    shot: dict[str, float] = {}

    def hook(info) -> None:
        if info.phase == "motion" and info.trial == 2 and info.progress >= 0.3 and not shot:
            shot.update(t=info.t, steps=rig.steps.steps_emitted())
            case.inject(eng, rig)

    try:
        eng.submit(Home())
        assert eng.wait_idle(60) and eng.state is State.READY
        eng.submit(TRIAL)
        assert eng.wait_idle(120)
        first = [e for e in eng.poll_events() if isinstance(e, TrialCompleted)][0].row
        assert first["outcome"] == "completed"
        trials = eng.session.path / "trials.csv"
        before = trials.read_bytes()
        eng.add_chunk_hook(hook)
        eng.submit(TRIAL)
        assert eng.wait_idle(120)
        rows = [e.row for e in eng.poll_events() if isinstance(e, TrialCompleted)]
        state = eng.state
        emitted = rig.steps.steps_emitted()
    finally:
        eng.shutdown()
        rig.close()
    assert shot, "the fault was never injected"
    assert len(rows) == 1 and rows[0]["trial"] == 2
    row = rows[0]
    assert row["outcome"] == "aborted" and row["reason"].startswith(case.reason), row["reason"]
    assert trials.read_bytes().startswith(before)                       # trial 1 byte-identical
    assert state is case.state
    rate = cosine_parameters(PGA, KAPPA)["pgv_mps"] / rig.config.mechanics.step_m   # peak steps/s
    within = rig.config.stepper.lookahead_s + case.delay_s + 0.05
    assert emitted - shot["steps"] <= rate * within, (emitted - shot["steps"], rate * within)


# ---- the same faults at the CLI: `run-motion` exits 2 with the reason, no traceback ---------------

SCHEDULED = {"estop_at_s": "estop", "alarm_at_s": "driver_alarm", "right_limit_at_s": "limit_switch",
             "accel_unplug_at_s": "accelerometer_lost"}


def _motion_window(rig_file) -> tuple[float, float]:
    """Clock times (s) of the motion of the run-motion timeline (home, then the trial) on this rig:
    the virtual clock makes every run of it identical."""
    from drivers.rigconfig import load_rig

    rig = build_rig(load_rig(rig_file), realtime=False)
    eng = Engine(rig, data_dir=rig_file.parent / "probe", session_name="probe", use_camera=False)
    eng.start()
    seen: list[float] = []
    eng.add_chunk_hook(lambda info: seen.append(info.t) if info.phase == "motion" else None)
    try:
        eng.submit(Home())
        eng.wait_idle(60)
        eng.submit(TRIAL)
        eng.wait_idle(120)
    finally:
        eng.shutdown()
        rig.close()
    return min(seen), max(seen)


@pytest.mark.parametrize("key", list(SCHEDULED))
def test_scheduled_faults_at_the_cli(key, tmp_path, capsys):
    from shakebot_tui.cli import main
    from shakebot_tui.ui.testing import quick_rig_file

    plain = quick_rig_file(tmp_path)
    t0, t1 = _motion_window(plain)
    faulty = tmp_path / "rig-fault.toml"
    faulty.write_text(plain.read_text().replace("[sim.faults]\n", f"[sim.faults]\n{key} = {t0 + 0.3 * (t1 - t0)!r}\n"))
    base = ["run-motion", "pulse", "--pga", str(PGA), "--pgv-pga", str(KAPPA), "--data", str(tmp_path / "d"),
            "--session", "cli", "--accept-nominal", "--no-camera", "--json"]
    assert main([*base, "--rig", str(plain)]) == 0
    capsys.readouterr()
    trials = next((tmp_path / "d" / "sessions").iterdir()) / "trials.csv"
    before = trials.read_bytes()
    rc = main([*base, "--rig", str(faulty)])
    err = capsys.readouterr().err
    assert rc == 2 and "Traceback" not in err and f"FAULT {SCHEDULED[key]}" in err, err
    assert trials.read_bytes().startswith(before)
    rows = trials.read_text().splitlines()
    assert len(rows) == 3 and f"aborted,{SCHEDULED[key]}" in rows[-1]
