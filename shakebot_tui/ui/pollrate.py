"""The console's telemetry poll rate: slower while the tag tracker is short of CPU.

When the engine says the tracker skips camera frames (TelemetrySnapshot.perception_note, from
perception.budget) the console's own work competes for the same CPU, so it polls (and redraws
the gauges) at SLOW_FACTOR of its rate until the note clears, then at its full rate again.
App.poll_hz stays the configured rate; app.poll_now_hz is the one the timer runs at (Hz).
"""

from __future__ import annotations

from typing import Any

from shakebot_tui.engine.api import TelemetrySnapshot

SLOW_FACTOR = 0.5   # of the configured poll rate while the tracker is short of CPU


def poll_rate_hz(base_hz: float, snap: TelemetrySnapshot) -> float:
    """The poll rate (Hz) for this snapshot: base_hz, or SLOW_FACTOR x base_hz while degraded."""
    return base_hz * SLOW_FACTOR if snap.perception_note else base_hz


def start(app: Any) -> None:
    """Arm the app's telemetry timer at its configured rate (app.poll_hz, Hz)."""
    app.poll_now_hz = float(app.poll_hz)
    app.poll_timer = app.set_interval(1.0 / app.poll_now_hz, app.poll)


def follow(app: Any) -> None:
    """After a poll: re-arm the timer when the snapshot asks for another rate (not before start)."""
    timer = getattr(app, "poll_timer", None)
    if timer is None:
        return
    want = poll_rate_hz(float(app.poll_hz), app.snapshot)
    if want != app.poll_now_hz:
        timer.stop()
        app.poll_now_hz = want
        app.poll_timer = app.set_interval(1.0 / want, app.poll)
