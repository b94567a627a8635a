"""The console's SIGHUP / SIGTERM: stop the motor, record the trial, and make sure the process ends.

A hang-up (an SSH drop, `tmux kill-server`) delivers SIGHUP and then SIGCONT. Textual's Linux
driver answers SIGCONT by entering application mode again on the dead terminal: its new output
thread dies on its first flush (EIO), its queue of 30 writes fills, and the main thread then blocks
for ever in the shutdown's terminal reset. The motor had stopped and the trial was on disk, but the
console never exited (it kept polling the rig at 20-60 % of a core until `kill -9`).

A Python signal handler runs on the main thread between any two bytecodes, also while that thread
holds a lock the engine's trip needs (the telemetry's, the interlocks', a step driver's): tripping
from the handler could deadlock it. So the handler only does what takes no lock: it gives SIGCONT
back its default action (nothing to resume after a hang-up or a kill), writes the signal number to
a pipe and asks the app to exit. A thread started at install() reads the pipe, arms the
`ExitGuard` and trips the engine's "signal" fault (the step output stops at once and the worker
records the trial as aborted). If the process has not ended `deadline_s` after the signal, the
guard releases the engine and the rig itself (on a thread of its own, waited for at most
deadline_s) and ends the process with status 128 + signum.
"""

from __future__ import annotations

import os
import signal
import threading
from types import FrameType
from typing import Any, Callable

#: Seconds a signalled console may take to exit by itself (the engine's own shutdown joins the
#: worker for at most 5 s) before the guard ends it.
EXIT_DEADLINE_S = 10.0
#: Seconds the exit waits for a signal's motor stop (on the signal thread) before it releases.
STOP_WAIT_S = 2.0


class ExitGuard:
    """Ends the process if a graceful exit has not happened `deadline_s` after `arm()`.

    `release` stops and closes what must be closed; call it through `self.release()`, which runs it
    once whichever thread (the main thread's own exit or the guard) comes first. `exit_process` is
    os._exit (injectable, as is `wait(event, seconds) -> bool`, for tests)."""

    def __init__(self, release: Callable[[], None], *, deadline_s: float | None = None,
                 exit_process: Callable[[int], Any] = os._exit,
                 wait: Callable[[threading.Event, float], bool] | None = None) -> None:
        self._release = release
        self.deadline_s = EXIT_DEADLINE_S if deadline_s is None else deadline_s
        self._exit = exit_process
        self._wait = wait or (lambda ev, s: ev.wait(s))
        self.exited = threading.Event()   # set by release() once it has run to the end
        self.stopped = threading.Event()  # set once a signal's motor stop has run
        self.signalled = False            # a signal came: release() first waits for its stop
        self.thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self._released = False

    def release(self, timeout_s: float = -1) -> None:
        """Run `release` once (a second caller waits for the first, at most `timeout_s` if >= 0);
        after a signal, not before its motor stop has run (at most STOP_WAIT_S)."""
        if self.signalled:
            self.stopped.wait(STOP_WAIT_S)
        if not self._lock.acquire(timeout=timeout_s):
            return
        try:
            if not self._released:
                self._released = True
                self._release()
        finally:
            self._lock.release()
            self.exited.set()

    def arm(self, status: int) -> None:
        """Start the guard (once; later calls keep the first status)."""
        if self.thread is not None:
            return
        self.thread = threading.Thread(target=self._run, args=(status,), name="shakebot-exit-guard",
                                       daemon=True)
        self.thread.start()

    def _run(self, status: int) -> None:
        if self._wait(self.exited, self.deadline_s):
            return
        try:   # release on a thread of its own: it may block on a lock the stuck main thread holds
            releasing = threading.Thread(target=self.release, kwargs={"timeout_s": self.deadline_s},
                                         name="shakebot-exit-release", daemon=True)
            releasing.start()
            releasing.join(self.deadline_s)
        finally:
            self._exit(status)


def install(app: Any, guard: ExitGuard | None = None) -> list[int]:
    """Install the handler for SIGHUP and SIGTERM on `app` (a ShakebotApp: engine, rig, exit(),
    release()) and start the thread that acts on them; returns the list the signals received are
    appended to."""
    got_signal: list[int] = []
    guard = guard or ExitGuard(app.release)
    read_fd, write_fd = os.pipe()
    os.set_blocking(write_fd, False)

    def serve() -> None:
        try:
            data = os.read(read_fd, 1)   # the first signal's number (later ones change nothing)
        finally:
            os.close(read_fd)
        signum = data[0]
        guard.arm(128 + signum)   # the deadline runs from the signal, even if the stop blocks
        name = signal.Signals(signum).name
        try:
            stop_motor(app, f"the console received {name} (an SSH drop or a kill): motion stopped")
        finally:
            guard.stopped.set()

    def on_signal(signum: int, _frame: FrameType | None) -> None:
        # no lock taken here: the main thread may hold any of them (see the module docstring).
        # Every signal writes (a second one may interrupt this handler anywhere): the write end
        # is never closed, so no write can reach a reused descriptor; a full or closed pipe means
        # the first signal is on its way already.
        got_signal.append(signum)
        signal.signal(signal.SIGCONT, signal.SIG_DFL)
        guard.signalled = True
        try:
            os.write(write_fd, bytes([signum]))
        except OSError:
            pass
        app.exit()

    installed = False
    for sig in (signal.SIGHUP, signal.SIGTERM):
        try:
            signal.signal(sig, on_signal)
            installed = True
        except (ValueError, OSError):   # not the main thread, or a platform without the signal
            pass
    if installed:
        threading.Thread(target=serve, name="shakebot-signals", daemon=True).start()
    else:
        os.close(read_fd)
        os.close(write_fd)
    return got_signal


def stop_motor(app: Any, detail: str) -> None:
    """Fault the engine as "signal" (whatever it runs) and stop the step output, engine or not."""
    try:
        if app.engine is not None:
            app.engine.trip("signal", detail)
    finally:
        if app.rig is not None:
            app.rig.steps.stop()
