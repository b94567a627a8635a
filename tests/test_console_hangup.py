"""The console's SIGHUP / SIGTERM (commands.hangup): the motor stops, the trial is recorded, and the
process ends, also when Textual's shutdown cannot.

Before: a hang-up (SSH drop, `tmux kill-server`) during a trial stopped the motor and recorded the
trial, but the kernel's SIGCONT after the SIGHUP made Textual re-enter application mode on the dead
terminal, and the main thread blocked for ever on the output queue (the console had to be killed
with -9). The end-to-end test drives the real console in a pseudo-terminal and hangs it up.
"""

from __future__ import annotations

import os
import re
import select
import signal
import sys
import threading
import time
from pathlib import Path
from types import SimpleNamespace

import pytest

from shakebot_tui.commands import hangup
from shakebot_tui.storage.session import read_trials

ROOT = Path(__file__).resolve().parent.parent


class FakeApp:
    def __init__(self) -> None:
        self.calls: list[tuple] = []
        self.engine = SimpleNamespace(trip=lambda reason, detail: self.calls.append(("trip", reason, detail)))
        self.rig = SimpleNamespace(steps=SimpleNamespace(stop=lambda: self.calls.append(("stop",))))

    def exit(self) -> None:
        self.calls.append(("exit",))

    def release(self) -> None:
        self.calls.append(("release",))


def test_the_guard_releases_and_ends_the_process_when_the_exit_does_not_come():
    exits: list[int] = []
    app = FakeApp()
    guard = hangup.ExitGuard(app.release, exit_process=exits.append, wait=lambda ev, s: False)
    guard.arm(129)
    guard.thread.join(5)
    assert app.calls == [("release",)] and exits == [129]
    guard.arm(143)                 # armed once: the first status stands
    assert exits == [129]


def test_the_guard_stands_down_once_the_console_has_released():
    exits: list[int] = []
    app = FakeApp()
    guard = hangup.ExitGuard(app.release, exit_process=exits.append, deadline_s=30.0)
    guard.arm(129)
    guard.release()                # the main thread's own exit
    guard.thread.join(5)
    assert not guard.thread.is_alive()
    assert exits == [] and app.calls == [("release",)]
    guard.release()                # a second release is a no-op
    assert app.calls == [("release",)]


def test_a_release_in_progress_is_not_run_twice():
    started, go_on = threading.Event(), threading.Event()
    calls: list[str] = []

    def slow_release() -> None:
        calls.append("release")
        started.set()
        go_on.wait(5)

    guard = hangup.ExitGuard(slow_release)
    t = threading.Thread(target=guard.release)
    t.start()
    started.wait(5)
    guard.release(timeout_s=0.0)   # the guard's call while the main thread still releases
    go_on.set()
    t.join(5)
    assert calls == ["release"]


def _signalled(app, guard, raise_it):
    """Install the handler on app, run raise_it(), and give back the handlers as they were."""
    saved = {s: signal.getsignal(s) for s in (signal.SIGHUP, signal.SIGTERM, signal.SIGCONT)}
    signal.signal(signal.SIGCONT, lambda *_: app.calls.append(("resume",)))   # as Textual's driver
    try:
        got = hangup.install(app, guard)
        raise_it()
        return got
    finally:
        for s, h in saved.items():
            signal.signal(s, h)


@pytest.mark.parametrize("signum", [signal.SIGHUP, signal.SIGTERM])
def test_the_handler_stops_the_motor_and_drops_the_resume_on_sigcont(signum):
    app = FakeApp()
    exits: list[int] = []
    guard = hangup.ExitGuard(app.release, exit_process=exits.append, deadline_s=30.0)

    def raise_it() -> None:
        signal.raise_signal(signum)
        signal.raise_signal(signal.SIGCONT)    # a hang-up's SIGCONT: nothing may resume
        assert signal.getsignal(signal.SIGCONT) == signal.SIG_DFL

    try:
        got = _signalled(app, guard, raise_it)
        assert got == [signum]
        assert guard.stopped.wait(5)
        kinds = [c[0] for c in app.calls]
        trip = app.calls[kinds.index("trip")]
        assert kinds.index("trip") < kinds.index("stop")      # the fault first: the row says why
        assert trip[1] == "signal" and signal.Signals(signum).name in trip[2]
        assert ("exit",) in app.calls and ("resume",) not in app.calls
        assert guard.thread is not None and guard.thread.is_alive()   # armed, waiting for the exit
    finally:
        guard.release()
        if guard.thread is not None:
            guard.thread.join(5)
    assert exits == [] and app.calls.count(("release",)) == 1


def test_a_signal_while_the_main_thread_holds_the_engines_lock_does_not_deadlock():
    """The handler runs on the main thread wherever it is: here inside a lock the engine's trip
    needs (as Telemetry.snapshot() holds the telemetry's on every poll). Tripping from the handler
    waited for the lock for ever; the handler only hands the signal to its thread, which trips
    once the main thread lets go."""
    held = threading.Lock()
    app = FakeApp()

    def trip(reason: str, detail: str) -> None:
        with held:
            app.calls.append(("trip", reason, detail))

    app.engine = SimpleNamespace(trip=trip)
    exits: list[int] = []
    guard = hangup.ExitGuard(app.release, exit_process=exits.append, deadline_s=30.0)

    def raise_it() -> None:
        with held:                                  # the poll's snapshot, say
            signal.raise_signal(signal.SIGTERM)     # ... the handler must return here
            assert not guard.stopped.wait(0.2)      # the trip waits for the lock, not the handler
            assert ("exit",) in app.calls

    try:
        _signalled(app, guard, raise_it)
        assert guard.stopped.wait(5)
        assert [c[0] for c in app.calls if c[0] != "exit"] == ["trip", "stop"]
    finally:
        guard.release()
        if guard.thread is not None:
            guard.thread.join(5)
    assert exits == []


def test_a_second_signal_changes_nothing_and_the_deadline_runs_even_if_the_stop_blocks():
    """SIGTERM then SIGHUP back to back: one trip, the first signal's exit status. The step output
    here never returns from stop() (a hung pigpio socket, say): the guard is armed at the signal,
    not after the stop, so the process still ends at its deadline (exit injected)."""
    app = FakeApp()
    blocked, stopping = threading.Event(), threading.Event()
    app.rig = SimpleNamespace(steps=SimpleNamespace(stop=lambda: (stopping.set(), blocked.wait(30))))
    exits: list[int] = []
    done = threading.Event()
    guard = hangup.ExitGuard(app.release, exit_process=lambda st: (exits.append(st), done.set()),
                             deadline_s=0.5, wait=lambda ev, s: ev.is_set())   # the deadline passes at once

    def raise_it() -> None:
        signal.raise_signal(signal.SIGTERM)
        signal.raise_signal(signal.SIGHUP)

    try:
        got = _signalled(app, guard, raise_it)
        assert got == [signal.SIGTERM, signal.SIGHUP]
        assert done.wait(10)                      # ended while stop() still blocks
        assert exits == [128 + signal.SIGTERM] and not guard.stopped.is_set()
        assert stopping.wait(10)                  # the trip comes before the stop
        assert [c[0] for c in app.calls].count("trip") == 1
    finally:
        blocked.set()


def test_the_guard_ends_the_process_even_when_the_release_hangs():
    exits: list[int] = []
    stuck = threading.Event()
    guard = hangup.ExitGuard(lambda: stuck.wait(30), exit_process=exits.append, deadline_s=0.2)
    guard.arm(143)
    guard.thread.join(5)
    assert exits == [143]     # after ~2 x deadline_s, with the release still blocked
    stuck.set()


# ------------------------------------------------------------------------ the console in a pty
NO_GUARD = ("import sys; from shakebot_tui.commands import hangup; hangup.EXIT_DEADLINE_S = 3600.0; "
            "from shakebot_tui.cli import main; sys.exit(main(['--fast']))")
_ANSI = re.compile(rb"\x1b\[[0-9;?$>]*[A-Za-z]")


def _read_until(fd: int, needle: bytes, timeout_s: float, buf: bytearray) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        r, _, _ = select.select([fd], [], [], 0.05)
        if r:
            try:
                chunk = os.read(fd, 65536)
            except OSError:
                return False
            buf += chunk
            if needle in _ANSI.sub(b"", bytes(buf)):
                return True
    return False


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX pseudo-terminals")
@pytest.mark.parametrize("attempt", range(3))
def test_a_hang_up_during_a_trial_stops_records_and_exits(tmp_path, attempt):
    import fcntl
    import pty
    import struct
    import termios

    pid, fd = pty.fork()
    if pid == 0:   # the child: the console on the simulated rig, fast clock
        os.environ.update(SHAKEBOT_DATA=str(tmp_path), TERM="xterm-256color")
        os.chdir(ROOT)
        # the guard's deadline out of reach: the console must end by itself, not by the guard
        os.execv(sys.executable, [sys.executable, "-c", NO_GUARD])
    try:
        fcntl.ioctl(fd, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 80, 0, 0))
        buf = bytearray()
        assert _read_until(fd, b"press h to home", 60, buf), "the console did not open the rig"
        os.write(fd, b"h")
        assert _read_until(fd, b"READY", 60, buf), "homing did not finish"
        os.write(fd, b"r")
        assert _read_until(fd, b"RSN6", 30, buf)
        del buf[:]
        for _ in range(10):                         # until the folder tree has the focus
            for key in (b"\x1b[B", b"\r"):
                _read_until(fd, b"\x00", 0.5, buf)
                os.write(fd, key)
            if _read_until(fd, b"source PGA", 3, buf):
                break
        else:
            pytest.fail("the record did not load")
        for _ in range(10):                         # ctrl+r (Run) once the preview has its plan
            _read_until(fd, b"\x00", 0.5, buf)
            os.write(fd, b"\x12")
            if _read_until(fd, b"Keep clear of the table", 3, buf):
                break
        else:
            pytest.fail("the run dialog did not open")
        os.write(fd, b"y")
        assert _read_until(fd, b"RUNNING", 30, buf), "the trial did not start"
        _read_until(fd, b"\x00", 0.5 + 0.4 * attempt, buf)   # hang up at a different point each time
    finally:
        os.close(fd)                               # the hang-up: SIGHUP, then SIGCONT
    end = time.monotonic() + 60
    status = None
    while time.monotonic() < end:
        done, st = os.waitpid(pid, os.WNOHANG)
        if done:
            status = os.waitstatus_to_exitcode(st)
            break
        time.sleep(0.1)
    if status is None:
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
    assert status == 128 + signal.SIGHUP
    (session,) = (tmp_path / "sessions").iterdir()
    rows = read_trials(session / "trials.csv")
    assert len(rows) == 1
    assert rows[0]["outcome"] == "aborted" and rows[0]["reason"].startswith("signal:") and "SIGHUP" in rows[0]["reason"]
