"""The base of every full screen: the shell header, the footer, telemetry hook."""

from __future__ import annotations

from typing import TYPE_CHECKING

from textual import getters
from textual.app import ComposeResult
from textual.binding import Binding
from textual.screen import Screen
from textual.widgets import Footer

from shakebot_tui.engine.api import TelemetrySnapshot
from shakebot_tui.ui.widgets.header import ShellHeader

if TYPE_CHECKING:
    from shakebot_tui.ui.app import ShakebotApp


class ConsoleScreen(Screen):
    """Subclasses implement body() and may override on_telemetry(snap)."""

    if TYPE_CHECKING:  # self.app is the console (Textual's idiom; no run-time check added)
        app = getters.app(ShakebotApp)

    TITLE_TEXT = ""
    BINDINGS = [Binding("escape", "back", "Back")]

    def compose(self) -> ComposeResult:
        yield ShellHeader(self.TITLE_TEXT)
        yield from self.body()
        yield Footer()

    def body(self) -> ComposeResult:
        yield from ()

    def on_mount(self) -> None:
        self.update_telemetry(self.app.snapshot)

    def update_telemetry(self, snap: TelemetrySnapshot) -> None:
        try:
            self.query_one(ShellHeader).set_snapshot(snap)
        except Exception:  # noqa: BLE001 - not composed yet
            return
        self.on_telemetry(snap)

    def on_telemetry(self, snap: TelemetrySnapshot) -> None:
        pass

    def action_back(self) -> None:
        if self.app.moving():
            self.notify("The bed is moving: wait, abort (a) or e-stop (F1).", severity="warning")
            return
        if len(self.app.screen_stack) > 2:
            self.app.pop_screen()
