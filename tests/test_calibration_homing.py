"""Homing and switch-to-switch step counting against a minimal private test double (a bed whose
true step size and switch positions are hidden from the code under test), plus the sim rig when it
is available (tests/test_calibration_sim.py)."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from drivers.base import Clock, InputState, Inputs, StepOutput
from drivers.rig import Rig
from drivers.rigconfig import load_rig
from shakebot_tui.calibration.errors import CalibrationStopped, HomingError
from shakebot_tui.calibration.homing import home, measure_travel


class _Clock(Clock):
    realtime = False

    def __init__(self):
        self.t = 0.0

    def now(self):
        return self.t

    def sleep(self, dt):
        self.t += max(0.0, dt)


class _Bed(StepOutput, Inputs):
    """Steps emitted at their queued times move the bed by true_step_m each; switches trip at fixed
    true positions (left at x_left, right at x_left + travel). Faults: a dead or stuck switch."""

    def __init__(self, clock, true_step_m, x_start, x_left=0.0, travel=0.385, dead=None, stuck=None):
        self.clock, self.true_step_m = clock, true_step_m
        self.x0, self.x_left, self.travel = x_start, x_left, travel
        self.dead, self.stuck = dead, stuck
        self.times = np.zeros(0)
        self.dirs = np.zeros(0, dtype=np.int8)
        self.emitted_net = 0
        self.offset = 0
        self.total = 0

    def _emit(self):
        n = int(np.searchsorted(self.times, self.clock.now(), side="right"))
        if n:
            self.emitted_net += int(self.dirs[:n].sum())
            self.total += n
            self.times, self.dirs = self.times[n:], self.dirs[n:]

    def x(self):
        self._emit()
        return self.x0 + self.emitted_net * self.true_step_m

    def queue(self, times_s, dirs):
        self._emit()
        assert np.all(np.diff(times_s) > 0) and (self.times.size == 0 or times_s[0] > self.times[-1])
        assert times_s[0] >= self.clock.now()
        self.times = np.concatenate([self.times, times_s])
        self.dirs = np.concatenate([self.dirs, np.asarray(dirs, dtype=np.int8)])

    def queued_until(self):
        self._emit()
        return float(self.times[-1]) if self.times.size else self.clock.now()

    def position_steps(self):
        self._emit()
        return self.emitted_net + self.offset

    def steps_emitted(self):
        self._emit()
        return self.total

    def stop(self):
        self._emit()
        self.times, self.dirs = np.zeros(0), np.zeros(0, dtype=np.int8)

    def zero(self, position_steps=0):
        self._emit()
        self.offset = position_steps - self.emitted_net

    def state(self):
        x = self.x()
        left = x <= self.x_left
        right = x >= self.x_left + self.travel
        if self.dead == "left_limit":
            left = False
        if self.dead == "right_limit":
            right = False
        if self.stuck == "left_limit":
            left = True
        return InputState(left_limit=left, right_limit=right)

    def add_callback(self, callback):
        pass

    def remove_callback(self, callback):
        pass


def _rig(true_step_m=81.0e-6, x_start=0.2, **kw):
    cfg = load_rig()
    clock = _Clock()
    bed = _Bed(clock, true_step_m, x_start, **kw)
    return Rig(config=cfg, clock=clock, steps=bed, inputs=bed, accel=None, camera=None), bed


@pytest.mark.parametrize("x_start", [0.2, 0.002, -0.001])
def test_home_zeroes_at_left_switch(x_start):
    rig, bed = _rig(x_start=x_start)
    res = home(rig, speed_mps=0.05, slow_mps=0.005)
    # x = 0 at the true left trip point: the step count times the TRUE step equals the true position
    assert abs(rig.steps.position_steps() * bed.true_step_m - bed.x()) < 2 * bed.true_step_m
    assert not rig.inputs.state().left_limit
    assert res.park_m == pytest.approx(rig.config.mechanics.travel_margin_m, abs=2 * 81.4e-6)


@pytest.mark.parametrize("true_step", [80.1e-6, 81.4e-6, 82.3e-6])
def test_measure_travel_recovers_true_step(true_step):
    rig, bed = _rig(true_step_m=true_step, travel=0.385)
    res = measure_travel(rig, speed_mps=0.05, slow_mps=0.005, passes=2)
    assert abs(res.step_m / true_step - 1) < 0.002
    assert len(res.counts) == 2 and res.fit().rms_m < 1e-4
    assert abs(rig.steps.position_steps() * true_step - bed.x()) < 2 * true_step


def test_dead_left_switch_is_a_clear_error_not_a_loop():
    rig, bed = _rig(dead="left_limit")
    with pytest.raises(HomingError, match="left limit switch never triggered"):
        home(rig, speed_mps=0.05, slow_mps=0.005)
    assert rig.steps.queued_until() <= rig.clock.now()  # motor stopped


def test_dead_right_switch_fails_travel_measurement():
    rig, bed = _rig(dead="right_limit")
    with pytest.raises(HomingError, match="right limit switch never triggered"):
        measure_travel(rig, speed_mps=0.05, slow_mps=0.005)


def test_stuck_switch_is_reported():
    rig, bed = _rig(stuck="left_limit")
    with pytest.raises(HomingError, match="stuck"):
        home(rig, speed_mps=0.05, slow_mps=0.005)


def test_timeout_bounds_homing():
    rig, bed = _rig(dead="left_limit")
    with pytest.raises(HomingError, match="timed out"):
        home(rig, speed_mps=0.02, slow_mps=0.005, timeout_s=1.0)
    assert rig.clock.now() < 1.5


def test_stop_event_stops_homing():
    rig, bed = _rig()
    ev = threading.Event()
    seen = []

    def progress(frac, msg):
        seen.append((frac, msg))
        ev.set()

    with pytest.raises(CalibrationStopped):
        home(rig, progress=progress, stop_event=ev)
    assert seen and 0.0 <= seen[0][0] <= 1.0


def test_bad_speeds_refused():
    rig, _ = _rig()
    with pytest.raises(ValueError, match="slow_mps"):
        home(rig, speed_mps=0.01, slow_mps=0.02)
