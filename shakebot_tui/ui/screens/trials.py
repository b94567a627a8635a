"""Running one trial from a screen: home first if needed, show the live gauges, hand back the row.

Shared by the profile replay and classroom screens (the PBR session and playback screens predate
it and keep their own copies of these few lines)."""

from __future__ import annotations

from typing import Any, Callable

from shakebot_tui.engine import api
from shakebot_tui.ui.widgets.runpanel import RunPanel


class TrialRunner:
    """runner.start(motion, specimen, caps) then feed every engine event to runner.on_event();
    on_done(row, report) runs when the trial's row is on disk, on_refused(reason) if the engine
    refused it (envelope, state), on_fault() when a fault ended it."""

    def __init__(self, app: Any, panel: RunPanel, *, on_done: Callable[[dict, Any], None],
                 on_refused: Callable[[str], None], on_fault: Callable[[], None]) -> None:
        self.app, self.panel = app, panel
        self.on_done, self.on_refused, self.on_fault = on_done, on_refused, on_fault
        self.active = False

    def start(self, motion: api.MotionRequest, specimen: api.SpecimenInfo,
              caps: Any = None, accept_miss: bool = False) -> None:
        """accept_miss: the operator confirmed a motion shown as predicted to miss the tolerance."""
        self.active = True
        self.panel.reset(since=self.app.snapshot.t)
        self.panel.set_mass(specimen.mass_kg)
        self.panel.set_title(f"Preparing: {motion.describe()}")
        if not self.app.snapshot.homed:
            self.app.engine.submit(api.Home())  # the worker finishes homing before the trial
        self.app.engine.submit(api.RunTrial(motion, specimen, caps=caps, accept_miss=accept_miss,
                                            accept_nominal=self.app.snapshot.calibration_nominal))

    def on_event(self, ev: Any) -> None:
        if not self.active:
            return
        if isinstance(ev, api.TrialStarted):
            self.panel.start_trial(ev.trial, ev.motion, ev.desired, self.app.snapshot.t)
        elif isinstance(ev, api.TrialCompleted):
            self.active = False
            self.on_done(dict(ev.row), ev.report)
        elif isinstance(ev, api.Refused) and isinstance(ev.command, (api.RunTrial, api.Home)):
            self.active = False
            self.on_refused(ev.reason)
        elif isinstance(ev, api.Faulted):
            self.active = False
            self.on_fault()
