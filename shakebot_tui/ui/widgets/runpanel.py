"""Live gauges of a running motion: position along the travel, velocity and acceleration against
their limits, progress, and the commanded vs measured position trace."""

from __future__ import annotations

from typing import Any

import numpy as np
from textual.app import ComposeResult
from textual.containers import Vertical
from textual.widgets import ProgressBar

from drivers.rigconfig import G, Mechanics
from shakebot_tui.ui.text import phase_text
from shakebot_tui.engine.api import State, TelemetrySnapshot
from shakebot_tui.ui.widgets.gauge import Gauge
from shakebot_tui.ui.widgets.position import PositionBar
from shakebot_tui.ui.widgets.textline import TextLine
from shakebot_tui.ui.widgets.trace import Series, TracePlot


def trace_series(traces: dict[str, np.ndarray], since: float | None = None) -> list[Series]:
    """Commanded and measured bed displacement (mm, relative to the first commanded sample) from
    Engine.telemetry.traces(), keeping samples at rig time >= since."""
    t = np.asarray(traces.get("t", ()), float)
    cmd = np.asarray(traces.get("commanded", np.full_like(t, np.nan)), float)
    meas = np.asarray(traces.get("measured", np.full_like(t, np.nan)), float)
    keep = np.isfinite(t) & (t >= since if since is not None else True)
    t, cmd, meas = t[keep], cmd[keep], meas[keep]
    ok_c = np.isfinite(cmd)
    if t.size < 2 or not ok_c.any():
        e = np.zeros(0)
        return [Series("commanded", e, e, "cyan"), Series("measured", e, e, "yellow", dots=True)]
    x0 = cmd[ok_c][0]
    t = t - t[0]
    ok_m = np.isfinite(meas)
    return [Series("commanded", t[ok_c], (cmd[ok_c] - x0) * 1000.0, "cyan"),
            Series("measured", t[ok_m], (meas[ok_m] - x0) * 1000.0, "yellow", dots=True)]


SHAKE_PHASES = ("baseline", "motion")   # a trial's phases once the bed is at its start
TRACE_PERIOD_S = 0.25   # s of rig time between redraws of the trace (the gauges follow every poll)


class RunPanel(Vertical):
    """Refreshed from each telemetry tick via update(snapshot, traces)."""

    def __init__(self, mechanics: Mechanics, *, mass_kg: float = 0.0, id: str | None = None,
                 classes: str | None = None) -> None:
        super().__init__(id=id, classes=classes)
        self.mechanics = mechanics
        self.mass_kg = mass_kg
        self.since: float | None = None   # rig time the current trial started (trace window)
        self.shaking = False              # the trial's own motion began (peaks and trace restart)
        self._trace_t: float | None = None   # rig time of the trace's last redraw
        self._undrawn: dict[str, Any] | None = None   # traces given since, not drawn yet

    def compose(self) -> ComposeResult:
        m = self.mechanics
        yield TextLine(classes="run-title")
        yield TextLine(classes="run-phase")
        yield PositionBar(m.travel_between_switches_m, m.travel_margin_m)
        yield Gauge("vel", "m/s", m.max_velocity_mps, id="gauge-v")
        yield Gauge("acc", "g", m.max_acceleration_for(self.mass_kg), scale=1.0 / G, id="gauge-a")
        yield ProgressBar(total=100, show_eta=False, id="run-progress")
        yield TracePlot(unit="mm", title="displacement", id="run-trace")

    def set_title(self, text: str) -> None:
        self.query_one(".run-title", TextLine).show(text)

    def set_mass(self, mass_kg: float) -> None:
        self.mass_kg = mass_kg
        self.query_one("#gauge-a", Gauge).limit = self.mechanics.max_acceleration_for(mass_kg)

    def set_span(self, span: tuple[float, float] | None) -> None:
        self.query_one(PositionBar).set_span(span)

    def reset(self, since: float | None = None) -> None:
        """A new motion: clear the peaks and start the trace window at rig time `since`."""
        self.since = since
        self.shaking = False
        self._trace_t = self._undrawn = None
        for g in self.query(Gauge):
            g.reset_peak()
        self.query_one("#run-progress", ProgressBar).update(progress=0)

    def start_trial(self, trial: int, motion: Any, desired: dict[str, float] | None, since: float) -> None:
        """A trial began (api.TrialStarted): new peaks, its title, the planned peaks on the gauges."""
        self.reset(since=since)
        self.set_title(f"Trial {trial}: {motion.describe()}  (a: abort, F1: e-stop)")
        d = desired or {}
        self.query_one("#gauge-v", Gauge).planned = d.get("pgv_mps")
        pga = d.get("pga_g")
        self.query_one("#gauge-a", Gauge).planned = pga * G if pga is not None else None

    def update(self, snap: TelemetrySnapshot, traces: dict[str, Any] | None) -> None:
        if snap.state == State.RUNNING and snap.message in SHAKE_PHASES and not self.shaking:
            # the move to the start is over: peaks and trace are the motion's own from here
            self.shaking, self.since = True, snap.t
            for g in self.query(Gauge):
                g.reset_peak()
        self.query_one(PositionBar).set_position(snap.position_m, homed=snap.homed)
        self.query_one("#gauge-v", Gauge).set_value(snap.velocity_mps)
        self.query_one("#gauge-a", Gauge).set_value(snap.acceleration_mps2)
        self.query_one("#run-progress", ProgressBar).update(progress=100.0 * snap.trial_progress)
        self.query_one(".run-phase", TextLine).show(phase_text(snap.state, snap.message or "", snap.trial_progress))
        if traces is not None:
            self._undrawn = traces
        due = self._trace_t is None or not snap.t - self._trace_t < TRACE_PERIOD_S
        # the motion's last traces are drawn once it ends (traces None), not left to the throttle
        if self._undrawn is not None and (due or traces is None):
            self._trace_t = snap.t
            self.query_one("#run-trace", TracePlot).set_series(trace_series(self._undrawn, self.since))
            self._undrawn = None
