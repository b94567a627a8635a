"""The simulated plant against its hidden truths: the bed follows the emitted steps times the
hidden belt factor, backlash is lost at reversals, the true acceleration matches the analytic one,
the switches trip where the truth puts them, the end stops stall the motor."""

from __future__ import annotations

import copy
import tomllib

import numpy as np
import pytest

from drivers.rigconfig import DEFAULT_RIG, parse_rig
from drivers.sim.build import build_sim_rig
from drivers.validate import ConfigError


def make_rig(truth=None, sim=None, faults=None, camera=False, accel=False, realtime=False):
    with open(DEFAULT_RIG, "rb") as fh:
        data = tomllib.load(fh)
    data = copy.deepcopy(data)
    data["camera"]["enabled"] = camera
    data["accelerometer"]["enabled"] = accel
    data["sim"].update(sim or {})
    data["sim"]["truth"].update(truth or {})
    data["sim"].setdefault("faults", {}).update(faults or {})
    return build_sim_rig(parse_rig(data, "test-rig.toml"), realtime=realtime)


def half_cosine_steps(distance_m, duration_s, step_m, t0):
    """Exact step times of x(t) = D/2 (1 - cos(pi t / T)): x crosses (k + 1/2) step (monotonic)."""
    n = int(np.floor(abs(distance_m) / step_m + 0.5))
    xk = (np.arange(n) + 0.5) * step_m
    t = t0 + duration_s / np.pi * np.arccos(1.0 - 2.0 * xk / abs(distance_m))
    return t, np.full(n, 1 if distance_m > 0 else -1, dtype=np.int8)


def run_until(rig, t_end, dt=0.02):
    while rig.clock.now() < t_end - 1e-12:
        rig.clock.sleep(dt)


def test_position_follows_steps_times_the_hidden_belt_factor():
    rig = make_rig(truth={"backlash_m": 0.0, "damping_ratio": 0.7})   # settled to 1e-9 m in time
    w = rig.sim
    bf = w.config.truth.belt_factor
    step = rig.config.mechanics.step_m
    x0 = w.config.start_position_m
    t, d = half_cosine_steps(0.1, 0.8, step, 0.05)
    rig.steps.queue(t, d)
    run_until(rig, 1.5)
    n = len(t)
    assert rig.steps.position_steps() == n and rig.steps.steps_emitted() == n
    assert w.true_position(1.5) == pytest.approx(x0 + n * step * bf, abs=1e-9)
    # and not the nominal step: the hidden factor is visible (0.37 % of 0.1 m = 0.37 mm)
    assert abs(w.true_position(1.5) - (x0 + n * step)) > 3e-4


def test_backlash_is_lost_at_every_reversal():
    b = 5e-5
    rig = make_rig(truth={"backlash_m": b, "damping_ratio": 0.7})   # settled to 1e-9 m between moves
    w = rig.sim
    s = rig.config.mechanics.step_m
    s_true = s * w.config.truth.belt_factor
    ends = []
    t0 = 0.05
    for sign in (+1, -1, +1, -1):
        t, d = half_cosine_steps(sign * 0.05, 0.5, s, t0)
        rig.steps.queue(t, d)
        t0 += 0.8
        run_until(rig, t0)
        ends.append(float(w.true_position(rig.clock.now())))
    n = len(t)
    travels = np.abs(np.diff(ends))
    assert travels == pytest.approx([n * s_true - b] * 3, abs=1e-9)


def cycloid_steps(distance_m, duration_s, step_m, t0):
    """Step times of the cycloidal move x = D (u - sin(2 pi u) / (2 pi)), u = t / T (monotonic,
    zero acceleration at both ends): x crosses (k + 1/2) step, found by inverse interpolation."""
    u = np.linspace(0.0, 1.0, 200_001)
    x = distance_m * (u - np.sin(2 * np.pi * u) / (2 * np.pi))
    n = int(np.floor(distance_m / step_m + 0.5))
    return t0 + duration_s * np.interp((np.arange(n) + 0.5) * step_m, x, u), np.ones(n, dtype=np.int8)


def test_true_acceleration_is_continuous_and_matches_the_motion():
    rig = make_rig(truth={"backlash_m": 0.0, "damping_ratio": 0.7})   # no resonant overshoot
    w = rig.sim
    s = rig.config.mechanics.step_m
    D, T, t0 = 0.1, 0.5, 0.1
    t, d = cycloid_steps(D, T, s, t0)
    rig.steps.queue(t, d)
    run_until(rig, 1.0)
    ts, a = w.true_acceleration(0.0, 1.0)
    assert len(ts) >= 1000 and np.all(np.diff(ts) <= 1e-3 + 1e-12)   # >= 1 kHz
    bf = w.config.truth.belt_factor
    u = np.clip((ts - t0) / T, 0.0, 1.0)
    ideal = bf * 2 * np.pi * D / T ** 2 * np.sin(2 * np.pi * u)      # analytic, m/s^2
    a_peak = bf * 2 * np.pi * D / T ** 2
    assert np.max(a) == pytest.approx(a_peak, rel=0.05)
    assert np.min(a) == pytest.approx(-a_peak, rel=0.05)
    # the bed lags the command by the driver + belt response (a few ms), then matches it
    dt = w.plant.dt
    resid = min(np.sqrt(np.mean((a[k:] - ideal[:len(a) - k]) ** 2)) for k in range(0, int(0.03 / dt)))
    assert resid < 0.05 * a_peak
    # continuous: sample-to-sample change far below one step's worth of a 2nd-order kick
    wn = 2 * np.pi * w.config.truth.natural_freq_hz
    assert np.max(np.abs(np.diff(a))) < 0.1 * wn ** 2 * s
    # velocity integrates back to the position change
    assert np.trapezoid(w.true_velocity(ts), ts) == pytest.approx(
        float(w.true_position(1.0) - w.true_position(0.0)), rel=1e-3)


def test_left_switch_trips_at_zero_fires_callback_and_stop_discards_queue():
    rig = make_rig()
    w = rig.sim
    s = rig.config.mechanics.step_m
    events = []

    def on_edge(name, active, t):
        events.append((name, active, t))
        if active and name == "left_limit":
            rig.steps.stop()

    rig.inputs.add_callback(on_edge)
    v = 0.02
    n = 3000  # would drive 0.24 m left, beyond the switch and the end stop
    t = 0.05 + np.arange(n) * s / v
    rig.steps.queue(t, -np.ones(n, dtype=np.int8))
    run_until(rig, 10.0, dt=0.05)
    assert [(e[0], e[1]) for e in events] == [("left_limit", True)]
    t_trip = events[0][2]
    assert abs(float(w.true_position(t_trip))) < v * w.plant.dt + 1e-6
    assert rig.inputs.state().left_limit
    # the queue was discarded at the edge: nothing left, nothing emitted after it
    assert rig.steps.queued_steps() == 0
    assert rig.steps.queued_until() == pytest.approx(rig.clock.now())
    emitted = rig.steps.steps_emitted()
    assert emitted == int(np.count_nonzero(t <= t_trip))
    assert not rig.inputs.state().alarm  # never reached the hard stop
    # moving back out releases the switch only past the hysteresis
    back = rig.clock.now() + 0.05 + np.arange(40) * s / v
    rig.steps.queue(back, np.ones(40, dtype=np.int8))
    run_until(rig, rig.clock.now() + 0.5)
    assert events[-1][:2] == ("left_limit", False)
    assert float(w.true_position(events[-1][2])) == pytest.approx(w.config.truth.switch_hysteresis_m, abs=2e-5)


def test_input_latency_delays_the_callbacks_not_the_switch():
    """With the hidden GPIO callback latency, the switch level changes at the true trip point but
    the callbacks run (and are stamped) that much later, so a stop() from a callback lets the steps
    due in the meantime through, as on the Pi."""
    lat = 0.003
    rig = make_rig(truth={"input_latency_s": lat})
    w = rig.sim
    s = rig.config.mechanics.step_m
    events, level_at_edge = [], []

    def on_edge(name, active, t):
        events.append((name, active, t))
        if active and name == "left_limit":
            rig.steps.stop()

    rig.inputs.add_callback(on_edge)
    v = 0.1  # 0.8 ms per step: a few steps fall inside the latency
    n = 3000
    t = 0.05 + np.arange(n) * s / v
    rig.steps.queue(t, -np.ones(n, dtype=np.int8))
    while not events and rig.clock.now() < 10.0:
        rig.clock.sleep(0.0005)
        if not level_at_edge and rig.inputs.state().left_limit:
            level_at_edge.append(rig.clock.now())
    run_until(rig, rig.clock.now() + 0.5)
    assert [(e[0], e[1]) for e in events] == [("left_limit", True)]
    t_cb = events[0][2]
    # the true edge: where the bed crossed x = 0 (independent of the callbacks)
    ts = np.arange(0.05, t_cb, w.plant.dt / 4)
    t_edge = ts[np.argmax(w.true_position(ts) <= 0.0)]
    assert t_cb == pytest.approx(t_edge + lat, abs=w.plant.dt + 1e-9)
    assert level_at_edge and level_at_edge[0] < t_cb  # state() saw the switch before the callback
    assert rig.steps.steps_emitted() == int(np.count_nonzero(t <= t_cb))
    assert rig.steps.steps_emitted() > int(np.count_nonzero(t <= t_edge))  # steps ran on meanwhile
    with pytest.raises(ConfigError, match=r"sim\.truth\.input_latency_s"):
        make_rig(truth={"input_latency_s": 0.5})


def test_right_switch_trips_at_the_true_travel():
    off = 0.0008
    rig = make_rig(truth={"right_switch_offset_m": off}, sim={"start_position_m": 0.37})
    w = rig.sim
    s = rig.config.mechanics.step_m
    events = []
    rig.inputs.add_callback(lambda n, a, t: events.append((n, a, t)))
    v = 0.02
    t = 0.05 + np.arange(500) * s / v
    rig.steps.queue(t, np.ones(500, dtype=np.int8))
    run_until(rig, 3.0)
    trip = [e for e in events if e[0] == "right_limit" and e[1]]
    assert trip
    assert float(w.true_position(trip[0][2])) == pytest.approx(0.385 + off, abs=2e-5)


def test_hard_end_stop_stalls_the_bed_and_the_driver_alarms():
    rig = make_rig()
    w = rig.sim
    s = rig.config.mechanics.step_m
    events = []
    rig.inputs.add_callback(lambda n, a, t: events.append((n, a)))
    t = 0.05 + np.arange(3000) * s / 0.05
    rig.steps.queue(t, -np.ones(3000, dtype=np.int8))   # nobody stops it
    run_until(rig, 6.0, dt=0.05)
    stop = -w.config.truth.end_stop_overtravel_m
    assert float(w.true_position(6.0)) == pytest.approx(stop, abs=1e-9)
    assert ("alarm", True) in events and rig.inputs.state().alarm
    assert w.plant.lost_steps > 0


def test_estop_cuts_the_motor_and_is_reported():
    rig = make_rig()
    w = rig.sim
    s = rig.config.mechanics.step_m
    events = []
    rig.inputs.add_callback(lambda n, a, t: events.append((n, a, t)))
    run_until(rig, 0.2)
    w.faults.press_estop()
    assert events == [("estop", True, pytest.approx(0.2))]
    x = float(w.true_position(rig.clock.now()))
    rig.steps.queue(rig.clock.now() + 0.01 + np.arange(200) * 1e-3, np.ones(200, dtype=np.int8))
    run_until(rig, 1.0)
    assert float(w.true_position(1.0)) == pytest.approx(x, abs=1e-9)
    w.faults.release_estop()
    assert events[-1][:2] == ("estop", False) and not rig.inputs.state().estop
    del s


def test_scheduled_faults_from_the_toml():
    rig = make_rig(faults={"estop_at_s": 0.5, "alarm_at_s": 0.75, "left_limit_at_s": 1.0})
    events = []
    rig.inputs.add_callback(lambda n, a, t: events.append((n, a, round(t, 9))))
    run_until(rig, 1.2, dt=0.1)
    assert events == [("estop", True, 0.5), ("alarm", True, 0.75), ("left_limit", True, 1.0)]


def test_forced_limit_and_release():
    rig = make_rig()
    rig.sim.faults.trip_limit("right")
    assert rig.inputs.state().right_limit
    rig.sim.faults.release_limit("right")
    assert not rig.inputs.state().right_limit
    with pytest.raises(ValueError, match="left, right"):
        rig.sim.faults.trip_limit("middle")


def test_lost_steps_only_beyond_the_motors_torque():
    rig = make_rig(truth={"lost_steps": True, "backlash_m": 0.0})
    w = rig.sim
    s = rig.config.mechanics.step_m
    w.set_payload_mass(2.0)
    a_max = w.plant.a_max_true()                     # tau / (r (m_c + m_s))
    # a half-cosine whose peak acceleration is 80 % of the limit: nothing lost
    D = 0.08
    T = np.pi * np.sqrt(D / 2 / (0.8 * a_max))
    t, d = half_cosine_steps(D, T, s, 0.05)
    rig.steps.queue(t, d)
    run_until(rig, 0.05 + T + 0.2)
    assert w.plant.lost_steps == 0
    # the same distance at 2x the limit: steps are lost, the bed falls short
    x_before = float(w.true_position(rig.clock.now()))
    T2 = np.pi * np.sqrt(D / 2 / (2.0 * a_max))
    t2, d2 = half_cosine_steps(-D, T2, s, rig.clock.now() + 0.05)
    rig.steps.queue(t2, d2)
    run_until(rig, rig.clock.now() + T2 + 0.3)
    assert w.plant.lost_steps > 0
    moved = x_before - float(w.true_position(rig.clock.now()))
    assert moved < len(t2) * s * w.config.truth.belt_factor - 10 * s


def test_late_steps_count_as_underrun():
    rig = make_rig()
    run_until(rig, 0.5)
    assert rig.steps.underruns() == 0
    rig.steps.queue(np.array([0.3, 0.6]), np.array([1, 1]))
    assert rig.steps.underruns() == 1
    with pytest.raises(ValueError, match="after everything (already )?queued"):
        rig.steps.queue(np.array([0.55]), np.array([1]))
    with pytest.raises(ValueError, match="strictly increasing"):
        rig.steps.queue(np.array([0.9, 0.8]), np.array([1, 1]))
    with pytest.raises(ValueError, match=r"\+1 or -1"):
        rig.steps.queue(np.array([0.9]), np.array([2]))


def test_sim_refuses_what_the_pi_step_driver_refuses():
    """A step closer than the STEP pulse (5 us) + 2 us, or a reversal closer than pulse + DIR setup
    (5 us, the CL86T's) + 2 us, cannot be played by pigpio/lgpio; the sim must not accept it either,
    or engine tests on the sim would pass motions that fault on the Pi."""
    rig = make_rig()
    t0 = 0.1
    with pytest.raises(ValueError, match="a step needs at least 7.0 us"):
        rig.steps.queue(t0 + np.array([0.0, 6e-6]), np.array([1, 1]))
    with pytest.raises(ValueError, match="direction reversal needs at least 12.0 us"):
        rig.steps.queue(t0 + np.array([0.0, 10e-6]), np.array([1, -1]))
    rig.steps.queue(t0 + np.array([0.0, 7.5e-6]), np.array([1, 1]))
    with pytest.raises(ValueError, match="direction reversal"):  # across two queue() calls too
        rig.steps.queue(np.array([t0 + 15e-6]), np.array([-1]))
    rig.steps.queue(np.array([t0 + 20e-6]), np.array([-1]))
    rig.steps.stop()                                  # a stop discards the queue: a fresh start
    rig.steps.queue(np.array([rig.clock.now() + 0.01]), np.array([1]))
    run_until(rig, rig.clock.now() + 0.02)
    assert rig.steps.position_steps() == 1


def test_max_ahead_records_the_longest_queue_ahead_of_the_clock():
    rig = make_rig()
    assert rig.steps.max_ahead_s == 0.0
    rig.steps.queue(np.array([0.1, 0.2]), np.array([1, 1]))
    run_until(rig, 0.15)
    now = rig.clock.now()
    rig.steps.queue(np.array([now + 0.25]), np.array([1]))
    assert rig.steps.max_ahead_s == pytest.approx(0.25)
    rig.steps.queue(np.array([now + 1.0]), np.array([1]))
    assert rig.steps.max_ahead_s == pytest.approx(1.0)


def test_zero_redefines_the_position_count():
    rig = make_rig()
    rig.steps.queue(0.01 + np.arange(10) * 1e-3, -np.ones(10))
    run_until(rig, 0.1)
    assert rig.steps.position_steps() == -10
    rig.steps.zero(0)
    assert rig.steps.position_steps() == 0 and rig.steps.steps_emitted() == 10


def test_bad_sim_keys_are_refused_by_name():
    with pytest.raises(ConfigError, match=r"sim\.truth\.belt_factor"):
        make_rig(truth={"belt_factor": 2.0})
    with pytest.raises(ConfigError, match=r"sim\.truth\.belt_fator.*unknown key"):
        make_rig(truth={"belt_fator": 1.0})
    with pytest.raises(ConfigError, match=r"sim\.faults\.estop_at_s"):
        make_rig(faults={"estop_at_s": -1.0})


def test_bad_sim_tables_name_the_file_key_and_allowed_values():
    with pytest.raises(ConfigError, match=r"^test-rig\.toml: sim\.start_position_m = 0\.6: .*\[-0\.0120, 0\.3970\] m"):
        make_rig(sim={"start_position_m": 0.6})
    with pytest.raises(ConfigError, match=r"^test-rig\.toml: sim\.camera\.noise_sd = 1: unknown key .*noise_std"):
        make_rig(sim={"camera": {"noise_sd": 1}}, camera=True)
    with pytest.raises(ConfigError, match=r"^test-rig\.toml: sim\.truth\.camera\.fxx = 1: unknown key .*fx, fy"):
        make_rig(truth={"camera": {"fxx": 1}}, camera=True)
    with pytest.raises(ConfigError, match=r"^test-rig\.toml: sim\.specimen\.half_widht_m = 0\.1: unknown key"):
        make_rig(sim={"specimen": {"half_widht_m": 0.1}})


def test_a_bad_camera_table_leaves_no_realtime_world_ticking():
    import threading

    before = {t for t in threading.enumerate() if t.name == "sim-world"}
    with pytest.raises(ConfigError, match="noise_sd"):
        make_rig(sim={"camera": {"noise_sd": 1}}, camera=True, realtime=True)
    left = [t for t in threading.enumerate() if t.name == "sim-world" and t not in before]
    assert not [t for t in left if t.is_alive()]


def test_bed_motion_matches_an_independent_continuous_simulation():
    """The plant vs scipy.signal.lsim of the hidden H(s) = wn^2/((tau s+1)(s^2+2 zeta wn s+wn^2))
    driven by the exact step staircase on a 5 us grid."""
    from scipy.signal import lsim

    rig = make_rig(truth={"backlash_m": 0.0, "lost_steps": False})  # random intervals = wild demands
    w = rig.sim
    tr = w.config.truth
    s = rig.config.mechanics.step_m
    rng = np.random.default_rng(3)
    t_steps = 0.02 + np.cumsum(rng.uniform(1e-4, 8e-4, 400))
    d = np.where(np.arange(400) < 250, 1, -1).astype(np.int8)
    rig.steps.queue(t_steps, d)
    run_until(rig, 0.4, dt=0.013)
    x0 = w.config.start_position_m
    tf = np.arange(0.0, 0.4, 5e-6)
    u = x0 + tr.belt_factor * s * np.concatenate([[0], np.cumsum(d)])[np.searchsorted(t_steps, tf, side="right")]
    wn = 2 * np.pi * tr.natural_freq_hz
    den = np.polymul([tr.driver_lag_s, 1.0], [1.0, 2 * tr.damping_ratio * wn, wn * wn])
    _, x_ref, _ = lsim(([wn * wn], den), u - x0, tf)
    tg = np.arange(0.0, 0.399, w.plant.dt)
    err = w.true_position(tg) - (x0 + np.interp(tg, tf, x_ref))
    assert np.max(np.abs(err)) < 0.01 * s       # within 1 % of a step (0.8 um)
