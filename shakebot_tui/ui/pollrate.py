"""The console's telemetry poll rate: slower while the console itself or the tag tracker is short
of CPU.

Each poll redraws whatever is on screen, and Textual renders it on the main thread. On a large
terminal that costs most of a core (a 200x60 trial screen at 15 Hz: 80-100 % of this machine's
core). The main thread then holds the interpreter lock for so much of the time that the engine's
worker thread came back too late to refill the step queue (a step stall fault, the trial aborted),
and the tag tracker's thread processed 12-20 frames per second of 100.

So `UiLoad` measures the share of a core the main thread uses (its own CPU time, `time.thread_time`,
over wall time, windows of WINDOW_S). Over UI_BUDGET it halves the poll rate at once, down to
MIN_HZ. Below half the budget for CALM_WINDOWS windows in a row, it steps back up by one halving.
Separately, when the engine says the tracker skips camera frames (TelemetrySnapshot.perception_note,
from perception.budget), the console polls at SLOW_FACTOR of that rate until the note clears.
App.poll_hz stays the configured rate; app.poll_now_hz is the one the timer runs at (Hz).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable

from textual.widgets import Input

from shakebot_tui.engine.api import MOVING, TelemetrySnapshot

SLOW_FACTOR = 0.5    # of the poll rate while the tracker is short of CPU
UI_BUDGET = 0.30     # share of one core the console's main thread may use (rendering included)
WINDOW_S = 1.0       # s of wall time per load measurement
CALM_WINDOWS = 3     # windows under half the budget before the rate steps back up
MIN_HZ = 2.0         # the gauges never poll slower than this
MAX_LEVEL = 4        # halvings at most (a UiLoad's max_level: those that reach MIN_HZ)
# s: the interpreter's thread switch interval for a real-time console (`shakebot` sets it). The step
# streamer, the tag tracker and Textual's drawing share the interpreter lock, and a thread waiting
# for it may wait a whole interval per hand-over: at the default 5 ms a busy main thread made the
# streamer miss its 0.3 s lookahead. Not process-wide in tests: it made the suite 16.5 min.
SWITCH_INTERVAL_S = 0.001


@dataclass
class UiLoad:
    """The main thread's share of a core, and how many halvings of the poll rate it asks for.

    cpu / wall: the calling thread's CPU seconds and wall seconds (injectable for tests)."""

    budget: float = UI_BUDGET
    window_s: float = WINDOW_S
    cpu: Callable[[], float] = time.thread_time
    wall: Callable[[], float] = time.monotonic
    level: int = 0                 # halvings of the poll rate now
    max_level: int = MAX_LEVEL     # no more halvings than this (start(): down to MIN_HZ, no further)
    share: float | None = None     # the last window's share of a core
    _t0: tuple[float, float] | None = field(default=None, repr=False)
    _calm: int = 0

    def sample(self) -> int:
        """Call from the main thread after each poll; returns the level to poll at."""
        now = (self.wall(), self.cpu())
        if self._t0 is None:
            self._t0 = now
            return self.level
        dt = now[0] - self._t0[0]
        if dt < self.window_s:
            return self.level
        self.share = max(0.0, now[1] - self._t0[1]) / dt
        self._t0 = now
        if self.share > self.budget:
            self.level, self._calm = min(self.max_level, self.level + 1), 0
        elif self.share < 0.5 * self.budget:
            self._calm += 1
            if self._calm >= CALM_WINDOWS and self.level > 0:
                self.level, self._calm = self.level - 1, 0
        else:
            self._calm = 0
        return self.level


def visible_screens(stack: list[Any]) -> list[Any]:
    """The screens a poll redraws: the top one and, under modal dialogs, the one they cover
    (a screen under another full screen is not drawn, so updating it only cost CPU)."""
    out = []
    for screen in reversed(stack):
        out.append(screen)
        if not getattr(screen, "is_modal", False):
            break
    return out


def poll_rate_hz(base_hz: float, snap: TelemetrySnapshot, level: int = 0) -> float:
    """The poll rate (Hz): base_hz halved `level` times (the console's own load), and by
    SLOW_FACTOR while the tracker is degraded; never below MIN_HZ (or base_hz, if lower)."""
    hz = base_hz * 0.5 ** level * (SLOW_FACTOR if snap.perception_note else 1.0)
    return max(hz, min(MIN_HZ, base_hz))


def floor_level(base_hz: float) -> int:
    """The halvings that take base_hz to MIN_HZ (more would change nothing but the way back up)."""
    if base_hz <= MIN_HZ:
        return 0
    return min(MAX_LEVEL, math.ceil(math.log2(base_hz / MIN_HZ) - 1e-9))


def start(app: Any) -> None:
    """Arm the app's telemetry timer at its configured rate (app.poll_hz, Hz); app.ui_load is the
    UiLoad it follows (a new one unless set before)."""
    if getattr(app, "ui_load", None) is None:
        app.ui_load = UiLoad()
    app.ui_load.max_level = floor_level(float(app.poll_hz))
    app.poll_now_hz = float(app.poll_hz)
    app.poll_timer = app.set_interval(1.0 / app.poll_now_hz, app.poll)


def steady_cursor(app: Any, snap: TelemetrySnapshot) -> None:
    """While the bed moves, the focused text field does not blink its cursor; it blinks again once
    the bed has stopped and it has the focus (app.steady_fields: the fields held steady).

    Each blink redraws the screen: on a 200x60 one ~23 ms of main thread twice a second, about
    half the console's load at the MIN_HZ floor, and nobody types while the bed moves. Only the
    focused field is touched: turning an unfocused field's blink back on starts its timer, which
    then repaints a cursor nobody sees."""
    held: set[Any] | None = getattr(app, "steady_fields", None)
    if held is None:
        held = app.steady_fields = set()
    if snap.state in MOVING:
        field = app.focused
        if isinstance(field, Input) and field.cursor_blink:
            field.cursor_blink = False
            held.add(field)
        return
    for field in list(held):
        if not field.is_mounted:
            held.discard(field)
        elif field.has_focus:
            field.cursor_blink = True
            held.discard(field)


def follow(app: Any) -> None:
    """After a poll: steady the cursor while the bed moves; re-arm the timer when the load or the
    snapshot asks for another rate."""
    steady_cursor(app, app.snapshot)
    timer = getattr(app, "poll_timer", None)
    if timer is None:
        return
    want = poll_rate_hz(float(app.poll_hz), app.snapshot, app.ui_load.sample())
    if want != app.poll_now_hz:
        timer.stop()
        app.poll_now_hz = want
        app.poll_timer = app.set_interval(1.0 / want, app.poll)
