"""Safety interlocks: the first fault wins, the motor is stopped the moment a fault is raised.

`Interlocks.trip()` may be called from any thread (driver callbacks, the signal handler, the UI's
e-stop, the worker itself). It calls `rig.steps.stop()` at once, remembers the Fault and sets the
stop Event; the worker notices between chunks and records/reports it. Nothing clears a fault but
`clear()`, which the worker calls only for an Acknowledge whose cause is gone.
"""

from __future__ import annotations

import threading
from typing import TYPE_CHECKING, Callable

from shakebot_tui.engine.faults import Fault, FaultReason

if TYPE_CHECKING:
    from drivers.base import Clock
    from drivers.rigtypes import Rig

_INPUT_REASONS = {
    "estop": "estop",
    "alarm": "driver_alarm",
    "left_limit": "limit_switch",
    "right_limit": "limit_switch",
}


class Interlocks:
    def __init__(self, rig: Rig, clock: Clock, on_trip: Callable[[Fault], None] | None = None) -> None:
        self.rig = rig
        self.clock = clock
        self.event = threading.Event()          # set while a fault is pending or active
        self._lock = threading.Lock()           # never held while calling into drivers
        self._fault: Fault | None = None
        self._on_trip = on_trip
        self.expect_limits = False              # homing: the switches are the goal, not a fault

    # ---- raising --------------------------------------------------------------------------------
    def trip(self, reason: str, detail: str = "", *, requires_ack: bool = True) -> Fault:
        """Record the fault, then stop the motor now (the first fault since the last clear() wins).

        The fault is visible (event set) BEFORE the stop, so a worker that queues a chunk between
        its last check and this stop sees the fault on its re-check right after queue() and stops
        again - the chunk never plays."""
        try:
            t = float(self.clock.now())
        except Exception:  # noqa: BLE001 - a clock failure must not prevent the stop
            t = 0.0
        try:
            why = FaultReason(reason)
        except ValueError:   # a reason nobody listed still stops the motor, and says so
            why, detail = FaultReason.WORKER_EXCEPTION, f"unknown fault reason {reason!r}: {detail}"
        f = Fault(reason=why, detail=detail, t=t, requires_ack=requires_ack)
        with self._lock:
            if self._fault is None:
                self._fault, first = f, True
            else:
                f, first = self._fault, False
        self.event.set()
        self.rig.steps.stop()
        if first and self._on_trip is not None:
            self._on_trip(f)
        return f

    def on_input(self, name: str, active: bool, t: float) -> None:
        """Driver callback (debounced edge, driver thread); the engine removes it when it shuts down."""
        if not active:
            return
        reason = _INPUT_REASONS.get(name)
        if reason is None:
            return
        if reason == "limit_switch" and self.expect_limits:
            return
        self.trip(reason, f"{name.replace('_', ' ')} active at t = {t:.3f} s")

    def poll_inputs(self, ignore: frozenset[str] = frozenset()) -> None:
        """Read the inputs now (covers a missed edge) and trip on the first active one, except the
        names in `ignore` and, while `expect_limits`, the limit switches."""
        for name in self.rig.inputs.state().active():
            reason = _INPUT_REASONS.get(name)
            if name in ignore or reason is None or (reason == "limit_switch" and self.expect_limits):
                continue
            self.trip(reason, f"{name.replace('_', ' ')} active")
            return

    def trip_at_rest(self, active: list[str]) -> None:
        """At rest a limit switch may legitimately be active (parked on it after a fault); the
        e-stop and the driver alarm never are."""
        for name in ("estop", "alarm"):
            if name in active:
                self.trip(_INPUT_REASONS[name], f"{name} active")
                return

    # ---- state ----------------------------------------------------------------------------------
    @property
    def fault(self) -> Fault | None:
        with self._lock:
            return self._fault

    def clear(self) -> None:
        with self._lock:
            self._fault = None
        self.event.clear()
