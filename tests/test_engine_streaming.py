"""The chunk loop keeps the step queue fed over a 60 s record while another thread polls telemetry
at 20 Hz (fast virtual clock; the real-time measurement is `shakebot bench` -> benchmarks/engine.py).

What this measures on the fast clock: that the loop never hands the driver less than the lookahead
minus one chunk, never refills late, and that the sim step output (which counts every step queued
after its time) reports no underrun, with a UI-like reader hammering the telemetry lock - plus the
true bed following the record (simulator truth). Wall-clock scheduling jitter cannot show up on a
virtual clock; the benchmark measures it in real time.
"""

import threading
import time
from pathlib import Path

import numpy as np
import pytest

from shakebot_tui.engine.api import Engine, Home, MotionRequest, RunTrial, State, TrialCompleted
from shakebot_tui.motion.processing import record_trajectory
from shakebot_tui.motion.records import read_record
from shakebot_tui.storage.session import read_timeseries
from simrig import sim_rig

RECORD = Path(__file__).parent / "data" / "RSN6_IMPVALL.I_I-ELC180-hor1.AT2"   # El Centro 1940, 53.7 s
TIME_SCALE = 1.25   # similitude lambda: 53.7 s x sqrt(1.25) > 60 s


def test_sixty_second_record_streams_without_underrun(tmp_path):
    rig = sim_rig(0.03)
    eng = Engine(rig, data_dir=tmp_path, session_name="long", use_camera=False)
    eng.start()
    polls = []
    stop = threading.Event()

    def ui():
        while not stop.is_set():
            t0 = time.perf_counter()
            snap = eng.telemetry.snapshot()
            tr = eng.telemetry.traces()
            polls.append((time.perf_counter() - t0, snap.state, tr["t"].size))
            stop.wait(0.05)
    th = threading.Thread(target=ui, daemon=True)
    th.start()
    try:
        eng.submit(Home())
        assert eng.wait_idle(60)
        eng.submit(RunTrial(MotionRequest("record", record_path=str(RECORD), time_scale=TIME_SCALE),
                            accept_nominal=True))
        assert eng.wait_idle(120)
        done = [e for e in eng.poll_events() if isinstance(e, TrialCompleted)]
    finally:
        stop.set()
        th.join(2)
        eng.shutdown()
    assert done, "the trial did not complete"
    row, rep = done[0].row, done[0].report
    assert row["outcome"] == "completed", row
    assert row["duration_s"] >= 60.0
    stream = rep["stream"]
    la = rig.config.stepper.lookahead_s
    print(f"\n60 s record: {stream['chunks']} chunks, underruns {stream['underruns']}, late refills "
          f"{stream['late_chunks']}, min queued {stream['min_queued_s'] * 1e3:.0f} ms (lookahead "
          f"{la * 1e3:.0f} ms), {len(polls)} telemetry polls, slowest poll "
          f"{max(p[0] for p in polls) * 1e3:.2f} ms")
    assert stream["underruns"] == 0 and row["underruns"] == 0
    assert rig.steps.underruns() == 0 and rig.steps.late_steps == 0
    assert stream["late_chunks"] == 0
    assert stream["min_queued_s"] >= la - 0.05 - 1e-9     # never less than lookahead - one chunk
    assert stream["chunks"] >= row["duration_s"] / 0.05
    assert any(p[1] is State.RUNNING for p in polls)
    # the true bed followed the record: simulator truth vs the desired trajectory (hidden belt factor)
    traj = record_trajectory(read_record(RECORD), time_scale=TIME_SCALE)
    ts = read_timeseries(Path(eng.session.path) / row["timeseries"])
    m = (ts["t_s"] >= 0) & (ts["t_s"] <= traj.duration_s)
    t_abs = ts["t_s"][m]
    belt = rig.sim.true_step_m / rig.config.mechanics.step_m
    x_left = float(rig.sim.plant.limits.left_trip_m)
    want = x_left + belt * (row["start_m"] + traj.position(t_abs))
    err = rig.sim.true_position(stream["t_start"] + t_abs) - want
    rms = float(np.sqrt(np.mean(err ** 2)))
    print(f"true bed vs desired: RMS {rms * 1e3:.3f} mm, max {np.max(np.abs(err)) * 1e3:.3f} mm over "
          f"{traj.duration_s:.1f} s (peak {np.max(np.abs(traj.x)) * 1e3:.0f} mm)")
    assert rms < 1e-3


def test_a_stalled_worker_faults_and_never_plays_overdue_steps(tmp_path):
    """A process frozen mid-motion for 2 s (Ctrl-Z, a swap storm; here a chunk hook that sleeps on
    the virtual clock): the queued lookahead runs out, and on resume the streamer stops the output
    instead of playing the overdue schedule in a burst. The trial is aborted with the stall as its
    reason, the engine faults, and the simulator's true bed never moves after the queue ran dry."""
    rig = sim_rig(0.03)
    eng = Engine(rig, data_dir=tmp_path, session_name="stall", use_camera=False)
    eng.start()
    la = rig.config.stepper.lookahead_s
    frozen: dict = {}

    def freeze(info):
        if info.phase == "motion" and info.progress > 0.3 and not frozen:
            frozen["t"] = info.t
            frozen["emitted"] = rig.steps.steps_emitted()
            rig.clock.sleep(2.0)
            frozen["after"] = rig.steps.steps_emitted()
    try:
        eng.submit(Home())
        assert eng.wait_idle(60)
        eng.add_chunk_hook(freeze)
        eng.submit(RunTrial(MotionRequest("pulse", pga_g=0.3, pgv_pga_s=0.1), accept_nominal=True))
        assert eng.wait_idle(60)
        done = [e for e in eng.poll_events() if isinstance(e, TrialCompleted)]
        state = eng.state
    finally:
        eng.shutdown()
    assert frozen, "the hook never ran"
    row = done[0].row
    assert row["outcome"] == "aborted" and row["reason"].startswith("step_stall"), row
    assert state == State.FAULTED
    # steps queued before the freeze played (at most one lookahead of them), nothing after it
    assert frozen["after"] > frozen["emitted"]
    assert rig.steps.steps_emitted() == frozen["after"]
    # the bed rings out once the queue ran dry (the belt carriage is lightly damped), then stays put
    ts = np.linspace(frozen["t"] + la + 0.6, rig.clock.now(), 50)
    assert np.ptp(rig.sim.true_position(ts)) < 2e-4
    assert rig.steps.late_steps == 0


def test_a_reversal_grazing_a_half_step_boundary_is_merged_to_what_the_step_driver_accepts():
    """A pulse whose peak overshoots a half-step boundary by a hair makes a forward/back step pair
    microseconds apart; the Pi's drivers refuse reversals closer than pulse width + DIR setup.
    The engine's merge window removes exactly such pairs (and the error bound still holds)."""
    from drivers.pulses import check_steps
    from drivers.rigconfig import G, load_rig
    from shakebot_tui.motion.pulses import cosine_pulse
    from shakebot_tui.motion.plan import merge_window_s
    from shakebot_tui.motion.stepgen import generate_steps, max_step_error_m

    cfg = load_rig()
    step = cfg.mechanics.step_m
    kappa = 0.1
    a_peak = None
    for delta in (2e-13, 1e-12, 4e-12):
        pga = (200.5 * step + delta) / (2.0 * G * kappa ** 2)  # peak displacement 2A = 2 PGA k^2
        traj = cosine_pulse(pga, kappa)
        raw = generate_steps(traj, step)
        close = np.nonzero((raw.dirs[1:] != raw.dirs[:-1]) & (np.diff(raw.times_s) < 12e-6))[0]
        if close.size:
            a_peak = pga
            break
    assert a_peak is not None, "no grazing pair produced; the test's geometry is off"
    with pytest.raises(ValueError):  # what the drivers would have done mid-motion
        check_steps(raw.times_s, raw.dirs, after_s=None, after_dir=1,
                    pulse_width_s=cfg.stepper.pulse_width_s, dir_setup_s=cfg.mechanics.dir_setup_s)
    merge = merge_window_s(cfg)
    sched = generate_steps(traj, step, merge_s=merge)
    check_steps(sched.times_s, sched.dirs, after_s=None, after_dir=1,
                pulse_width_s=cfg.stepper.pulse_width_s, dir_setup_s=cfg.mechanics.dir_setup_s)
    assert abs(int(np.sum(sched.dirs))) == 0  # still back where it started
    assert max_step_error_m(sched, traj) <= step / 2 + 0.5 * 1e-6 + 1e-9


def test_telemetry_underruns_count_trial_motions_not_late_positioning_steps(tmp_path):
    """The operator's 'underruns' figure is about trial timing: a late first step of a homing or
    positioning move (the driver counts those too) must not show up as a motion underrun."""
    rig = sim_rig()
    extra = {"n": 0}
    real = rig.steps.underruns
    rig.steps.underruns = lambda: real() + extra["n"]
    eng = Engine(rig, data_dir=tmp_path, use_camera=False)
    try:
        eng.start()
        eng.submit(Home())
        assert eng.wait_idle(60)
        extra["n"] += 5                       # the driver saw 5 late steps outside any trial
        eng.add_chunk_hook(lambda info: extra.__setitem__("n", extra["n"] + (info.phase == "motion"
                                                                              and info.progress < 0.2)))
        eng.submit(RunTrial(MotionRequest("pulse", pga_g=0.2, pgv_pga_s=0.1), accept_nominal=True))
        assert eng.wait_idle(60)
        motion_late = extra["n"] - 5
        assert motion_late >= 1
        assert eng.telemetry.snapshot().underruns == motion_late
    finally:
        eng.shutdown()
        rig.close()
