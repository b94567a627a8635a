"""The fault-injection matrix on the simulated rig (fast virtual clock).

For each interlock a fault is injected at 40 % of a trial's motion from a chunk hook (the worker
thread, between streamed chunks) through the SIMULATOR's fault API (switch, e-stop, alarm,
accelerometer, camera) - so the engine must notice it the way it would on hardware: input edge
callbacks, input polling, sensor health. Checked each time: the steps stop within one lookahead
window (against an independently generated schedule) and the true bed is still afterwards, the
reason is in the trial row on disk, the engine stays FAULTED (motion refused) until acknowledged,
and the earlier trial's row and time series read back byte-identical.
"""

import time
from pathlib import Path

import numpy as np
import pytest

from drivers.rigconfig import load_rig
from shakebot_tui.engine.api import (
    Acknowledge, Engine, Faulted, Home, HomingDone, MotionRequest, Refused, RunTrial, SpecimenInfo, State,
    TrialCompleted,
)
from shakebot_tui.motion.pulses import cosine_parameters, cosine_pulse
from shakebot_tui.motion.stepgen import generate_steps
from shakebot_tui.storage.session import read_trials
from simrig import sim_rig

PGA, KAPPA = 0.3, 0.1
PULSE = RunTrial(MotionRequest("pulse", pga_g=PGA, pgv_pga_s=KAPPA), SpecimenInfo("rock-1", 0.5, 15.0),
                 accept_nominal=True)


@pytest.fixture
def rig():
    r = sim_rig()
    yield r
    r.close()


def _engine(rig, tmp_path):
    eng = Engine(rig, data_dir=tmp_path, session_name="faults", use_camera=False)
    eng.start()
    return eng


def _do(eng, cmd, timeout=60.0):
    eng.submit(cmd)
    assert eng.wait_idle(timeout), "engine did not finish the command"
    return eng.poll_events()


def _home(eng):
    evs = _do(eng, Home())
    done = [e for e in evs if isinstance(e, HomingDone)]
    assert done and done[-1].ok, evs
    assert eng.state is State.READY


def _completed(evs):
    rows = [e for e in evs if isinstance(e, TrialCompleted)]
    assert len(rows) == 1, evs
    return rows[0]


def _refused(evs, text):
    r = [e for e in evs if isinstance(e, Refused)]
    assert r, f"expected a refusal containing {text!r}, got {evs}"
    assert text in r[-1].reason, r[-1].reason


# ----------------------------------------------------------------------------- fault matrix

def _inject(name):
    def limit(rig, eng):
        rig.sim.faults.trip_limit("right")

    def estop(rig, eng):
        rig.sim.faults.press_estop()

    def soft_estop(rig, eng):
        eng.estop("test button")

    def alarm(rig, eng):
        rig.sim.faults.set_alarm(True)

    def accel(rig, eng):
        rig.sim.faults.unplug_accelerometer()

    def garbage(rig, eng):
        rig.sim.faults.accelerometer_garbage(True)

    def camera(rig, eng):
        rig.sim.faults.camera_lost(True)

    def boom(rig, eng):
        raise RuntimeError("injected worker failure")

    def driver_error(rig, eng):
        def read():
            raise OSError("device reports I/O error")   # a driver call failing inside the worker
        rig.accel.read = read
    return {"limit_switch": limit, "estop": estop, "software_estop": soft_estop, "driver_alarm": alarm,
            "accelerometer_lost": accel, "accelerometer_garbage": garbage, "camera_lost": camera, "worker_exception": boom,
            "driver_exception": driver_error}[name]


CLEAR = {
    "driver_exception": lambda rig: rig.accel.__dict__.pop("read", None),
    "limit_switch": lambda rig: rig.sim.faults.release_limit("right"),
    "estop": lambda rig: rig.sim.faults.release_estop(),
    "driver_alarm": lambda rig: rig.sim.faults.set_alarm(False),
    "accelerometer_lost": lambda rig: rig.sim.faults.plug_accelerometer(),
    "accelerometer_garbage": lambda rig: rig.sim.faults.accelerometer_garbage(False),
    "camera_lost": lambda rig: rig.sim.faults.camera_lost(False),
}
REASON = {"software_estop": "estop", "accelerometer_garbage": "accelerometer_lost",
          "driver_exception": "worker_exception"}
HELD = ("estop", "driver_alarm")
RECOVER = ("estop", "limit_switch", "worker_exception")  # re-home and run trial 3 (slower: a few)  # acknowledging is refused while these are still active


def _steps_in_window(t_rel, window):
    """Independent bound: steps the pulse schedule holds in (t_rel, t_rel + window]."""
    s = generate_steps(cosine_pulse(PGA, KAPPA), load_rig().mechanics.step_m)
    return int(np.count_nonzero((s.times_s > t_rel) & (s.times_s <= t_rel + window)))


@pytest.mark.parametrize("fault", ["limit_switch", "estop", "software_estop", "driver_alarm",
                                   "accelerometer_lost", "accelerometer_garbage", "camera_lost",
                                   "worker_exception", "driver_exception"])
def test_fault_matrix(rig, tmp_path, fault):
    assert rig.accel is not None and rig.camera is not None  # the default sim rig has both
    eng = _engine(rig, tmp_path)
    try:
        _home(eng)
        first = _completed(_do(eng, PULSE)).row
        ts1 = (Path(eng.session.path) / first["timeseries"]).read_bytes()
        shot = {}
        inject = _inject(fault)

        def hook(info):
            if info.phase == "motion" and info.progress >= 0.4 and not shot:
                shot.update(steps=info.steps_emitted, t=info.t, progress=info.progress)
                inject(rig, eng)
        eng.add_chunk_hook(hook)
        evs = _do(eng, PULSE)
        eng._worker.chunk_hooks.clear()
        assert shot, "the fault was never injected"
        # steps stopped within one lookahead window of the fault
        la = rig.config.stepper.lookahead_s
        after = rig.steps.steps_emitted() - shot["steps"]
        dur = cosine_parameters(PGA, KAPPA)["duration_s"]
        assert after <= _steps_in_window(shot["progress"] * dur, la), (after, fault)
        if fault not in ("accelerometer_lost", "accelerometer_garbage", "camera_lost", "driver_exception"):
            assert after == 0  # an input edge / e-stop / exception stops the output at once
        # ... and the true bed stays still afterwards
        now = rig.clock.now()
        rig.clock.sleep(0.5)
        xs = rig.sim.true_position(np.array([now + 0.2, now + 0.5]))
        assert abs(xs[1] - xs[0]) < 1e-4
        # the fault reason is in the trial row, on disk
        row = _completed(evs).row
        want = REASON.get(fault, fault)
        assert row["outcome"] == "aborted" and row["reason"].startswith(want), row["reason"]
        disk = read_trials(eng.session.path)
        assert disk[-1] == row and row["trial"] == 2
        faults = [e for e in evs if isinstance(e, Faulted)]
        assert faults and faults[0].fault.reason == want and faults[0].fault.requires_ack
        # faulted until acknowledged: nothing restarts by itself, motion commands are refused
        assert eng.state is State.FAULTED
        assert eng.telemetry.snapshot().fault.reason == want
        e_before = rig.steps.steps_emitted()
        _refused(_do(eng, PULSE), "acknowledge the fault first")
        _refused(_do(eng, Home()), "acknowledge the fault first")
        if fault in HELD:
            _refused(_do(eng, Acknowledge()), "still active")
            assert eng.state is State.FAULTED
        if fault in CLEAR:
            CLEAR[fault](rig)
        assert rig.steps.steps_emitted() == e_before
        _do(eng, Acknowledge())
        assert eng.state is State.IDLE  # the position is no longer trusted after an abrupt stop
        assert eng.telemetry.snapshot().fault is None
        if fault not in RECOVER:
            return
        _home(eng)
        third = _completed(_do(eng, PULSE)).row
        assert third["trial"] == 3 and third["outcome"] == "completed"
        # every earlier trial reads back intact
        disk = read_trials(eng.session.path)
        assert disk[0] == first and disk[1] == row and [r["trial"] for r in disk] == [1, 2, 3]
        assert (Path(eng.session.path) / first["timeseries"]).read_bytes() == ts1
    finally:
        eng.shutdown()


def test_estop_at_rest_faults_and_keeps_the_homing(rig, tmp_path):
    """An e-stop pressed while nothing moves still faults (input callback, no trial needed); the
    position stays trusted, so acknowledging (after the release) returns to READY."""
    eng = _engine(rig, tmp_path)
    try:
        _home(eng)
        rig.sim.faults.press_estop()
        deadline = time.monotonic() + 5
        while eng.state is not State.FAULTED and time.monotonic() < deadline:
            time.sleep(0.01)
        assert eng.state is State.FAULTED
        assert eng.telemetry.snapshot().fault.reason == "estop"
        _refused(_do(eng, Acknowledge()), "estop still active")
        rig.sim.faults.release_estop()
        _do(eng, Acknowledge())
        assert eng.state is State.READY and eng.telemetry.snapshot().homed
        assert _completed(_do(eng, PULSE)).row["outcome"] == "completed"
    finally:
        eng.shutdown()


def test_a_fault_raised_while_a_chunk_is_being_queued_never_lets_that_chunk_play(rig, tmp_path):
    """The race between the worker's last check and queue(): a trip from another thread lands just
    before the chunk is handed over. The chunk must be discarded at once, not after the next check."""
    eng = _engine(rig, tmp_path)
    try:
        _home(eng)
        real_queue = rig.steps.queue
        state = {"calls": 0, "armed": False, "t_trip": None, "pos_trip": None}

        def racing_queue(times, dirs):
            state["calls"] += 1
            if state["armed"] and state["t_trip"] is None and state["calls"] >= 4:
                state["t_trip"] = rig.clock.now()
                state["pos_trip"] = rig.steps.position_steps()
                eng.trip("estop", "pressed while the worker queued a chunk")  # "another thread"
            real_queue(times, dirs)

        rig.steps.queue = racing_queue
        state["armed"] = True
        evs = _do(eng, PULSE)
        assert state["t_trip"] is not None
        row = _completed(evs).row
        assert row["outcome"] == "aborted" and "estop" in row["reason"]
        # not one step of the racing chunk (nor any later one) was emitted
        assert rig.steps.position_steps() == state["pos_trip"]
        t = np.linspace(state["t_trip"], rig.clock.now(), 50)
        x = rig.sim.true_position(t)
        assert np.ptp(x) < 2 * rig.sim.true_step_m + 1e-4  # the bed settles, it does not go on moving
    finally:
        rig.steps.queue = real_queue
        eng.shutdown()


def test_a_trip_with_an_unlisted_reason_still_stops_the_motor_and_says_so():
    from types import SimpleNamespace

    from drivers.clock import ManualClock
    from shakebot_tui.engine.api import FaultReason
    from shakebot_tui.engine.interlocks import Interlocks

    stops = []
    steps = SimpleNamespace(stop=lambda: stops.append(1), steps_emitted=lambda: 7)
    il = Interlocks(SimpleNamespace(steps=steps), ManualClock(2.0))
    f = il.trip("bed_on_fire", "smoke")
    assert stops and il.event.is_set()
    assert f.reason is FaultReason.WORKER_EXCEPTION and "bed_on_fire" in f.detail and "smoke" in f.detail
    assert il.trip("estop").reason is FaultReason.WORKER_EXCEPTION          # the first fault wins
    assert f"{f.reason}" == "worker_exception" and f.describe().startswith("worker_exception: ")
