"""The console application: shell (header, footer, e-stop), telemetry polling, screen routing."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any, Callable, Iterable

from textual import events
from textual.app import App, SystemCommand
from textual.binding import Binding
from textual.notifications import SeverityLevel
from textual.screen import Screen

from shakebot_tui.engine import api
from shakebot_tui.engine.api import State, TelemetrySnapshot
from shakebot_tui.engine.api import MOVING
from shakebot_tui.ui import board, pollrate

ESTOP_KEYS = "f1,f12"
DOUBLE_ESCAPE_S = 0.6


class ShakebotApp(App):
    """The operator console.

    rig: the drivers.rigtypes.Rig; engine: an api.EnginePort, e.g. an api.Engine (started here if
    it is not running yet); calibration: the CalibrationRecord the engine uses (None: nominal).
    make_engine(**kw) builds a replacement Engine on the same rig (for a new named session or a
    new calibration); by default `api.Engine(rig, data_dir=data_dir, **kw)`.
    poll_hz: telemetry Hz, 10-20 (slower when the CPU is short: pollrate); start_screen: "home" or a screen.
    """

    countdown_s = 3          # the classroom's countdown before a shake (s shown)
    countdown_tick_s = 1.0   # one countdown step, wall s (tests shorten it)

    CSS_PATH = "app.tcss"
    TITLE = "Shakebot"
    BINDINGS = [
        Binding(ESTOP_KEYS, "estop", "E-STOP", priority=True, key_display="F1/F12",
                tooltip="Emergency stop: stops the motor at once (also Esc Esc)"),
        Binding("ctrl+q", "quit", "Quit", priority=True),
    ]

    def __init__(self, rig: Any, engine: Any, *, data_dir: str | Path,
                 make_engine: Callable[..., Any] | None = None, calibration: Any = None,
                 poll_hz: float = 15.0, start_screen: str = "home", config: Any = None,
                 connect: Callable[[], tuple[Any, Any]] | None = None,
                 start_profile: str | Path | None = None, projector_feed: bool = True) -> None:
        super().__init__()
        self.rig = rig
        self.engine = engine
        # connect() -> (rig, engine) opens the rig on a worker thread after the first screen is up
        # (a real rig's devices, or the sim camera's tables, take seconds); config is its RigConfig.
        self.config = config if config is not None else rig.config
        self._connect = connect
        self.connect_error: str | None = None
        self.data_dir = Path(data_dir)
        self._make_engine = make_engine
        self.calibration = calibration  # the CalibrationRecord in use (None: nominal)
        self.default_session = "console"  # session for trials started outside a PBR session
        self.calibration_settings: Any = None  # calibration.procedures.CalibrationSettings or None
        self.poll_hz = poll_hz
        self.start_screen = start_screen
        # a profile to open at start (`shakebot run PROFILE`): the replay or the classroom screen
        self.start_profile = Path(start_profile) if start_profile is not None else None
        self.snapshot: TelemetrySnapshot = TelemetrySnapshot()
        self.polls = 0
        self.ui_load: pollrate.UiLoad | None = None   # the console's CPU governor (pollrate.start)
        self._last_escape = -1e9
        self._fault_shown: Any = None
        self._listeners: list[Callable[[Any], None]] = []
        self.last_report: Any = None
        self.last_row: dict | None = None
        self.started_at = time.perf_counter()
        self.first_screen_s: float | None = None
        self.projector_feed = projector_feed   # publish the board for `shakebot projector` (ui.feed)
        self.feed: Any = None
        self.feed_error: str | None = None
        self.faults_seen = 0       # faults shown so far (ui: a dialog checks none came since it opened)

    # ---------------------------------------------------------------------------------- lifecycle
    @property
    def mechanics(self):
        return self.config.mechanics

    @property
    def gamma(self) -> float:
        """The velocity factor of the calibration the engine plays with (commanded = gamma x
        desired; 1 on the nominal calibration): previews plan with it, as the engine does."""
        return float(getattr(self.calibration, "gamma", 1.0)) if self.calibration is not None else 1.0

    @property
    def step_m(self) -> float:
        """The calibration's step size (m; nominal without one): previews step with it, as the engine."""
        return float(getattr(self.calibration, "step_m", self.mechanics.step_m) or self.mechanics.step_m)

    @property
    def dynamics(self) -> Any:
        """The identified plant of the calibration in use (motion.dynamics.PlantModel; None: not
        identified): previews compensate with it, as the engine does."""
        return getattr(self.calibration, "dynamics", None)

    @property
    def rig_label(self) -> str:
        return f"{'SIM' if self.config.simulated else 'REAL'} {self.config.name}"

    @property
    def connected(self) -> bool:
        return self.engine is not None

    def on_mount(self) -> None:
        from shakebot_tui.ui.screens.home import HomeScreen

        if self.engine is not None and not getattr(self.engine, "alive", False):
            self.engine.start()
        self.push_screen(HomeScreen())
        if self.engine is None and self._connect is not None:
            self.run_worker(self._open_rig, thread=True, name="open-rig", group="rig")
        elif self.start_screen != "home":
            self.open_screen(self.start_screen)
        pollrate.start(self)   # the telemetry timer: slower while the CPU is short
        self.call_after_refresh(self._mark_started)
        if self.projector_feed:
            self.feed = board.start_feed(self)

    def on_unmount(self) -> None:
        if self.feed is not None:      # the viewers see "the console closed the feed"
            self.feed.close()

    def _open_rig(self) -> None:
        connect = self._connect
        assert connect is not None  # on_mount starts this worker only with a connect()
        try:
            rig, engine = connect()
        except Exception as exc:  # noqa: BLE001 - shown on the home screen; the console stays up
            self.call_from_thread(self._rig_failed, str(exc))
            return
        self.call_from_thread(self._rig_opened, rig, engine)

    def _rig_failed(self, message: str) -> None:
        self.connect_error = message
        self.notify(message, title="Cannot open the rig", severity="error", timeout=30)

    def _rig_opened(self, rig: Any, engine: Any) -> None:
        self.rig, self.engine = rig, engine
        if not getattr(engine, "alive", False):
            engine.start()
        self.poll()
        if self.start_screen != "home":
            self.open_screen(self.start_screen)

    def _mark_started(self) -> None:
        self.first_screen_s = time.perf_counter() - self.started_at

    def release(self) -> None:
        """After the app has exited: shut the engine down (motor stopped, worker joined), then close
        the rig. Safe if either was never opened."""
        if self.feed is not None:
            self.feed.close()
        try:
            if self.engine is not None:
                self.engine.shutdown()
        finally:
            if self.rig is not None:
                self.rig.close()

    def replace_engine(self, **kw) -> Any:
        """Shut the current engine down and start a new one on the same rig (not while moving).

        kw go to make_engine (session_name, calibration, ...). Returns the new engine."""
        if self.snapshot.state in MOVING:
            raise RuntimeError("the bed is moving: stop it before starting something new")
        kw.setdefault("calibration", self.calibration)
        old = self.engine
        old.shutdown()
        # a new session on a rig homed by the old engine (stopped at rest, no fault) need not re-home
        kw.setdefault("homed", bool(getattr(old, "homed_at_rest", False)))
        if self._make_engine is not None:
            new = self._make_engine(**kw)
        else:
            new = api.Engine(self.rig, data_dir=self.data_dir, **kw)
        new.start()
        self.engine = new
        self.snapshot = new.telemetry.snapshot()
        return new

    def use_default_session(self) -> Any:
        """Make sure trials started outside a PBR session / profile / lesson (record playback) go to
        the console's own session, not into whatever session the engine last served (a finished
        rock's: its trials.csv and the session.toml specimen). Not while moving."""
        eng = self.engine
        s = getattr(eng, "session", None)
        if s is not None and getattr(s, "name", self.default_session) != self.default_session:
            return self.replace_engine(session_name=self.default_session)
        return eng

    # ---------------------------------------------------------------------------------- telemetry
    def add_listener(self, fn: Callable[[Any], None]) -> None:
        """fn(event) for every engine event (screens subscribe while mounted)."""
        self._listeners.append(fn)

    def remove_listener(self, fn: Callable[[Any], None]) -> None:
        if fn in self._listeners:
            self._listeners.remove(fn)

    def poll(self) -> None:
        """One telemetry tick: read the snapshot, drain events, refresh whatever is on screen."""
        self.polls += 1
        eng = self.engine
        try:
            if eng is not None:
                self.snapshot = eng.telemetry.snapshot()
            events = eng.poll_events() if eng is not None else []
        except Exception as exc:  # noqa: BLE001 - the console must stay up to show it
            self.notify(f"telemetry error: {exc}", severity="error")
            return
        pollrate.follow(self)   # slower while the console or the tracker is short of CPU
        for ev in events:
            self._on_engine_event(ev)
        for screen in pollrate.visible_screens(self.screen_stack):   # a covered one catches up when shown
            fn = getattr(screen, "update_telemetry", None)
            if fn is not None and screen.is_mounted:
                fn(self.snapshot)
        if self.snapshot.state == State.FAULTED and self.snapshot.fault is not None:
            self._show_fault(self.snapshot.fault)
        board.publish(self)

    def _on_engine_event(self, ev: Any) -> None:
        if isinstance(ev, api.Refused):
            self.notify(ev.reason, title="Refused", severity="warning", timeout=6)
        elif isinstance(ev, api.Message):
            levels: dict[str, SeverityLevel] = {"warning": "warning", "error": "error"}
            sev = levels.get(ev.level, "information")
            self.notify(ev.text, severity=sev)
        elif isinstance(ev, api.Faulted):
            self._show_fault(ev.fault)
        elif isinstance(ev, api.HomingDone):
            self.notify("Homed: x = 0 at the left switch" if ev.ok else f"Homing failed: {ev.message}",
                        severity="information" if ev.ok else "error")
        elif isinstance(ev, api.TrialCompleted):
            self.last_row = dict(ev.row)
            self.last_report = ev.report
        for fn in list(self._listeners):
            fn(ev)

    def _show_fault(self, fault: Any) -> None:
        if self._fault_shown is not None:
            return
        from shakebot_tui.ui.screens.fault import FaultScreen
        from shakebot_tui.ui.screens.modals import ConfirmScreen

        from textual.command import CommandPalette

        self._fault_shown = fault
        self.faults_seen += 1   # a confirmation opened before this fault must not act after it
        # nothing that moves the bed survives a fault: every pending confirmation is answered "no",
        # the command palette over one (or over a screen counting down) closed first
        for _ in range(len(self.screen_stack)):
            top = self.screen
            if isinstance(top, ConfirmScreen):
                top.dismiss(False)
            elif isinstance(top, CommandPalette):
                self.pop_screen()
            else:
                break

        def done(_: Any) -> None:
            self._fault_shown = None

        self.push_screen(FaultScreen(fault), done)

    # ---------------------------------------------------------------------------------- actions
    def action_estop(self) -> None:
        """The global e-stop: stop the motor now (any screen, over modals and inputs)."""
        self.stop_motion("pressed in the console (F1 / Esc Esc)")
        self.notify("E-STOP: motor stopped", severity="error", timeout=4)

    def stop_motion(self, reason: str) -> None:
        """E-stop without the UI: fault the engine (whatever phase it runs: trial, homing,
        calibration) and stop the step output (commands.hangup does the same for a signal)."""
        try:
            if self.engine is not None:
                self.engine.estop(reason)
        finally:
            if self.rig is not None:
                self.rig.steps.stop()

    async def on_event(self, event: events.Event) -> None:
        # Esc Esc: two Escape key presses within DOUBLE_ESCAPE_S (timed when they arrived, so a busy
        # event loop does not stretch them apart) is the e-stop; a single Escape keeps its meaning.
        if isinstance(event, events.Key) and event.key == "escape" and not event.is_forwarded:
            if event.time - self._last_escape <= DOUBLE_ESCAPE_S:
                self._last_escape = -1e9
                self.action_estop()
                return
            self._last_escape = event.time
            if self.screen.query("HelpPanel"):   # Esc closes the Keys panel (the second Esc still e-stops)
                self.action_hide_help_panel()
                return
        await super().on_event(event)

    def _on_notify(self, event: Any) -> None:
        """Every notification passes here on the app's thread (App.notify only posts it): while
        the fault dialog is up it is shown in the dialog instead of as a toast, so nothing ever
        covers its Acknowledge button (at 80x24 toasts did)."""
        try:
            scr: Any = self.screen
        except Exception:  # noqa: BLE001 - no screen yet (start-up): a plain toast
            scr = None
        notice = getattr(scr, "notice", None) if getattr(scr, "shows_notices", False) else None
        if notice is not None:
            event.prevent_default()     # Textual runs App._on_notify (the toast) after this unless prevented
            n = event.notification
            notice(n.message, n.severity)

    def moving(self) -> bool:
        if self.engine is None:
            return False
        return self.snapshot.state in MOVING or self.engine.state in MOVING

    async def action_quit(self) -> None:
        if self.moving():
            self.notify("The bed is moving: stop it first (F1 e-stop, or a to abort), then quit.",
                        title="Quit refused", severity="error", timeout=6)
            return
        self.exit()

    def submit(self, cmd: Any) -> bool:
        """Send a command to the engine (False, with a notice, while the rig is not open yet)."""
        if self.engine is None:
            self.notify(self.connect_error or "The rig is still opening.", severity="warning")
            return False
        self.engine.submit(cmd)
        return True

    def action_abort(self) -> None:
        self.submit(api.Abort())

    def action_home(self) -> None:
        self.submit(api.Home())

    def action_jog(self, delta_mm: float) -> None:
        self.submit(api.Jog(delta_mm / 1000.0))

    def action_open(self, name: str) -> None:
        self.open_screen(name)

    def action_report(self) -> None:
        from shakebot_tui.ui.screens.report import ReportScreen

        if self.last_row is None:
            self.notify("No trial has finished yet.", severity="warning")
            return
        row = self.last_row
        try:   # the row as stored now: the response may have been entered since the trial ended
            stored = [r for r in self.engine.session.rows()
                      if r.get("trial") == row.get("trial") and r.get("started_at") == row.get("started_at")]
            row = stored[-1] if stored else row
        except Exception:  # noqa: BLE001 - the report still shows the row the trial ended with
            pass
        self.push_screen(ReportScreen(row, self.last_report))

    SCREENS_BY_NAME = {
        "calibrate": ("shakebot_tui.ui.screens.calibrate", "CalibrationScreen"),
        "session": ("shakebot_tui.ui.screens.session", "SessionScreen"),
        "playback": ("shakebot_tui.ui.screens.playback", "PlaybackScreen"),
        "profile": ("shakebot_tui.ui.screens.profile", "ProfileScreen"),
        "classroom": ("shakebot_tui.ui.screens.classroom", "ClassroomScreen"),
        "results": ("shakebot_tui.ui.screens.results", "ResultsScreen"),
    }

    def open_screen(self, name: str, **kwargs: Any) -> None:
        """Open one of the console's screens on top of Home (replacing any other one)."""
        import importlib

        if name == "home":
            while len(self.screen_stack) > 2:
                self.pop_screen()
            return
        mod_name, cls_name = self.SCREENS_BY_NAME[name]
        if self.engine is None:
            self.notify(self.connect_error or "The rig is still opening: a moment.", severity="warning")
            return
        if self.moving():
            self.notify("The bed is moving: wait for it to stop.", severity="warning")
            return
        cls = getattr(importlib.import_module(mod_name), cls_name)
        while len(self.screen_stack) > 2 and not self.screen.is_modal:
            self.pop_screen()
        if name in ("profile", "classroom") and "path" not in kwargs and self.start_profile is not None:
            kwargs["path"], self.start_profile = self.start_profile, None  # once, at start
        self.push_screen(cls(**kwargs))

    # ---------------------------------------------------------------------------------- palette
    def get_system_commands(self, screen: Screen) -> Iterable[SystemCommand]:
        from shakebot_tui.ui.palette import console_commands

        yield from console_commands(self)
        yield from super().get_system_commands(screen)
