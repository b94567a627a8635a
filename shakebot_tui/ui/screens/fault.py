"""The fault modal: names the cause and what to do; only Acknowledge closes it."""

from __future__ import annotations

from typing import TYPE_CHECKING

from textual import getters
from textual.app import ComposeResult
from textual.binding import Binding
from textual.css.query import NoMatches
from textual.containers import Horizontal, Vertical
from textual.screen import ModalScreen
from rich.text import Text
from textual.widgets import Button, Label, Static

from shakebot_tui.engine.api import Acknowledge, Fault, State, TelemetrySnapshot
from shakebot_tui.ui.text import fault_advice, fault_title

if TYPE_CHECKING:
    from shakebot_tui.ui.app import ShakebotApp


class FaultScreen(ModalScreen):
    """Stays up until the engine leaves FAULTED, which only an Acknowledge does (refusals are shown)."""

    if TYPE_CHECKING:  # self.app is the console (as in ConsoleScreen)
        app = getters.app(ShakebotApp)

    BINDINGS = [Binding("enter,k", "acknowledge", "Acknowledge", priority=False)]
    AUTO_FOCUS = "#ack"   # focused by Textual once composed (a query in on_mount races an app exit)

    def __init__(self, fault: Fault) -> None:
        super().__init__()
        self.fault = fault
        self.acked = False           # an Acknowledge was sent and not (yet) refused: status text
        self._seen_faulted = False

    def compose(self) -> ComposeResult:
        with Vertical(id="fault-box", classes="modal-box"):
            yield Label(f"FAULT: {fault_title(self.fault)}", id="fault-title")
            if self.fault.detail:
                yield Static(self.fault.detail, id="fault-detail")
            yield Static(fault_advice(self.fault), id="fault-advice")
            yield Static("", id="fault-status")
            notices = Static("", id="fault-notice")  # notices that came while the dialog is up
            notices.display = False
            yield notices
            with Horizontal(classes="modal-buttons"):
                yield Button("Acknowledge (Enter)", id="ack", variant="error")

    shows_notices = True   # the app puts notices in this dialog, never as toasts over its button

    def on_mount(self) -> None:
        self.app.add_listener(self._on_event)
        self.app.clear_notifications()

    def notice(self, text: str, severity: str = "information") -> None:
        """A notice that came while the fault is up, shown in the dialog under its status line (a
        warning or an error in its colour)."""
        style = {"error": "bold red", "warning": "yellow"}.get(severity, "dim")
        try:
            box = self.query_one("#fault-notice", Static)
        except NoMatches:            # pushed, not composed yet: shown once it is
            self.call_after_refresh(self.notice, text, severity)
            return
        box.update(Text(text, style))
        box.display = True

    def on_unmount(self) -> None:
        self.app.remove_listener(self._on_event)

    def _on_event(self, ev) -> None:
        from shakebot_tui.engine.api import Refused

        if isinstance(ev, Refused) and isinstance(ev.command, Acknowledge):
            self.acked = False
            self.query_one("#fault-status", Static).update(f"[b red]Not cleared:[/] {ev.reason}")

    def on_button_pressed(self, event: Button.Pressed) -> None:
        if event.button.id == "ack":
            event.stop()
            self.action_acknowledge()

    def action_acknowledge(self) -> None:
        self.acked = True
        self.query_one("#fault-status", Static).update("Acknowledging ...")
        self.app.engine.submit(Acknowledge())

    def update_telemetry(self, snap: TelemetrySnapshot) -> None:
        """Close once the engine has left FAULTED: only an Acknowledge does that. (A refusal of an
        earlier, stale Acknowledge must not keep the dialog up after a later one succeeded.)"""
        if snap.state == State.FAULTED:
            self._seen_faulted = True
        elif self._seen_faulted:
            self.dismiss(True)
