"""The base of every full screen: the shell header, the footer, telemetry hook."""

from __future__ import annotations

from typing import TYPE_CHECKING

from textual import getters
from textual.app import ComposeResult
from textual.actions import SkipAction
from textual.binding import Binding
from textual.screen import Screen
from textual.widgets import Footer, Input

from shakebot_tui.engine.api import TelemetrySnapshot
from shakebot_tui.ui.widgets.header import ShellHeader

if TYPE_CHECKING:
    from shakebot_tui.ui.app import ShakebotApp


class ConsoleScreen(Screen):
    """Subclasses implement body() and may override on_telemetry(snap)."""

    if TYPE_CHECKING:  # self.app is the console (Textual's idiom; no run-time check added)
        app = getters.app(ShakebotApp)

    TITLE_TEXT = ""
    # Tab, shift+Tab and a form's Enter move the focus as *priority* bindings: they run in the
    # app's key dispatch, before the next key is forwarded, so keys typed ahead (a burst over SSH,
    # a fast typist) land in the field they were typed for instead of the one being left.
    BINDINGS = [Binding("escape", "back", "Back"),
                Binding("tab", "focus_step(1)", "Next field", show=False, priority=True),
                Binding("shift+tab", "focus_step(-1)", "Previous field", show=False, priority=True),
                Binding("enter", "form_enter", "Next field", show=False, priority=True)]
    FORM_CHAINS: tuple[tuple[str, ...], ...] = ()   # Input ids where Enter moves on (the last submits)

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

    def action_focus_step(self, step: int) -> None:
        if self.app.screen is not self:
            raise SkipAction()
        if step > 0:
            self.focus_next()
        else:
            self.focus_previous()

    def action_form_enter(self) -> None:
        """Enter in a form chain's field (not its last): the next field, at once."""
        f = self.focused
        chain = next((c for c in self.FORM_CHAINS if isinstance(f, Input) and f.id in c), None)
        if f is None or chain is None or chain.index(f.id or "") == len(chain) - 1 or self.app.screen is not self:
            raise SkipAction()   # the widget's own Enter (an Input submits, a Button presses)
        self.set_focus(self.query_one(f"#{chain[chain.index(f.id or '') + 1]}", Input))

    def action_back(self) -> None:
        if self.app.moving():
            self.notify("The bed is moving: wait, abort (a) or e-stop (F1).", severity="warning")
            return
        if len(self.app.screen_stack) > 2:
            self.app.pop_screen()
