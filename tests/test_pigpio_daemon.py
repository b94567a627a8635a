"""The Pi 4 step output through the REAL pigpio client library (issue 13 item 12): `pigpio.pi()`
connects to an emulated pigpiod on loopback (tests/pigpiod_emulator.py, the daemon's socket
protocol) that plays the waves on a manual clock. The truth is the requested step times: the STEP
edges rebuilt from the pulses that crossed the socket must match them to the microsecond rounding,
never more than the lookahead queued, every finished wave deleted; a daemon error and a missing
daemon give clear errors."""

from __future__ import annotations

import socket

import numpy as np
import pytest

pigpio = pytest.importorskip("pigpio")   # in the test extra; the Pi installs it through the pi extra

from drivers.base import DriverError  # noqa: E402
from drivers.clock import ManualClock  # noqa: E402
from drivers.pigpio_steps import PigpioStepOutput, connect_pigpio  # noqa: E402
from pigpiod_emulator import WVAG, WVCAP, WVCLR, WVDEL, WVHLT, WVTXM, PigpiodEmulator  # noqa: E402
from test_pigpio_steps import DIR, PW_S, SETUP_S, STEP, RecordingPi, pump, random_motion, step_edges  # noqa: E402


@pytest.fixture
def daemon():
    clock = ManualClock(1000.0)
    backend = RecordingPi(clock, lookahead_s=0.3)
    emu = PigpiodEmulator(backend)
    yield clock, backend, emu
    emu.close()


def _output(clock, emu, lookahead=0.3):
    pi = connect_pigpio("127.0.0.1", emu.port)
    assert isinstance(pi, pigpio.pi)                     # the library itself, not a stand-in
    return PigpioStepOutput(clock, pi, step_pin=STEP, dir_pin=DIR, pulse_width_s=PW_S, dir_setup_s=SETUP_S,
                            lookahead_s=lookahead, start_thread=False)


def test_steps_cross_the_socket_exactly_with_a_bounded_queue(daemon):
    clock, backend, emu = daemon
    out = _output(clock, emu)
    times, dirs = random_motion(20_000, clock.now() + 0.05, seed=3)
    out.queue(times, dirs)
    worst = pump(out, backend, clock, 0.3)
    edges = step_edges(backend)
    assert edges.size == times.size
    assert np.max(np.abs(edges - times)) <= 0.5e-6 + 1e-9       # each step within the 1 us rounding
    assert out.steps_emitted() == 20_000 and out.position_steps() == int(dirs.astype(np.int64).sum())
    assert 0.1 < worst <= 0.3 and out.underruns() == 0
    assert not backend.waves and emu.errors == []              # every wave deleted, no bad request
    seen = set(emu.commands)
    assert {WVCLR, WVAG, WVCAP, WVTXM, WVDEL} <= seen           # padded waves, one-shot-sync, deleted
    assert backend.modes == {STEP: 1, DIR: 1}                  # both pins claimed as outputs
    out.close()


def test_stop_halts_the_daemon_and_nothing_plays_after(daemon):
    clock, backend, emu = daemon
    out = _output(clock, emu)
    times, dirs = random_motion(20_000, clock.now() + 0.05, seed=4)
    out.queue(times, dirs)
    for _ in range(40):                                        # 1.2 s in
        out.service()
        clock.t += 0.03
    n = len(emu.commands)
    out.stop()
    assert WVHLT in emu.commands[n:]
    emitted = out.steps_emitted()
    played = step_edges(backend)
    assert abs(played.size - emitted) <= 1 and 500 < emitted < 20_000
    clock.t += 1.0
    assert out.steps_emitted() == emitted and step_edges(backend).size == played.size
    out.close()


def test_a_daemon_error_is_a_driver_error_that_names_the_daemon_and_the_fix(daemon):
    clock, backend, emu = daemon
    out = _output(clock, emu)
    emu.fail[WVCAP] = -67                                      # PI_TOO_MANY_CBS
    times, dirs = random_motion(5_000, clock.now() + 0.05, seed=5)
    out.queue(times, dirs)
    with pytest.raises(DriverError, match=r"pigpiod could not make a wave .*No more CBs for waveform.*restart it"):
        out.service()
    assert step_edges(backend).size == 0                      # nothing was sent to play
    out.close()


def test_no_daemon_names_the_fix():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()                                                  # nothing listens there
    with pytest.raises(DriverError, match="cannot reach the pigpio daemon.*systemctl enable --now pigpiod"):
        connect_pigpio("127.0.0.1", port)
