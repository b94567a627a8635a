"""Rig clocks: the real-time MonotonicClock, and ManualClock, a clock that moves only when told."""

from __future__ import annotations

import threading
import time

from drivers.base import Clock


class MonotonicClock(Clock):
    """Wall-independent monotonic time (s) for a real rig; sleep() really sleeps."""

    realtime = True

    def now(self) -> float:
        return time.monotonic()

    def sleep(self, dt: float) -> None:
        if dt > 0:
            time.sleep(dt)


class ManualClock(Clock):
    """Virtual time that moves only when told, s: sleep(dt) adds dt (negative dt is
    ignored) and `t` may be set directly. Nothing else happens on a sleep (unlike the sim's
    SimClock, which also advances the simulated rig), so a test or benchmark drives a driver step by
    step, deterministically."""

    realtime = False

    def __init__(self, t0: float = 0.0) -> None:
        self._lock = threading.Lock()
        self.t = float(t0)

    def now(self) -> float:
        return self.t

    def sleep(self, dt: float) -> None:
        with self._lock:
            self.t += max(0.0, float(dt))

